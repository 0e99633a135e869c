"""Key expressions of the service: shared keys, per-worker keys and liveliness tokens."""

from __future__ import annotations

import re
from dataclasses import dataclass
from enum import StrEnum
from typing import Final

DEFAULT_PREFIX: Final = "armplan"
"""Prefix of every key of the service unless configured otherwise."""

_CHUNK = re.compile(r"[A-Za-z0-9_.\-]+")


class Endpoint(StrEnum):
    """What a key answers."""

    PLAN = "plan"
    """A plan request (protocol v1)."""
    SWEEP = "sweep"
    """A parameter sweep request (protocol v1)."""
    IK = "ik"
    """An inverse-kinematics request (protocol v1)."""
    ROBOTS = "robots"
    """The robots the service can load, with joints, limits and tool frame."""
    HEALTH = "health"
    """One worker's state."""
    SCHEMA = "schema"
    """JSON Schemas of the messages, and the caps."""
    ECHO = "echo"
    """A diagnostic echo: the reply is the query's payload, unchanged (a transport baseline)."""
    CANCEL = "cancel"
    """Cancels a plan or sweep request a client gave up on (on a worker's own key only)."""
    SELFTEST = "selftest"
    """The checks that prove the worker's math, run on its own installation."""
    FILTER = "filter"
    """A filter query: the safe joint velocity closest to a wanted one, at one configuration."""
    STREAM = "stream"
    """Opens a filter stream on one worker (on a worker's own key only)."""
    CARTESIAN = "cartesian"
    """A Cartesian path: a link along straight segments through poses (MoveIt's
    ``GetCartesianPath``)."""
    MOVEIT_PLAN = "moveit/plan"
    """A MoveIt planning scene and motion plan request, answered as MoveIt's response."""

    @property
    def shared_too(self) -> bool:
        """Whether every worker answers this endpoint on the shared key as well as its own."""
        return self not in (Endpoint.CANCEL, Endpoint.STREAM)


class InvalidPrefixError(ValueError):
    """A key prefix that is not a plain key expression (no wildcards, no empty chunks)."""


@dataclass(frozen=True)
class Keys:
    """The keys of one service, under ``prefix``.

    ``<prefix>/<endpoint>`` is answered by every worker; ``<prefix>/worker/<id>/<endpoint>``
    by worker ``<id>`` only; ``<prefix>/worker/<id>`` is worker ``<id>``'s liveliness token and
    ``<prefix>/client/<id>`` client ``<id>``'s (the workers cancel the requests of a client
    whose token disappears).

    Attributes:
        prefix: Key prefix, e.g. ``armplan`` or ``site/armplan``.
    """

    prefix: str = DEFAULT_PREFIX

    def __post_init__(self) -> None:
        chunks = self.prefix.split("/")
        if not all(_CHUNK.fullmatch(c) for c in chunks):
            raise InvalidPrefixError(
                f"prefix {self.prefix!r} is not allowed; use '/'-separated chunks of letters, "
                "digits, '_', '.' and '-'"
            )

    def shared(self, endpoint: Endpoint) -> str:
        """The key of ``endpoint`` answered by every worker."""
        return f"{self.prefix}/{endpoint}"

    def worker(self, worker_id: str, endpoint: Endpoint) -> str:
        """The key of ``endpoint`` answered by worker ``worker_id`` only."""
        return f"{self.prefix}/worker/{worker_id}/{endpoint}"

    def token(self, worker_id: str) -> str:
        """The liveliness token of worker ``worker_id``."""
        return f"{self.prefix}/worker/{worker_id}"

    @property
    def tokens(self) -> str:
        """Key expression matching every worker's liveliness token."""
        return f"{self.prefix}/worker/*"

    def _tail(self, head: str, key: str) -> str | None:
        """The one chunk of ``key`` after ``<prefix>/<head>``, or ``None`` if it is not so."""
        start = f"{self.prefix}/{head}"
        rest = key[len(start) :] if key.startswith(start) else ""
        return rest if rest and "/" not in rest else None

    def worker_of_token(self, key: str) -> str | None:
        """The worker id of a liveliness token key, or ``None`` if it is not one."""
        return self._tail("worker/", key)

    def client_token(self, client_id: str) -> str:
        """The liveliness token of client ``client_id``."""
        return f"{self.prefix}/client/{client_id}"

    @property
    def client_tokens(self) -> str:
        """Key expression matching every client's liveliness token."""
        return f"{self.prefix}/client/*"

    def world(self, name: str) -> str:
        """The key of shared world ``name``."""
        return f"{self.prefix}/worlds/{name}"

    @property
    def worlds(self) -> str:
        """Key expression matching every shared world's key."""
        return f"{self.prefix}/worlds/*"

    def world_of_key(self, key: str) -> str | None:
        """The name of a shared world's key, or ``None`` if it is not one."""
        return self._tail("worlds/", key)

    def stream_state(self, worker_id: str, stream: str) -> str:
        """Where a filter stream's client puts its states."""
        return f"{self.prefix}/worker/{worker_id}/stream/{stream}/state"

    def stream_command(self, worker_id: str, stream: str) -> str:
        """Where a filter stream's worker puts its commands."""
        return f"{self.prefix}/worker/{worker_id}/stream/{stream}/command"

    def client_of_token(self, key: str) -> str | None:
        """The client id of a client's liveliness token key, or ``None`` if it is not one."""
        return self._tail("client/", key)
