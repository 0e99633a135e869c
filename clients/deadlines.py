"""Client-side deadlines of queries: one thread cancels every query whose wait ran out.

A zenoh query's timeout is fixed when it starts; an attempt of :class:`clients.PlanClient`
whose worker says the request is queued waits longer than it first meant to. Its query
therefore starts with the longest timeout it may need, and a :class:`Deadlines` cancels it
(through its cancellation token) at the attempt's own deadline, which a queue notice moves.
Watching a query costs a heap push under a lock: nothing on the path of its replies.
"""

from __future__ import annotations

import heapq
import itertools
import threading
import time

import zenoh


class Watch:
    """One query's deadline (see :meth:`Deadlines.watch`).

    Attributes:
        token: The query's cancellation token, cancelled at the deadline.
        deadline: When the query is cancelled, on the :func:`time.monotonic` clock [s].
        expired: Whether the deadline passed (and the token was cancelled for it).
        ended: Whether the query ended first (nothing more to do).
    """

    __slots__ = ("deadline", "deadlines", "ended", "expired", "token")

    def __init__(
        self, deadlines: Deadlines, token: zenoh.CancellationToken, deadline: float
    ) -> None:
        self.deadlines = deadlines
        self.token = token
        self.deadline = deadline
        self.expired = False
        self.ended = False

    def extend(self, deadline: float) -> None:
        """Move the deadline to ``deadline`` [s] if that is later."""
        self.deadlines._extend(self, deadline)

    def end(self) -> None:
        """The query ended: forget it."""
        self.ended = True


class Deadlines:
    """Cancels the watched queries whose deadline passed, from one thread started on demand.

    Thread-safe. :meth:`close` stops the thread; a later :meth:`watch` starts a new one.
    """

    def __init__(self) -> None:
        self._cond = threading.Condition()
        self._heap: list[tuple[float, int, Watch]] = []
        self._order = itertools.count()
        self._thread: threading.Thread | None = None
        self._closed = False

    def watch(self, token: zenoh.CancellationToken, deadline: float) -> Watch:
        """Cancel ``token`` at ``deadline`` (:func:`time.monotonic` clock [s]) unless ended."""
        found = Watch(self, token, deadline)
        with self._cond:
            if self._thread is None:
                self._thread = threading.Thread(
                    target=self._run, name="query-deadlines", daemon=True
                )
                self._thread.start()
            earliest = not self._heap or deadline < self._heap[0][0]
            heapq.heappush(self._heap, (deadline, next(self._order), found))
            if earliest:
                self._cond.notify()
        return found

    def _extend(self, found: Watch, deadline: float) -> None:
        with self._cond:
            if deadline > found.deadline:
                found.deadline = deadline
                heapq.heappush(self._heap, (deadline, next(self._order), found))

    def close(self) -> None:
        """Stop the thread (the deadlines still watched wait for the next :meth:`watch`)."""
        with self._cond:
            self._closed = True
            self._cond.notify()
            thread = self._thread
        if thread is not None:
            thread.join()
        with self._cond:
            self._closed = False
            self._thread = None

    def _due(self) -> Watch | None:
        """The next watch whose deadline passed, waiting for it; ``None`` once closed."""
        with self._cond:
            while not self._closed:
                heap = self._heap
                while heap and (heap[0][2].ended or heap[0][0] != heap[0][2].deadline):
                    heapq.heappop(heap)  # ended, or moved (pushed again at its new deadline)
                if not heap:
                    self._cond.wait()
                    continue
                left = heap[0][0] - time.monotonic()
                if left > 0.0:
                    self._cond.wait(left)
                    continue
                found = heapq.heappop(heap)[2]
                found.expired = True
                return found
            return None

    def _run(self) -> None:
        while (found := self._due()) is not None:
            found.token.cancel()  # type: ignore[no-untyped-call]
