"""A sampling-based planner for when the local planners are stuck: OMPL's RRT-Connect.

:class:`RrtConnectPlanner` plans in joint space within the joint limits with the problem's
world, whole-body and self-collision checks and margin (the certified checks of
:mod:`trajectories`), to the goal configuration or to inverse-kinematics solutions of a
position or pose goal, and returns a :class:`planners.PlanResult` like the other planners.
"""

from __future__ import annotations

from importlib import import_module
from importlib.util import find_spec
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from armplan.rrt.exceptions import InvalidRrtParameterError, RrtError
    from armplan.rrt.params import RrtParams
    from armplan.rrt.planner import RrtConnectPlanner
    from armplan.rrt.search import Search, SearchStatus, connect
    from armplan.rrt.targets import Targets, TargetStatus, find_targets

_EXPORTS: dict[str, str] = {
    "InvalidRrtParameterError": "armplan.rrt.exceptions",
    "RrtError": "armplan.rrt.exceptions",
    "RrtParams": "armplan.rrt.params",
    "RrtConnectPlanner": "armplan.rrt.planner",
    "Search": "armplan.rrt.search",
    "SearchStatus": "armplan.rrt.search",
    "connect": "armplan.rrt.search",
    "Targets": "armplan.rrt.targets",
    "TargetStatus": "armplan.rrt.targets",
    "find_targets": "armplan.rrt.targets",
}
"""Public name → the module that defines it, imported when first read: importing the package
imports none of its modules."""

__all__ = [
    "InvalidRrtParameterError",
    "RrtConnectPlanner",
    "RrtError",
    "RrtParams",
    "Search",
    "SearchStatus",
    "TargetStatus",
    "Targets",
    "connect",
    "find_targets",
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
