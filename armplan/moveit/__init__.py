"""MoveIt's messages as armplan's own: a planning scene as a world, a plan request as problems.

Reads ``moveit_msgs/PlanningScene`` and ``moveit_msgs/MotionPlanRequest`` as parsed YAML (as
robowflex and MotionBenchMaker write them) or JSON (ROS 2's field names). Imports ``robots``
only (for the robot's joints, links and frames); the results are the world file format of
:mod:`planners.world` and the plan request JSON of the service.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import lazy_loader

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

__getattr__, __dir__, _ = lazy_loader.attach(
    __name__,
    submodules=[
        "attached",
        "codes",
        "exceptions",
        "fields",
        "groups",
        "problem",
        "request",
        "scene",
        "yaml_text",
    ],
    submod_attrs={
        "attached": ["Attachment", "allowed_pairs", "attachments"],
        "codes": ["MoveItErrorCode"],
        "exceptions": [
            "InvalidGoalError",
            "InvalidGroupError",
            "InvalidLinkError",
            "InvalidObjectError",
            "InvalidRobotStateError",
            "MessageFormatError",
            "MissingJointError",
            "MoveItError",
            "UnsupportedFrameError",
            "UnsupportedShapeError",
        ],
        "groups": ["GROUPS", "PlanningGroup", "resolve_group"],
        "problem": [
            "DEFAULT_PLANNER",
            "LoadedProblem",
            "MoveItProblem",
            "SceneParts",
            "convert",
            "load_problem",
            "planning_frame",
            "robot_facts",
            "scene_parts",
            "world_frames",
        ],
        "yaml_text": ["parse_yaml"],
        "request": [
            "GoalOption",
            "JointRange",
            "RequestConversion",
            "RobotFacts",
            "fixed_values",
            "planner_of",
            "request_to_plan",
            "scaling_factor",
        ],
        "scene": [
            "DEFAULT_FRAMES",
            "DEFAULT_INFLUENCE",
            "MAX_MESH_TRIANGLES",
            "SceneObject",
            "WorldConversion",
            "objects_of_world",
            "placement_of",
            "scene_to_world",
        ],
    },
)
"""Public names and submodules, imported when first read: importing the package imports none
of its modules."""
