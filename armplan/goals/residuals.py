"""A goal's error at one configuration, with its Jacobian, and when the goal counts as reached.

The pose error is Pinocchio's ``log6`` of the tool frame seen from the goal,
``e = S · log6(G⁻¹ M(q))``, whose Jacobian is ``S · Jlog6(G⁻¹ M) · J_local(q)`` (``J_local`` the
frame Jacobian in the frame's own axes) and ``S = diag(1, 1, 1, w, w, w)`` weighs the rotation
part by the orientation weight ``w`` [m/rad]. An orientation goal keeps the rotation rows, a
position goal is ``p(q) − p_goal`` with the world-aligned translational Jacobian, a
configuration goal ``q − q_goal`` with the identity.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pinocchio as pin
from numpy.typing import NDArray

from armplan.goals.exceptions import InvalidGoalError
from armplan.goals.goal import Goal, GoalKind
from robots import KinematicState, Robot, frame_jacobian

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class Residual:
    """A goal's error at one configuration.

    Attributes:
        vector: The error ``e``, (k,) ([m] and weighted [rad], or joint units).
        jacobian: ``de / dq``, (k, nv).
        position: Tool position of the goal's frame, (3,) [m].
        position_error: ``||p − p_goal||`` [m]; NaN without a position part.
        orientation_error: Angle of the rotation from the goal's orientation [rad]; NaN
            without an orientation part.
        joint_error: Largest ``|q_i − q_goal,i|`` [rad] or [m]; NaN unless a configuration.
    """

    vector: FloatArray
    jacobian: FloatArray
    position: FloatArray
    position_error: float
    orientation_error: float
    joint_error: float

    @property
    def norm(self) -> float:
        """``||e||``."""
        return math.sqrt(float(self.vector @ self.vector))


@dataclass(frozen=True)
class GoalTolerance:
    """When a goal counts as reached.

    Attributes:
        position: Largest position error [m].
        orientation: Largest orientation error [rad].
        joint: Largest joint error of a configuration goal [rad] or [m].
    """

    position: float = 1e-3
    orientation: float = 1e-2
    joint: float = 1e-3

    def __post_init__(self) -> None:
        for name, field in (
            ("position", "goal_tolerance"),
            ("orientation", "orientation_tolerance"),
            ("joint", "joint_tolerance"),
        ):
            value = getattr(self, name)
            if not (isinstance(value, int | float) and math.isfinite(value) and value > 0.0):
                raise InvalidGoalError(
                    f"{field} = {value!r}; it must be a finite number > 0", field
                )

    def reached(self, residual: Residual) -> bool:
        """Whether every part of the goal is within its tolerance (NaN parts are absent)."""
        return not (
            residual.position_error > self.position
            or residual.orientation_error > self.orientation
            or residual.joint_error > self.joint
        )

    def describe(self, residual: Residual) -> str:
        """The errors against the tolerances, e.g. ``0.8 mm (tolerance 1 mm)``."""
        parts = []
        if not math.isnan(residual.position_error):
            parts.append(
                f"{residual.position_error * 1e3:.3g} mm from the goal position (tolerance "
                f"{self.position * 1e3:g} mm)"
            )
        if not math.isnan(residual.orientation_error):
            parts.append(
                f"{residual.orientation_error:.3g} rad from the goal orientation (tolerance "
                f"{self.orientation:g} rad)"
            )
        if not math.isnan(residual.joint_error):
            parts.append(
                f"{residual.joint_error:.3g} from the goal configuration (tolerance {self.joint:g})"
            )
        return ", ".join(parts)


def _frame_position(robot: Robot, state: KinematicState, frame_id: int) -> FloatArray:
    if frame_id == robot.tool_frame_id:
        return np.asarray(state.position)
    return np.array(robot.data.oMf[frame_id].translation)


def residual(goal: Goal, robot: Robot, state: KinematicState) -> Residual:
    """The error of ``goal`` at ``state`` and its Jacobian.

    Raises:
        robots.StaleStateError: The robot's data was updated after ``state``.
    """
    robot.require_current(state)
    nan = math.nan
    model, data = robot.model, robot.data
    fid = goal.frame_id
    if goal.kind is GoalKind.CONFIGURATION:
        target = np.asarray(goal.configuration)
        e = np.asarray(state.q) - target
        position = _frame_position(robot, state, fid)
        return Residual(e, np.eye(e.size), position, nan, nan, float(np.abs(e).max(initial=0.0)))
    if goal.kind is GoalKind.POSITION:
        target = np.asarray(goal.position)
        if fid == robot.tool_frame_id:
            position, jac = np.asarray(state.position), np.asarray(state.jacobian)
        else:
            position = np.array(data.oMf[fid].translation)
            jac = frame_jacobian(model, data, fid, pin.LOCAL_WORLD_ALIGNED)[:3]
        e = position - target
        return Residual(e, jac, position, math.sqrt(float(e @ e)), nan, nan)
    placement = data.oMf[fid]
    error = goal.placement.actInv(placement)
    log = np.asarray(pin.log6(error).vector)
    jac = pin.Jlog6(error) @ frame_jacobian(model, data, fid, pin.LOCAL)
    position = np.array(placement.translation)
    angle = float(np.linalg.norm(log[3:]))
    w = goal.orientation_weight
    if goal.kind is GoalKind.ORIENTATION:
        return Residual(w * log[3:], w * jac[3:], position, nan, angle, nan)
    weights = np.array([1.0, 1.0, 1.0, w, w, w])
    offset = position - np.asarray(goal.position)
    return Residual(
        weights * log,
        weights[:, None] * jac,
        position,
        math.sqrt(float(offset @ offset)),
        angle,
        nan,
    )
