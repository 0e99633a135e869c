"""Intermediate replies of a plan in progress, at a bounded rate, from a thread of their own."""

from __future__ import annotations

import logging
import math
import threading
import time
from collections.abc import Callable
from types import TracebackType

from planners.progress import ProgressProbe
from service.protocol import PROGRESS_RATE_HZ, ProgressReply

LOG = logging.getLogger(__name__)

ProgressSink = Callable[[ProgressReply], None]
"""Where progress replies go (e.g. the worker's intermediate replies to the query)."""


class ProgressReporter:
    """While open, sends ``sink`` a :class:`ProgressReply` of ``probe`` at most ``rate`` a second.

    Only a new step is sent; a sink that raises ends the reporting (the plan goes on).

    Args:
        probe: Shown the plan's buffer by the descent loop.
        sink: Receives each reply.
        request_id: The request's id, echoed in every reply.
        rate: Most replies per second.
    """

    def __init__(
        self,
        probe: ProgressProbe,
        sink: ProgressSink,
        request_id: str | None,
        rate: float = PROGRESS_RATE_HZ,
    ) -> None:
        self.probe = probe
        self.sink = sink
        self.request_id = request_id
        self.period = 1.0 / rate
        self.sent = 0
        self._stop = threading.Event()
        self._began = time.perf_counter()
        self._thread = threading.Thread(target=self._run, name="plan-progress", daemon=True)

    def __enter__(self) -> ProgressReporter:
        self._began = time.perf_counter()
        self._thread.start()
        return self

    def __exit__(
        self,
        kind: type[BaseException] | None,
        exc: BaseException | None,
        traceback: TracebackType | None,
    ) -> None:
        self._stop.set()
        self._thread.join()

    def _run(self) -> None:
        last = -1
        while not self._stop.wait(self.period):
            snapshot = self.probe.snapshot()
            if snapshot is None or snapshot.step == last:
                continue
            last = snapshot.step
            clearance = snapshot.min_clearance
            reply = ProgressReply(
                id=self.request_id,
                step=snapshot.step,
                nb_steps=snapshot.nb_steps,
                distance_to_goal=snapshot.distance_to_goal,
                min_clearance=clearance if math.isfinite(clearance) else None,
                elapsed_s=time.perf_counter() - self._began,
            )
            try:
                self.sink(reply)
            except Exception:  # the querier may be gone: the plan goes on, unreported
                LOG.info("progress reporting ended", exc_info=True)
                return
            self.sent += 1
