"""Zenoh session settings of the service and its clients, turned into a ``zenoh.Config``."""

from __future__ import annotations

import json
import re
import socket
from dataclasses import asdict, dataclass, replace
from pathlib import Path
from typing import Final, Literal

import zenoh

Mode = Literal["peer", "client", "router"]
"""Zenoh node mode."""

DEFAULT_ENDPOINT: Final = "tcp/127.0.0.1:7447"
"""Where ``armplan serve`` listens unless told otherwise."""


@dataclass(frozen=True)
class LinkTiming:
    """How fast a session notices a dead link and connects again.

    A zenoh session in client mode whose router goes away (restarted, or its link cut) keeps
    running and connects again on its own, with its declarations (queryables, subscribers,
    liveliness tokens); these settings say how quickly.

    Attributes:
        lease_ms: The lease this session announces [ms]: a node that hears nothing from it
            for that long (its host lost, its link cut) closes their link. Keep-alives go
            out four times per lease.
        retry_init_ms: First wait before connecting again to a lost endpoint [ms].
        retry_max_ms: Longest wait between two tries [ms].
        retry_factor: Growth of the wait from one try to the next.
    """

    lease_ms: int = 3000
    retry_init_ms: int = 100
    retry_max_ms: int = 1000
    retry_factor: float = 2.0

    def insert_into(self, cfg: zenoh.Config) -> None:
        """Set these timings in ``cfg`` (``transport/link/tx/lease``, ``connect/retry``)."""
        cfg.insert_json5("transport/link/tx/lease", json.dumps(self.lease_ms))
        retry = {
            "period_init_ms": self.retry_init_ms,
            "period_max_ms": self.retry_max_ms,
            "period_increase_factor": self.retry_factor,
        }
        cfg.insert_json5("connect/retry", json.dumps(retry))


RECONNECTING: Final = LinkTiming()
"""The timings of every session opened without a config file: a lost peer noticed within 3 s,
a restarted router reconnected within 1 s of its return."""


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
        link: How fast a dead link is noticed and a lost endpoint connected again (see
            :class:`LinkTiming`).
    """

    config_file: str | None = None
    mode: Mode | None = None
    listen: tuple[str, ...] | None = None
    connect: tuple[str, ...] | None = None
    multicast_scouting: bool | None = None
    link: LinkTiming | None = None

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
        scouting off and the link timings :data:`RECONNECTING`, unless ``mode``, ``listen``
        or ``connect`` say otherwise (a client listens nowhere). With one, the file decides
        what the arguments leave unset.
        """
        if config_file is not None:
            return cls(str(config_file), mode, listen, connect, None)
        mode = mode or "peer"
        if listen is None:
            listen = () if mode == "client" else (DEFAULT_ENDPOINT,)
        return cls(None, mode, listen, connect, False, RECONNECTING)

    @classmethod
    def for_client(
        cls, *, connect: tuple[str, ...] = (), config_file: str | Path | None = None
    ) -> SessionSettings:
        """Settings of a client: a zenoh client connecting to ``connect``.

        Without a config file, with the link timings :data:`RECONNECTING`; with one, the file
        decides the mode, the timings and what ``connect`` leaves unset.
        """
        if config_file is not None:
            return cls(str(config_file), None, None, connect or None, None)
        return cls(None, "client", (), connect or (DEFAULT_ENDPOINT,), False, RECONNECTING)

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
        if data.get("link") is not None:
            data["link"] = LinkTiming(**data["link"])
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
        if self.link is not None:
            self.link.insert_into(cfg)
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

    def connect_endpoints(self) -> tuple[str, ...]:
        """The endpoints a session opened with these settings connects to."""
        if self.connect is not None:
            return self.connect
        try:
            raw = json.loads(self.config().get_json("connect/endpoints")) or []
        except (zenoh.ZError, ValueError):
            return ()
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


_ZENOH_SOURCE: Final = re.compile(r"\s+at /\S+\.rs:\d+\.?")
"""Where zenoh says in its own sources an error was raised: nothing a user can act on."""
_BOUND_TO: Final = re.compile(r"bound to (\S+?):? \[")
"""The endpoint named in zenoh's "Can not create a new TCP listener" error."""
PROBE_TIMEOUT_S: Final = 1.0
"""How long a TCP probe of an endpoint waits to connect [s]."""


