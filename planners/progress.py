"""A read-only window on a plan in progress: its step, distance to the goal, clearance so far.

:func:`planners.descent.descend` shows a :class:`ProgressProbe` its path buffer; anyone may
then take a :class:`ProgressSnapshot` from another thread while the loop runs (the compiled
loops write the buffer with the GIL released). Reading never changes the plan: a snapshot is a
copy of the rows written so far, located by the clearance column, which is NaN until written.
"""

from __future__ import annotations

import math
import threading
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from planners.compiled import PathBuffer

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class ProgressSnapshot:
    """Where a plan is.

    Attributes:
        step: Index of the last point written.
        nb_steps: The plan's point budget.
        distance_to_goal: Its tool position to the goal position [m].
        min_clearance: Smallest protected distance so far [m].
    """

    step: int
    nb_steps: int
    distance_to_goal: float
    min_clearance: float


class ProgressProbe:
    """Shown a plan's buffer by the descent loop; gives snapshots of it to other threads."""

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self._buffer: PathBuffer | None = None
        self._goal: FloatArray = np.zeros(0)

    def attach(self, buffer: PathBuffer, goal: FloatArray) -> None:
        """Watch ``buffer``, a plan toward the tool position ``goal`` (task_dim,) [m]."""
        with self._lock:
            self._buffer = buffer
            self._goal = np.array(goal, dtype=float)

    def snapshot(self) -> ProgressSnapshot | None:
        """The plan's state now, or ``None`` before its first point is written."""
        with self._lock:
            buffer, goal = self._buffer, self._goal
        if buffer is None:
            return None
        clearance = np.array(buffer.clearance)  # one read: the loop goes on meanwhile
        unwritten = np.flatnonzero(np.isnan(clearance))
        written = int(unwritten[0]) if unwritten.size else clearance.size
        if written == 0:
            return None
        k = written - 1
        tool = np.array(buffer.tool_path[k], dtype=float)
        return ProgressSnapshot(
            step=k,
            nb_steps=int(clearance.size),
            distance_to_goal=float(np.linalg.norm(tool - goal[: tool.size])),
            min_clearance=float(np.min(clearance[:written])) if written else math.inf,
        )
