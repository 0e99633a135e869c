"""The goal configurations of a sampling-based plan: the goal itself, or several IK solutions."""

from __future__ import annotations

import time
from dataclasses import dataclass
from enum import StrEnum
from typing import Protocol

import numpy as np
from numpy.typing import ArrayLike, NDArray

from armplan.goals import GoalTolerance
from armplan.ik import IkParams, IkResult, IkStatus, solve_ik
from planners import CancelFlag, Problem
from robots.distance_text import apart_text

FloatArray = NDArray[np.float64]

DISTINCT = 1e-2
"""Largest joint difference below which two IK solutions count as one [rad]."""
EXTRA_SHARE = 2
"""The further solutions may take this many times the first one's IK attempts, together [-]."""


class ConfigurationCheck(Protocol):
    """What the goal search needs of a checker.

    :class:`trajectories.SegmentChecker` and :class:`rrt.collision.CollisionChecker` both are.
    """

    def clear_at(self, q: ArrayLike) -> bool:
        """Whether ``q`` is inside the joint limits and clear by the margin."""

    def h(self, q: FloatArray) -> tuple[FloatArray, FloatArray]:
        """Barrier values ``d − margin`` and distances of every row at ``q`` [m]."""


class TargetStatus(StrEnum):
    """Whether goal configurations were found."""

    FOUND = "found"
    """At least one goal configuration, clear by the margin."""
    UNREACHABLE = "unreachable"
    """None: the goal configuration is not clear, or no IK seed reached the goal."""
    TIMED_OUT = "timed_out"
    """None within the inverse kinematics' share of the budget."""
    CANCELLED = "cancelled"
    """The caller asked to stop."""


@dataclass(frozen=True)
class Targets:
    """Goal configurations for the search.

    Attributes:
        status: Whether any was found.
        configurations: The goal configurations, each (nq,), distinct.
        reason: One sentence on how they were found, or why none was.
        seconds: Wall time [s].
    """

    status: TargetStatus
    configurations: tuple[FloatArray, ...]
    reason: str
    seconds: float


def find_targets(
    problem: Problem,
    checker: ConfigurationCheck,
    tolerance: GoalTolerance,
    *,
    count: int,
    seed: int,
    time_limit: float,
    cancel: CancelFlag | None = None,
) -> Targets:
    """The goal configuration of a configuration goal, else up to ``count`` IK solutions.

    The IK (:func:`ik.solve_ik`, the problem's margin, protection and self pairs) runs from
    ``seed``, ``seed + 1``, …, the start the first solve's first seed, until ``count`` distinct
    solutions, ``2 count`` solves or ``time_limit`` [s]; once the first solution is found, the
    others get :data:`EXTRA_SHARE` times its IK attempts (seeds tried) together, so that the
    solutions depend on ``seed`` alone, not on the machine's speed, unless ``time_limit``
    passes first. Each solution is checked clear by ``checker``.
    """
    began = time.perf_counter()
    goal = problem.goal_spec
    if goal.configuration is not None:
        q = np.asarray(goal.configuration, dtype=float)
        if checker.clear_at(q):
            return Targets(TargetStatus.FOUND, (q,), "the goal configuration", _since(began))
        h, d = checker.h(q)
        row = int(np.argmin(h))
        why = (
            f"the goal configuration is {apart_text(d[row], problem.protection.label(row))} "
            f"(margin {problem.margin:g} m)"
            if h.size
            else "the goal configuration is outside the joint limits"
        )
        return Targets(TargetStatus.UNREACHABLE, (), why, _since(began))
    found: list[FloatArray] = []
    last: IkResult | None = None
    attempt = 0
    tried = 0  # IK attempts (seeds) so far
    extra: int | None = None  # IK attempts left to the further solutions, once one is found
    while len(found) < count and (extra is None or extra > 0):
        left = time_limit - (time.perf_counter() - began)
        if cancel is not None and cancel.is_set:
            return Targets(TargetStatus.CANCELLED, tuple(found), "cancelled", _since(began))
        if left <= 0.0:
            break
        params = IkParams(
            attempts=IkParams.attempts if extra is None else min(IkParams.attempts, extra),
            seed=seed + attempt,
            time_limit=left,
            position=tolerance.position,
            orientation=tolerance.orientation,
            joint=tolerance.joint,
        )
        last = solve_ik(
            problem.robot, problem.world, goal, params=params,
            initial=problem.start if attempt == 0 else None, margin=problem.margin,
            self_collision=problem.self_collision, protect=problem.protect, cancel=cancel,
        )  # fmt: skip
        attempt += 1
        tried += len(last.attempts)
        if extra is not None:
            extra -= len(last.attempts)
        if last.status is IkStatus.NOT_REACHED and not last.attempts:
            break  # out of reach: no seed can do better
        if last.found and last.configuration is not None:
            q = np.array(last.configuration, dtype=float)
            if checker.clear_at(q) and all(np.abs(q - f).max() > DISTINCT for f in found):
                found.append(q)
                if len(found) == 1:  # the others may take EXTRA_SHARE times as many seeds
                    extra = EXTRA_SHARE * tried
        elif last.status in (IkStatus.TIMED_OUT, IkStatus.CANCELLED):
            break
        if attempt >= 2 * count:  # e.g. a goal with fewer solutions than asked for
            break
    seconds = _since(began)
    if found:
        return Targets(
            TargetStatus.FOUND, tuple(found),
            f"{len(found)} inverse-kinematics solution{'s' if len(found) > 1 else ''} "
            f"in {seconds:.3g} s", seconds,
        )  # fmt: skip
    why = last.reason if last is not None else "no time left for the inverse kinematics"
    status = (
        TargetStatus.TIMED_OUT
        if last is None or last.status is IkStatus.TIMED_OUT
        else TargetStatus.UNREACHABLE
    )
    if last is not None and last.status is IkStatus.CANCELLED:
        status = TargetStatus.CANCELLED
    return Targets(status, (), f"no goal configuration: {why}", seconds)


def _since(began: float) -> float:
    return time.perf_counter() - began
