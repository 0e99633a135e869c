"""A sampling-based planner for when the local planners are stuck: OMPL's RRT-Connect.

:class:`RrtConnectPlanner` plans in joint space within the joint limits with the problem's
world, whole-body and self-collision checks and margin (the certified checks of
:mod:`trajectories`), to the goal configuration or to inverse-kinematics solutions of a
position or pose goal, and returns a :class:`planners.PlanResult` like the other planners.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import lazy_loader

if TYPE_CHECKING:
    from armplan.rrt.exceptions import InvalidRrtParameterError, RrtError
    from armplan.rrt.params import RrtParams
    from armplan.rrt.planner import RrtConnectPlanner
    from armplan.rrt.search import Search, SearchStatus, connect
    from armplan.rrt.targets import Targets, TargetStatus, find_targets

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

__getattr__, __dir__, _ = lazy_loader.attach(
    __name__,
    submodules=["collision", "exceptions", "params", "planner", "search", "targets"],
    submod_attrs={
        "exceptions": ["InvalidRrtParameterError", "RrtError"],
        "params": ["RrtParams"],
        "planner": ["RrtConnectPlanner"],
        "search": ["Search", "SearchStatus", "connect"],
        "targets": ["Targets", "TargetStatus", "find_targets"],
    },
)
"""Public names and submodules, imported when first read: importing the package imports none
of its modules."""
