"""The outcome of a plan: a named, immutable result with a status and a reason."""

from __future__ import annotations

from dataclasses import dataclass
from enum import StrEnum
from typing import TYPE_CHECKING

if TYPE_CHECKING:  # the wire protocol reads Status without loading numpy
    import numpy as np
    from numpy.typing import NDArray

    FloatArray = NDArray[np.float64]


class Status(StrEnum):
    """Why a plan stopped."""

    CONVERGED = "converged"
    """Stopped on the tolerance rule within ``goal_tolerance`` of the goal."""
    STALLED = "stalled"
    """Stopped away from the goal on the tolerance rule (a local minimum) or on the
    no-progress rule (the best goal error stopped falling; the reason names the rule)."""
    MAX_STEPS = "max_steps"
    """Used all ``nb_steps`` points without meeting the tolerance rule."""
    COLLISION = "collision"
    """The path entered an obstacle (``d < 0``)."""
    DIVERGED = "diverged"
    """A configuration, position or control became non-finite."""
    INFEASIBLE = "infeasible"
    """The CLF-CBF QP had no solution (or the solver failed) at ``failed_step``."""
    TIMED_OUT = "timed_out"
    """The compute deadline passed at ``failed_step``; the path so far is returned."""
    CANCELLED = "cancelled"
    """Cancelled at ``failed_step`` (its client went away); the path so far is returned."""
    UNREACHABLE = "unreachable"
    """No configuration reaches the goal: the inverse kinematics the plan asked for found
    none (the reason says what it tried); the path is the start alone."""


@dataclass(frozen=True)
class PlanResult:
    """A plan and how it ended.

    Attributes:
        status: Why the plan stopped.
        reason: One human-readable sentence on why, with the numbers behind it.
        path: Configurations, shape (N, nq).
        tool_path: Tool positions, shape (N, task_dim) [m].
        potential: Total potential ``U`` at every point, shape (N,) (NaN where undefined).
        clearance: Smallest signed obstacle distance at every point, shape (N,) [m].
        steps: Number of steps taken, ``N - 1``.
        min_clearance: Smallest clearance along the path [m].
        final_distance: Distance from the last tool position to the goal [m].
        goal_reached: Whether ``final_distance <= goal_tolerance``.
        failed_step: Index of the point where a collision, divergence, QP failure, the
            compute deadline or a cancellation happened.
        slack: CLF slack ``δ`` per step for CLF-CBF plans, shape (N - 1,) or (N,).
        final_orientation_error: Angle from the goal orientation at the end [rad]; NaN
            without an orientation goal.
        final_joint_error: Largest joint error at the end [rad] or [m]; NaN without a
            configuration goal.
        raw_path_length: Joint-space length of a sampling planner's path before its shortcuts
            [rad]; NaN for the other planners.
    """

    status: Status
    reason: str
    path: FloatArray
    tool_path: FloatArray
    potential: FloatArray
    clearance: FloatArray
    steps: int
    min_clearance: float
    final_distance: float
    goal_reached: bool
    failed_step: int | None = None
    slack: FloatArray | None = None
    final_orientation_error: float = float("nan")
    final_joint_error: float = float("nan")
    raw_path_length: float = float("nan")

    def __post_init__(self) -> None:
        for arr in (self.path, self.tool_path, self.potential, self.clearance, self.slack):
            if arr is not None:
                arr.setflags(write=False)

    @property
    def succeeded(self) -> bool:
        """Whether the plan converged to the goal."""
        return self.status is Status.CONVERGED
