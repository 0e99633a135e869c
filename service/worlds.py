"""Shared worlds: worlds put once on ``<prefix>/worlds/<name>`` and named by later requests.

Every worker keeps a :class:`WorldStore`: it follows the puts and deletes on
``<prefix>/worlds/*``, answers gets there with its copies (so that a worker that starts later,
and a client choosing the next version, learn them), and keeps, per name, the highest version
it has seen. The store is read by the planning thread and the filters, and written by zenoh's
callbacks, so every access takes its lock; an entry is an immutable value.
"""

from __future__ import annotations

import hashlib
import logging
import re
import threading
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from typing import Final

import planners
from service.errors import RequestError
from service.filter_protocol import SharedWorldDocument
from service.protocol import ErrorCode, WorldSpec, WorldVersion

LOG = logging.getLogger(__name__)

WORLD_NAME: Final = re.compile(r"[A-Za-z0-9_.\-]{1,64}")
"""What a shared world's name may be: 1 to 64 letters, digits, ``_``, ``.`` and ``-``."""
MAX_SHARED_WORLDS: Final = 256
"""Most shared worlds a worker keeps."""


class InvalidWorldNameError(RequestError):
    """A shared world's name that is not allowed."""

    code = ErrorCode.INVALID_REQUEST

    def __init__(self, name: str, shipped: Iterable[str]) -> None:
        super().__init__(
            f"world name {name!r} is not allowed; use 1 to 64 letters, digits, '_', '.' and "
            f"'-', other than a shipped world's ({', '.join(sorted(shipped))})",
            "world",
        )


class WorldDeletedError(RequestError):
    """A stream's shared world was deleted."""

    code = ErrorCode.WORLD_DELETED

    def __init__(self, name: str) -> None:
        super().__init__(
            f"the shared world {name!r} was deleted; put it again and open a new stream", "world"
        )


def world_hash(spec: WorldSpec) -> str:
    """SHA-256 of a world's canonical JSON (fields in order, nulls left out)."""
    return hashlib.sha256(spec.model_dump_json(exclude_none=True).encode()).hexdigest()


def check_name(name: str, shipped: Iterable[str]) -> str:
    """``name`` if it may name a shared world.

    Raises:
        InvalidWorldNameError: Not 1 to 64 of the allowed characters, or a shipped world's.
    """
    names = set(shipped)
    if not WORLD_NAME.fullmatch(name) or name in names:
        raise InvalidWorldNameError(name, names)
    return name


@dataclass(frozen=True)
class SharedWorld:
    """One version of a shared world.

    Attributes:
        name: Its name.
        version: Its version.
        sha256: SHA-256 of its canonical JSON.
        spec: The world as put (each executor builds its own world of it).
    """

    name: str
    version: int
    sha256: str
    spec: WorldSpec

    @property
    def stamp(self) -> WorldVersion:
        """What a reply says of it."""
        return WorldVersion(name=self.name, version=self.version, sha256=self.sha256)

    def newer_than(self, other: SharedWorld | None) -> bool:
        """Whether this one replaces ``other`` (higher version; at equal ones, larger hash)."""
        return other is None or (self.version, self.sha256) > (other.version, other.sha256)


def _build(spec: WorldSpec) -> planners.World:
    """The planners' world of a spec."""
    return planners.World.from_dict(spec.model_dump(exclude_none=True))


WorldListener = Callable[[str, SharedWorld | None], None]
"""Told a world's name and its new version, or ``None`` when it was deleted."""