class SessionOpenError(Exception):
    """A zenoh session could not be opened, with a message a user can act on.

    Attributes:
        cause: ``config_file`` (missing or invalid), ``unreachable`` (nothing listens),
            ``refused`` (something listens but the zenoh handshake failed: most often a
            refused login), ``port_taken`` (a listen endpoint is in use) or ``other``.
    """

    def __init__(self, cause: str, message: str) -> None:
        self.cause = cause
        super().__init__(message)


def zenoh_message(exc: BaseException) -> str:
    """Zenoh's error text without the paths into zenoh's own sources."""
    return _ZENOH_SOURCE.sub("", str(exc)).strip().rstrip(".!")


def _tcp_address(endpoint: str) -> tuple[str, int] | None:
    """Host and port of a ``tcp/`` or ``tls/`` endpoint, ``None`` for other transports."""
    protocol, _, rest = endpoint.partition("/")
    if protocol not in ("tcp", "tls"):
        return None
    host, _, port = rest.split("#", 1)[0].split("?", 1)[0].rpartition(":")
    try:
        return host.strip("[]"), int(port)
    except ValueError:
        return None


def _something_listens(endpoint: str) -> bool | None:
    """Whether a TCP connection to ``endpoint`` succeeds; ``None`` when it cannot be probed."""
    address = _tcp_address(endpoint)
    if address is None:
        return None
    try:
        with socket.create_connection(address, timeout=PROBE_TIMEOUT_S):
            return True
    except OSError:
        return False


def read_config(settings: SessionSettings) -> zenoh.Config:
    """``settings.config()``, its config file's errors named.

    Raises:
        SessionOpenError: The config file is missing, unreadable or invalid (``config_file``).
    """
    file = settings.config_file
    if file is not None and not Path(file).is_file():
        what = "is not a file" if Path(file).exists() else "does not exist"
        raise SessionOpenError(
            "config_file", f"the zenoh config file {file} {what} (from --config); check the path"
        )
    try:
        return settings.config()
    except zenoh.ZError as exc:
        where = f"the zenoh config file {file}" if file else "the zenoh settings"
        raise SessionOpenError(
            "config_file",
            f"{where} cannot be read: {zenoh_message(exc)}; fix it (JSON5, see deploy/)",
        ) from exc


def explain_open_error(exc: zenoh.ZError, settings: SessionSettings) -> SessionOpenError:
    """What a failed ``zenoh.open`` with ``settings`` means, and what to do next.

    Nothing listening and a refused login give zenoh's same "Unable to connect"; a TCP probe
    of the endpoints tells them apart.
    """
    text = zenoh_message(exc)
    if "Address already in use" in text or "Can not create a new TCP listener" in text:
        found = _BOUND_TO.search(text)
        where = found.group(1) if found else ", ".join(settings.listen_endpoints())
        return SessionOpenError(
            "port_taken",
            f"cannot listen on {where}: the port is taken (another armplan serve, a router or "
            "another program listens there); stop it, or choose another endpoint with "
            "--listen tcp/127.0.0.1:<port>",
        )
    if "Unable to connect" not in text:
        return SessionOpenError("other", f"cannot open the zenoh session: {text}")
    endpoints = settings.connect_endpoints()
    where = ", ".join(endpoints) or "the configured endpoints"
    if any(_something_listens(e) for e in endpoints):
        try:
            user = json.loads(settings.config().get_json("transport/auth/usrpwd/user"))
        except (zenoh.ZError, ValueError):
            user = None
        login = (
            f"authentication refused for user {user!r}: check the user and password in "
            f"{settings.config_file or 'the config'} against the router's dictionary file"
            if user
            else "the zenoh handshake failed: the router may require a login "
            "(transport/auth/usrpwd in a --config file) or TLS (a tls/ endpoint)"
        )
        return SessionOpenError("refused", f"cannot connect to {where}: {login}")
    return SessionOpenError(
        "unreachable",
        f"cannot connect to {where}: nothing is listening there; start the service "
        "(armplan serve) or a router there, or give the right endpoint with --connect",
    )


def open_session(settings: SessionSettings) -> zenoh.Session:
    """Open a zenoh session with ``settings``.

    Raises:
        SessionOpenError: The config file is wrong, nothing listens on the endpoints, the
            login was refused, or a listen port is taken; the message says which and what next.
    """
    config = read_config(settings)
    try:
        return zenoh.open(config)
    except zenoh.ZError as exc:
        raise explain_open_error(exc, settings) from exc
