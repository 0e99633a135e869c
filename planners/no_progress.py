"""The no-progress rule of the descent loops: a plan that stops getting nearer its goal ends.

The goal error at point ``k`` is ``e_k = ||e||``, the norm of the goal's residual that the
attractive potential ``U_attr = ||e||^p`` already holds (the tool's distance to a position
goal [m], the weighted pose or orientation error [m], ``||q − q_goal||`` for a configuration
goal). Its best so far is ``b_k = min(e_0, ..., e_k)``. With a window of ``K`` steps and a
ratio ``r``, the plan stops at the first point ``k ≥ K`` where

    ``b_k > (1 − r) · b_{k−K}``  and  ``b_k > e_floor``,

that is where the best goal error has fallen by less than the share ``r`` over the last ``K``
steps while still :data:`NEAR_GOAL` times farther than the goal's tolerances
(:func:`error_floor`). The best is a running minimum, so a path that chatters along an
obstacle (its error going up and down) stops ``K`` steps after its last best, whatever it does
meanwhile. A path whose error shrinks by a share ``ρ`` per step passes the rule for
``(1 − ρ)^K ≤ 1 − r`` (about ``ρ ≥ r / K``), and one whose error shrinks by a constant amount
``c`` per step passes it while ``K c ≥ r e``: nearer the goal it passes more easily. Near the
goal, where a plan may dither at the scale of its tolerances before the goal's own stop, the
rule rests. A path whose error stays above its best for ``K`` steps (a detour) is stopped, even
if it would come back. Steps are counted, not seconds, so a plan stops at the same step on
every machine.

Both compiled loops (``planners/_native.cpp``) and :func:`planners.descent.descend` keep
``b_k`` in the path buffer's ``best_error`` and read the rule from it, with the same
operations in the same order.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from armplan.goals import Goal, GoalKind
from planners.params import DescentParams

FloatArray = NDArray[np.float64]

NEAR_GOAL = 10.0
"""The rule rests while the best goal error is within this many times the error of a point
at the edge of the goal's tolerances."""


def error_floor(goal: Goal, params: DescentParams, nv: int) -> float:
    """The goal error below which the rule rests: :data:`NEAR_GOAL` times the tolerances'.

    The tolerances' error is ``goal_tolerance`` for a position goal, ``w ·
    orientation_tolerance`` for an orientation goal (``w`` the goal's orientation weight
    [m/rad]), the two combined for a pose, and ``√nv · joint_tolerance`` for a configuration.

    Args:
        goal: The plan's goal.
        params: Its loop parameters (the tolerances).
        nv: The robot's velocities.
    """
    position, joint = params.goal_tolerance, params.joint_tolerance
    orientation = goal.orientation_weight * params.orientation_tolerance
    edge = {
        GoalKind.POSITION: position,
        GoalKind.ORIENTATION: orientation,
        GoalKind.POSE: math.hypot(position, orientation),
        GoalKind.CONFIGURATION: math.sqrt(nv) * joint,
    }[goal.kind]
    return NEAR_GOAL * edge


def goal_error(attractive: float, power: int) -> float:
    """``||e||`` from ``U_attr = ||e||^p`` (``p`` is 1 or 2)."""
    return attractive if power == 1 else math.sqrt(attractive)


def running_best(best: FloatArray, k: int, error: float) -> float:
    """``b_k = min(b_{k−1}, e_k)`` (``e_0`` at the start), as both loops compute it.

    Args:
        best: The buffer's ``best_error``; rows before ``k`` hold ``b_0 ... b_{k−1}``.
        k: The point's index.
        error: ``e_k``.
    """
    if k == 0:
        return error
    before = float(best[k - 1])
    return error if error < before else before


def no_progress(
    best: FloatArray, k: int, window: int | None, ratio: float, floor: float = 0.0
) -> bool:
    """Whether the rule stops the plan at point ``k``.

    That is ``k ≥ K``, ``b_k > (1 − r) b_{k−K}`` and ``b_k > floor``.

    Args:
        best: The buffer's ``best_error``, rows ``0 ... k`` written.
        k: The point's index.
        window: ``K`` [steps], or ``None`` for no rule.
        ratio: ``r``.
        floor: The goal error below which the rule rests (:func:`error_floor`).
    """
    if window is None or k < window:
        return False
    b = float(best[k])
    return b > floor and b > (1.0 - ratio) * float(best[k - window])


def describe(best: FloatArray, k: int, window: int, ratio: float, error: float, unit: str) -> str:
    """The rule's stop in words.

    E.g. ``no progress in the last 50 steps: goal error 0.281 m, best 0.263 m at step 138
    (less than 1% below 0.2644 m, the best at step 99)``.

    Args:
        best: The buffer's ``best_error``, rows ``0 ... k`` written.
        k: The point where the rule stopped the plan.
        window: ``K`` [steps].
        ratio: ``r``.
        error: ``e_k``.
        unit: The error's unit, e.g. ``" m"``.
    """
    b = float(best[k])
    at = int(np.flatnonzero(best[: k + 1] == b)[0])
    return (
        f"no progress in the last {window} steps: goal error {error:.3g}{unit}, best "
        f"{b:.3g}{unit} at step {at} (less than {ratio * 100:g}% below "
        f"{float(best[k - window]):.4g}{unit}, the best at step {k - window})"
    )