class WorldStore:
    """The shared worlds one worker knows, by name.

    Args:
        build: Builds the planners' world of a spec (the worker's world builder).
        shipped: Names of the shipped worlds (which a shared world may not take).
    """

    def __init__(
        self, build: Callable[[WorldSpec], planners.World], shipped: Iterable[str]
    ) -> None:
        self._build = build
        self.shipped = frozenset(shipped)
        self._lock = threading.Lock()
        self._worlds: dict[str, SharedWorld] = {}
        self._listeners: list[WorldListener] = []

    @classmethod
    def create(cls) -> WorldStore:
        """An empty store that builds worlds with the planners' world format."""
        return cls(_build, planners.shipped_worlds())

    def listen(self, listener: WorldListener) -> None:
        """Call ``listener`` after every change (from the thread that made it)."""
        with self._lock:
            self._listeners.append(listener)

    def get(self, name: str) -> SharedWorld | None:
        """The current version of ``name``, if any."""
        with self._lock:
            return self._worlds.get(name)

    def names(self) -> list[str]:
        """The names held, sorted."""
        with self._lock:
            return sorted(self._worlds)

    def entries(self) -> list[SharedWorld]:
        """Every world held, by name."""
        with self._lock:
            return [self._worlds[n] for n in sorted(self._worlds)]

    def offer(self, name: str, payload: bytes) -> SharedWorld | None:
        """Take a put's payload for ``name`` if it is newer than what is held.

        Returns:
            The new current version, or ``None`` if the held one is as new or newer.

        Raises:
            InvalidWorldNameError: ``name`` is not allowed.
            pydantic.ValidationError: The payload is not a :class:`SharedWorldDocument`.
            planners.PlannerError: A world the planners reject.
        """
        check_name(name, self.shipped)
        return self._take(name, SharedWorldDocument.model_validate_json(payload))

    def take(self, name: str, document: SharedWorldDocument) -> SharedWorld | None:
        """Take an already read ``document`` for ``name``, as :meth:`offer` does a payload.

        Raises:
            InvalidWorldNameError: ``name`` is not allowed.
            planners.PlannerError: A world the planners reject.
        """
        check_name(name, self.shipped)
        return self._take(name, document)

    def _take(self, name: str, document: SharedWorldDocument) -> SharedWorld | None:
        """Take ``document`` for the checked ``name`` if it is newer than what is held."""
        digest = world_hash(document.world)
        held = self.get(name)
        if held is not None and (held.version, held.sha256) >= (document.version, digest):
            return None
        self._build(document.world)  # a world the planners reject is not taken
        entry = SharedWorld(name, document.version, digest, document.world)
        with self._lock:
            current = self._worlds.get(name)
            if not entry.newer_than(current):
                return None
            if current is None and len(self._worlds) >= MAX_SHARED_WORLDS:
                raise RequestError(
                    f"this worker already holds {MAX_SHARED_WORLDS} shared worlds, its cap; "
                    "delete one first",
                    "world",
                )
            self._worlds[name] = entry
            listeners = list(self._listeners)
        for listener in listeners:
            listener(name, entry)
        return entry

    def take_next(self, name: str, spec: WorldSpec) -> tuple[SharedWorld, SharedWorldDocument]:
        """Take ``spec`` as the next version of ``name`` (version 1 if none is held).

        Returns:
            The version now held, and the document to put for the other workers.

        Raises:
            InvalidWorldNameError: ``name`` is not allowed.
            RequestError: The cap of shared worlds, or the world was deleted meanwhile.
            planners.PlannerError: A world the planners reject.
        """
        held = self.get(name)
        document = SharedWorldDocument(version=1 if held is None else held.version + 1, world=spec)
        self.take(name, document)
        entry = self.get(name)
        if entry is None:
            raise RequestError(f"shared world {name!r} was deleted meanwhile", "world")
        return entry, document

    def remove(self, name: str) -> SharedWorld | None:
        """Delete ``name``; the version that was held, if any."""
        with self._lock:
            entry = self._worlds.pop(name, None)
            listeners = list(self._listeners)
        if entry is not None:
            for listener in listeners:
                listener(name, None)
        return entry

    def lookup(self, name: str) -> SharedWorld:
        """The current version of ``name``.

        Raises:
            planners.UnknownWorldError: Neither shipped nor shared (both kinds are listed).
        """
        entry = self.get(name)
        if entry is None:
            raise planners.UnknownWorldError(name, sorted(self.shipped) + self.names())
        return entry
