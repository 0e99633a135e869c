"""Goals: what a plan is asked to reach, and the error and Jacobian that drive it there.

A tool position, a tool pose (``log6`` of the frame error), an orientation alone, or a joint
configuration, with the tolerances within which it counts as reached. Imports only
:mod:`robots` among the project's packages.
"""

from armplan.goals.exceptions import GoalError, InvalidGoalError, UnknownGoalFrameError
from armplan.goals.goal import (
    DEFAULT_ORIENTATION_WEIGHT,
    Goal,
    GoalKind,
    rotation_from_quaternion,
    rotation_from_rpy,
)
from armplan.goals.residual import GoalTolerance, Residual, residual

__all__ = [
    "DEFAULT_ORIENTATION_WEIGHT",
    "Goal",
    "GoalError",
    "GoalKind",
    "GoalTolerance",
    "InvalidGoalError",
    "Residual",
    "UnknownGoalFrameError",
    "residual",
    "rotation_from_quaternion",
    "rotation_from_rpy",
]
