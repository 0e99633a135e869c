"""MoveIt's messages as armplan's own: a planning scene as a world, a plan request as problems.

Reads ``moveit_msgs/PlanningScene`` and ``moveit_msgs/MotionPlanRequest`` as parsed YAML (as
robowflex and MotionBenchMaker write them) or JSON (ROS 2's field names). Imports ``robots``
only (for the robot's joints, links and frames); the results are the world file format of
:mod:`planners.world` and the plan request JSON of the service.
"""

from __future__ import annotations

from importlib import import_module
from importlib.util import find_spec
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from armplan.moveit.attached import Attachment, allowed_pairs, attachments
    from armplan.moveit.codes import MoveItErrorCode
    from armplan.moveit.exceptions import (
        InvalidGoalError,
        InvalidGroupError,
        InvalidLinkError,
        InvalidObjectError,
        InvalidRobotStateError,
        MessageFormatError,
        MissingJointError,
        MoveItError,
        UnsupportedFrameError,
        UnsupportedShapeError,
    )
    from armplan.moveit.groups import GROUPS, PlanningGroup, resolve_group
    from armplan.moveit.problem import (
        DEFAULT_PLANNER,
        LoadedProblem,
        MoveItProblem,
        SceneParts,
        convert,
        load_problem,
        planning_frame,
        robot_facts,
        scene_parts,
        world_frames,
    )
    from armplan.moveit.request import (
        GoalOption,
        JointRange,
        RequestConversion,
        RobotFacts,
        fixed_values,
        planner_of,
        request_to_plan,
        scaling_factor,
    )
    from armplan.moveit.scene import (
        DEFAULT_FRAMES,
        DEFAULT_INFLUENCE,
        MAX_MESH_TRIANGLES,
        SceneObject,
        WorldConversion,
        objects_of_world,
        placement_of,
        scene_to_world,
    )
    from armplan.moveit.yaml_text import parse_yaml

_EXPORTS: dict[str, str] = {
    "Attachment": "armplan.moveit.attached",
    "allowed_pairs": "armplan.moveit.attached",
    "attachments": "armplan.moveit.attached",
    "MoveItErrorCode": "armplan.moveit.codes",
    "InvalidGoalError": "armplan.moveit.exceptions",
    "InvalidGroupError": "armplan.moveit.exceptions",
    "InvalidLinkError": "armplan.moveit.exceptions",
    "InvalidObjectError": "armplan.moveit.exceptions",
    "InvalidRobotStateError": "armplan.moveit.exceptions",
    "MessageFormatError": "armplan.moveit.exceptions",
    "MissingJointError": "armplan.moveit.exceptions",
    "MoveItError": "armplan.moveit.exceptions",
    "UnsupportedFrameError": "armplan.moveit.exceptions",
    "UnsupportedShapeError": "armplan.moveit.exceptions",
    "GROUPS": "armplan.moveit.groups",
    "PlanningGroup": "armplan.moveit.groups",
    "resolve_group": "armplan.moveit.groups",
    "DEFAULT_PLANNER": "armplan.moveit.problem",
    "LoadedProblem": "armplan.moveit.problem",
    "MoveItProblem": "armplan.moveit.problem",
    "SceneParts": "armplan.moveit.problem",
    "convert": "armplan.moveit.problem",
    "load_problem": "armplan.moveit.problem",
    "parse_yaml": "armplan.moveit.yaml_text",
    "planning_frame": "armplan.moveit.problem",
    "robot_facts": "armplan.moveit.problem",
    "scene_parts": "armplan.moveit.problem",
    "world_frames": "armplan.moveit.problem",
    "GoalOption": "armplan.moveit.request",
    "JointRange": "armplan.moveit.request",
    "RequestConversion": "armplan.moveit.request",
    "RobotFacts": "armplan.moveit.request",
    "fixed_values": "armplan.moveit.request",
    "planner_of": "armplan.moveit.request",
    "request_to_plan": "armplan.moveit.request",
    "scaling_factor": "armplan.moveit.request",
    "DEFAULT_FRAMES": "armplan.moveit.scene",
    "DEFAULT_INFLUENCE": "armplan.moveit.scene",
    "MAX_MESH_TRIANGLES": "armplan.moveit.scene",
    "SceneObject": "armplan.moveit.scene",
    "WorldConversion": "armplan.moveit.scene",
    "objects_of_world": "armplan.moveit.scene",
    "placement_of": "armplan.moveit.scene",
    "scene_to_world": "armplan.moveit.scene",
}
"""Public name → the module that defines it, imported when first read: importing the package
imports none of its modules."""

__all__ = [
    "DEFAULT_FRAMES",
    "DEFAULT_INFLUENCE",
    "DEFAULT_PLANNER",
    "GROUPS",
    "MAX_MESH_TRIANGLES",
    "Attachment",
    "GoalOption",
    "InvalidGoalError",
    "InvalidGroupError",
    "InvalidLinkError",
    "InvalidObjectError",
    "InvalidRobotStateError",
    "JointRange",
    "LoadedProblem",
    "MessageFormatError",
    "MissingJointError",
    "MoveItError",
    "MoveItErrorCode",
    "MoveItProblem",
    "PlanningGroup",
    "RequestConversion",
    "RobotFacts",
    "SceneObject",
    "SceneParts",
    "UnsupportedFrameError",
    "UnsupportedShapeError",
    "WorldConversion",
    "allowed_pairs",
    "attachments",
    "convert",
    "fixed_values",
    "load_problem",
    "objects_of_world",
    "parse_yaml",
    "placement_of",
    "planner_of",
    "planning_frame",
    "request_to_plan",
    "resolve_group",
    "robot_facts",
    "scaling_factor",
    "scene_parts",
    "scene_to_world",
    "world_frames",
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
