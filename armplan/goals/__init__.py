"""Goals: what a plan is asked to reach, and the error and Jacobian that drive it there.

A tool position, a tool pose (``log6`` of the frame error), an orientation alone, or a joint
configuration, with the tolerances within which it counts as reached. Imports only
:mod:`robots` among the project's packages.
"""

from __future__ import annotations

from importlib import import_module
from importlib.util import find_spec
from typing import TYPE_CHECKING, Any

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

_EXPORTS: dict[str, str] = {
    "GoalError": "armplan.goals.exceptions",
    "InvalidGoalError": "armplan.goals.exceptions",
    "UnknownGoalFrameError": "armplan.goals.exceptions",
    "DEFAULT_ORIENTATION_WEIGHT": "armplan.goals.defaults",
    "Goal": "armplan.goals.goal",
    "GoalKind": "armplan.goals.goal",
    "rotation_from_quaternion": "armplan.goals.goal",
    "rotation_from_rpy": "armplan.goals.goal",
    "GoalTolerance": "armplan.goals.residuals",
    "Residual": "armplan.goals.residuals",
    "residual": "armplan.goals.residuals",
}
"""Public name → the module that defines it, imported when first read: importing the package
imports none of its modules."""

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


def __getattr__(name: str) -> Any:
    """Import a public name, or a submodule, on first use (PEP 562)."""
    module = _EXPORTS.get(name)
    if module is None:
        if find_spec(f"{__name__}.{name}") is None:
            raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
        return import_module(f"{__name__}.{name}")
    value = getattr(import_module(module), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted({*globals(), *_EXPORTS})
