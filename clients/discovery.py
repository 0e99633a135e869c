"""Which workers of a service are alive, from their liveliness tokens, and which to ask next."""

from __future__ import annotations

import itertools
import random
import threading

import zenoh

from service.keys import Keys


class WorkerRegistry:
    """The live workers of one service and the requests in flight to each.

    Fed by a liveliness subscriber (:meth:`on_sample`). :meth:`pick` chooses the worker with the
    fewest requests in flight from this client, taking turns between equals. When a worker's
    token disappears, every request in flight to it is cancelled, so that it can be sent to
    another worker at once.

    Args:
        keys: The service's keys.
    """

    def __init__(self, keys: Keys) -> None:
        self.keys = keys
        self._cond = threading.Condition()
        self._alive: set[str] = set()
        self._ever_seen = False
        self._inflight: dict[str, list[zenoh.CancellationToken]] = {}
        # A first turn of its own, so that clients started together spread over the workers.
        self._turn = itertools.count(random.Random().randrange(1 << 16))

    def on_sample(self, sample: zenoh.Sample) -> None:
        """Liveliness callback: a token appeared (PUT) or disappeared (DELETE)."""
        worker = self.keys.worker_of_token(str(sample.key_expr))
        if worker is None:
            return
        with self._cond:
            if sample.kind == zenoh.SampleKind.PUT:
                self._alive.add(worker)
                self._ever_seen = True
                self._cond.notify_all()
                return
            self._alive.discard(worker)
            for token in self._inflight.get(worker, []):
                token.cancel()  # type: ignore[no-untyped-call]

    @property
    def ever_seen(self) -> bool:
        """Whether a worker's token has ever appeared (its workers may have vanished since)."""
        with self._cond:
            return self._ever_seen

    def workers(self) -> list[str]:
        """The live workers, sorted."""
        with self._cond:
            return sorted(self._alive)

    def wait_for(self, count: int, timeout: float) -> list[str]:
        """Wait up to ``timeout`` [s] until ``count`` workers live; the live ones, sorted."""
        with self._cond:
            self._cond.wait_for(lambda: len(self._alive) >= count, timeout)
            return sorted(self._alive)

    def pick(self, avoid: set[str]) -> str | None:
        """The worker to ask next, preferring those not in ``avoid``; ``None`` if none lives."""
        with self._cond:
            fresh = sorted(self._alive - avoid)
            candidates = fresh or sorted(self._alive)
            if not candidates:
                return None
            shift = next(self._turn) % len(candidates)
            rotated = candidates[shift:] + candidates[:shift]
            return min(rotated, key=lambda w: len(self._inflight.get(w, [])))

    def reserve(self, avoid: set[str]) -> InFlight | None:
        """The worker :meth:`pick` chooses, with the request already counted in flight to it.

        Picking and counting under one lock lets concurrent requests of this client see each
        other, so that they spread over the workers. Use the result as a context manager (see
        :meth:`in_flight`); ``None`` if no worker lives.
        """
        with self._cond:
            worker = self.pick(avoid)
            if worker is None:
                return None
            flight = InFlight(self, worker)
            self._register(worker, flight.token)
            flight.registered = True
            return flight

    def in_flight(self, worker: str) -> InFlight:
        """A cancellation token for one request to ``worker``, cancelled if it disappears.

        Use as a context manager: the token is registered on entry (unless
        :meth:`reserve` did) and withdrawn on exit.
        """
        return InFlight(self, worker)

    def _register(self, worker: str, token: zenoh.CancellationToken) -> None:
        with self._cond:
            self._inflight.setdefault(worker, []).append(token)
            if worker not in self._alive:
                token.cancel()  # type: ignore[no-untyped-call]

    def _withdraw(self, worker: str, token: zenoh.CancellationToken) -> None:
        with self._cond:
            tokens = self._inflight.get(worker, [])
            tokens.remove(token)
            if not tokens:
                self._inflight.pop(worker, None)


class InFlight:
    """One request in flight to a worker of a :class:`WorkerRegistry` (a context manager).

    Attributes:
        worker: The worker asked.
        token: Cancelled when the worker disappears.
        registered: Whether the request is already counted in flight.
    """

    __slots__ = ("registered", "registry", "token", "worker")

    def __init__(self, registry: WorkerRegistry, worker: str) -> None:
        self.registry = registry
        self.worker = worker
        self.token = zenoh.CancellationToken()
        self.registered = False

    def __enter__(self) -> zenoh.CancellationToken:
        if not self.registered:
            self.registry._register(self.worker, self.token)
            self.registered = True
        return self.token

    def __exit__(self, *_exc: object) -> None:
        self.registry._withdraw(self.worker, self.token)
