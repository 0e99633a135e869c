"""Leaving the margin: a start clear of contact but closer than the margin moves out first.

A start with ``0 < d < margin`` (its smallest protected distance) is not in collision, but every
planner's rows would hold it where it is. :func:`leave_margin` steps it out with the CBF safety
filter and a zero reference velocity: the rows ``∇hᵢᵀ u ≥ −c_h (hᵢ − b)`` of the rows with
``hᵢ < 0`` ask for ``ḣᵢ > 0``, the smallest such velocity, aimed a little beyond the margin so
that it is crossed. Every point is checked: none is closer to anything than the start, and the
last is outside the margin. :func:`prepend` joins the way out to the plan made from its end.
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import StrEnum
from typing import Final

import numpy as np
from numpy.typing import NDArray

from planners.descent import evaluate_path
from planners.problem import Problem
from planners.result import PlanResult
from planners.safety_filter import FilterStatus, SafetyFilter

FloatArray = NDArray[np.float64]

MAX_STEPS: Final = 400
"""Most steps of a way out of the margin."""
MAX_JOINT_STEP: Final = 0.01
"""Largest joint change of one step [rad] or [m]."""
TIME_STEP: Final = 0.02
"""Time of one filter step [s] (shortened so that no joint moves more than
:data:`MAX_JOINT_STEP`); with the filter's rate of 5 1/s, the shortfall ``margin + aim − d``
shrinks by a tenth per step."""
AIM_SHARE: Final = 0.25
"""How far beyond the margin the way out aims, as a share of the margin (at least
:data:`MIN_AIM`): the filter's barrier approaches its target without reaching it, so the
target lies past the margin; the way out ends halfway there, at ``margin + aim / 2``, where
the repulsive potential of the plan that follows is no longer steep."""
MIN_AIM: Final = 1e-3
"""Least aim beyond the margin [m]."""
HALVINGS: Final = 6
"""Times a step is halved when it would bring the robot closer than the start."""


class EscapeStatus(StrEnum):
    """How leaving the margin ended."""

    CLEAR = "clear"
    """The start is outside the margin already: nothing to leave."""
    LEFT = "left"
    """The path reached a point outside the margin."""
    STUCK = "stuck"
    """No step leaves the margin without coming closer than the start (or the filter's QP has
    no solution, or the steps ran out)."""


@dataclass(frozen=True)
class Escape:
    """A way out of the margin.

    Attributes:
        status: How it ended.
        path: Configurations from the start to the first one at least ``margin + aim / 2``
            from everything (:data:`AIM_SHARE`), (k + 1, nq); the start alone when ``clear`` or
            ``stuck``.
        start_distance: Smallest protected signed distance at the start [m].
        end_distance: The same at the last point [m].
        margin: The problem's margin [m].
        closest: The row of the start's smallest distance (e.g. ``panda_link7 / sphere 0``).
        reason: One sentence on how it ended, with its numbers.
    """

    status: EscapeStatus
    path: FloatArray
    start_distance: float
    end_distance: float
    margin: float
    closest: str
    reason: str

    @property
    def steps(self) -> int:
        """Steps of the way out."""
        return len(self.path) - 1

    @property
    def length(self) -> float:
        """Joint-space length of the way out [rad] or [m]."""
        return float(np.linalg.norm(np.diff(self.path, axis=0), axis=1).sum())

    @property
    def end(self) -> FloatArray:
        """The configuration the plan proper starts from."""
        out: FloatArray = self.path[-1]
        return out


def smallest_distance(problem: Problem, q: FloatArray) -> tuple[float, int]:
    """The smallest protected signed distance at ``q`` [m] and its row (``inf``, -1 without)."""
    barrier = problem.protection.barrier(problem.robot.kinematics(q))
    if barrier.distance.size == 0:
        return float("inf"), -1
    row = int(np.argmin(barrier.distance))
    return float(barrier.distance[row]), row


def leave_margin(problem: Problem, *, max_steps: int = MAX_STEPS) -> Escape:
    """Step a start that is closer than the margin (but clear of contact) out of the margin.

    Args:
        problem: The problem; its start's smallest protected distance ``d`` is > 0.
        max_steps: Most steps.

    Returns:
        The way out: ``clear`` when ``d > margin`` already, ``left`` once a point is outside the
        margin (every point as far from everything as the start at least), else ``stuck``.
    """
    q = np.array(problem.start, dtype=float)
    d0, row = smallest_distance(problem, q)
    label = problem.protection.label(row) if row >= 0 else ""
    margin = problem.margin

    def ended(status: EscapeStatus, path: list[FloatArray], d: float, reason: str) -> Escape:
        return Escape(status, np.array(path), d0, d, margin, label, reason)

    if d0 > margin:
        return ended(EscapeStatus.CLEAR, [q], d0, "the start is outside the margin")
    aim = max(AIM_SHARE * margin, MIN_AIM)
    safety = SafetyFilter(
        problem.robot,
        problem.world,
        protect=problem.protect,
        margin=margin + aim,
        self_collision=problem.self_collision,
    )
    path, d, why = [q], d0, f"the steps ran out ({max_steps})"
    zero = np.zeros(problem.robot.nv)
    lower, upper = problem.robot.lower_limits, problem.robot.upper_limits
    for _ in range(max_steps):
        answer = safety.compute(q, zero)
        if answer.status is FilterStatus.INFEASIBLE:
            why = f"the safety filter found no way out: {answer.reason}"
            break
        speed = float(np.max(np.abs(answer.qdot)))
        if speed == 0.0:
            why = "the safety filter asks for no motion"
            break
        dt = min(TIME_STEP, MAX_JOINT_STEP / speed)
        for _ in range(HALVINGS + 1):
            moved = np.clip(q + dt * answer.qdot, lower, upper)
            d_moved, _ = smallest_distance(problem, moved)
            if d_moved >= d0:
                break
            dt *= 0.5
        else:
            why = f"every step, halved {HALVINGS} times, comes closer than the start"
            break
        q, d = moved, d_moved
        path.append(q)
        if d >= margin + 0.5 * aim:
            return ended(
                EscapeStatus.LEFT,
                path,
                d,
                f"left the margin {margin:g} m in {len(path) - 1} steps: {label} from "
                f"d = {d0:.4g} m to the nearest distance {d:.4g} m",
            )
    return ended(
        EscapeStatus.STUCK,
        path[:1],
        d0,
        f"no way out of the margin {margin:g} m keeps every point as far from everything as "
        f"the start (d = {d0:.4g} m from {label}): {why}",
    )


def prepend(escape: Escape, result: PlanResult, problem: Problem) -> PlanResult:
    """The plan made from ``escape.end``, preceded by the way out of the margin.

    The way out's points are evaluated like a descent's (tool position, potential, clearance);
    step indices (``failed_step``) and ``steps`` count them too; the CLF slack of its steps is
    NaN (there is no CLF row on the way out); a sampling planner's ``raw_path_length`` adds
    the way out's length.

    Args:
        escape: The way out (``left``).
        result: The plan from its last point.
        problem: The original problem (from the start inside the margin).
    """
    if escape.steps == 0:
        return result
    head = escape.path[:-1]
    tool, values, clearance = evaluate_path(problem, head)
    k = len(head)
    slack = None
    if result.slack is not None:
        slack = np.concatenate([np.full(k, np.nan), result.slack])
    all_clearance = np.concatenate([clearance, result.clearance])
    return PlanResult(
        status=result.status,
        reason=result.reason,
        path=np.concatenate([head, result.path]),
        tool_path=np.concatenate([tool, result.tool_path]),
        potential=np.concatenate([values, result.potential]),
        clearance=all_clearance,
        steps=result.steps + k,
        min_clearance=float(np.min(all_clearance)),
        final_distance=result.final_distance,
        goal_reached=result.goal_reached,
        failed_step=None if result.failed_step is None else result.failed_step + k,
        slack=slack,
        final_orientation_error=result.final_orientation_error,
        final_joint_error=result.final_joint_error,
        raw_path_length=result.raw_path_length + escape.length,
    )
