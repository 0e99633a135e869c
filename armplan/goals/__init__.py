"""Goals: what a plan is asked to reach, and the error and Jacobian that drive it there.

A tool position, a tool pose (``log6`` of the frame error), an orientation alone, or a joint
configuration, with the tolerances within which it counts as reached. Imports only
:mod:`robots` among the project's packages.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import lazy_loader

if TYPE_CHECKING:
    from armplan.goals.defaults import DEFAULT_ORIENTATION_WEIGHT
    from armplan.goals.exceptions import GoalError, InvalidGoalError, UnknownGoalFrameError
    from armplan.goals.goal import (
        Goal,
        GoalKind,
        rotation_from_quaternion,
        rotation_from_rpy,
    )
    from armplan.goals.residuals import GoalTolerance, Residual, residual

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

__getattr__, __dir__, _ = lazy_loader.attach(
    __name__,
    submodules=["defaults", "exceptions", "goal", "residuals"],
    submod_attrs={
        "exceptions": ["GoalError", "InvalidGoalError", "UnknownGoalFrameError"],
        "defaults": ["DEFAULT_ORIENTATION_WEIGHT"],
        "goal": ["Goal", "GoalKind", "rotation_from_quaternion", "rotation_from_rpy"],
        "residuals": ["GoalTolerance", "Residual", "residual"],
    },
)
"""Public names and submodules, imported when first read: importing the package imports none
of its modules."""
