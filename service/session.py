"""Zenoh session settings of the service and its clients, turned into a ``zenoh.Config``."""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass, replace
from pathlib import Path
from typing import Final, Literal

import zenoh

Mode = Literal["peer", "client", "router"]
"""Zenoh node mode."""

DEFAULT_ENDPOINT: Final = "tcp/127.0.0.1:7447"
"""Where ``armplan serve`` listens unless told otherwise."""


@dataclass(frozen=True)
class SessionSettings:
    """What a zenoh session is opened with: a config file and overrides on top of it.

    ``None`` leaves a setting to the config file (or to zenoh's default without one).

    Attributes:
        config_file: A zenoh JSON5 config file.
        mode: Node mode.
        listen: Endpoints to listen on, e.g. ``tcp/127.0.0.1:7447``.
        connect: Endpoints to connect to.
        multicast_scouting: Whether to discover peers by UDP multicast.
    """

    config_file: str | None = None
    mode: Mode | None = None
    listen: tuple[str, ...] | None = None
    connect: tuple[str, ...] | None = None
    multicast_scouting: bool | None = None

    @classmethod
    def for_service(
        cls,
        *,
        config_file: str | Path | None = None,
        mode: Mode | None = None,
        listen: tuple[str, ...] | None = None,
        connect: tuple[str, ...] | None = None,
    ) -> SessionSettings:
        """Settings of ``armplan serve``.

        Without a config file: a peer listening on :data:`DEFAULT_ENDPOINT` with multicast
        scouting off, unless ``mode``, ``listen`` or ``connect`` say otherwise (a client
        listens nowhere). With one, the file decides what the arguments leave unset.
        """
        if config_file is not None:
            return cls(str(config_file), mode, listen, connect, None)
        mode = mode or "peer"
        if listen is None:
            listen = () if mode == "client" else (DEFAULT_ENDPOINT,)
        return cls(None, mode, listen, connect, False)

    @classmethod
    def for_client(
        cls, *, connect: tuple[str, ...] = (), config_file: str | Path | None = None
    ) -> SessionSettings:
        """Settings of a client: a zenoh client connecting to ``connect``.

        With a config file, the file decides the mode and what ``connect`` leaves unset.
        """
        if config_file is not None:
            return cls(str(config_file), None, None, connect or None, None)
        return cls(None, "client", (), connect or (DEFAULT_ENDPOINT,), False)

    def to_json(self) -> str:
        """These settings as JSON (for a worker process's command line)."""
        return json.dumps(asdict(self))

    @classmethod
    def from_json(cls, text: str) -> SessionSettings:
        """Settings written by :meth:`to_json`."""
        data = json.loads(text)
        for key in ("listen", "connect"):
            if data[key] is not None:
                data[key] = tuple(data[key])
        return cls(**data)

    def config(self) -> zenoh.Config:
        """A new zenoh config with these settings."""
        cfg = zenoh.Config.from_file(self.config_file) if self.config_file else zenoh.Config()
        if self.mode is not None:
            cfg.insert_json5("mode", json.dumps(self.mode))
        if self.listen is not None:
            cfg.insert_json5("listen/endpoints", json.dumps(list(self.listen)))
        if self.connect is not None:
            cfg.insert_json5("connect/endpoints", json.dumps(list(self.connect)))
        if self.multicast_scouting is not None:
            cfg.insert_json5("scouting/multicast/enabled", json.dumps(self.multicast_scouting))
        return cfg

    def effective_mode(self) -> Mode:
        """The mode a session opened with these settings runs in."""
        raw = json.loads(self.config().get_json("mode"))
        return "client" if raw == "client" else "router" if raw == "router" else "peer"

    def listen_endpoints(self) -> tuple[str, ...]:
        """The endpoints a session opened with these settings listens on."""
        if self.listen is not None:
            return self.listen
        raw = json.loads(self.config().get_json("listen/endpoints")) or []
        if isinstance(raw, dict):
            raw = raw.get(self.effective_mode()) or []
        return tuple(str(e) for e in raw)

    def with_extra_listen(self, endpoint: str) -> SessionSettings:
        """These settings, also listening on ``endpoint``."""
        return replace(self, listen=(*self.listen_endpoints(), endpoint))

    def as_client_of(self, endpoint: str) -> SessionSettings:
        """These settings (credentials and transports included) as a client of ``endpoint``."""
        return replace(
            self, mode="client", listen=(), connect=(endpoint,), multicast_scouting=False
        )
