"""MoveIt's messages as armplan's own: a planning scene as a world, a plan request as a problem.

Reads ``moveit_msgs/PlanningScene`` and ``moveit_msgs/MotionPlanRequest`` as parsed YAML (as
robowflex and MotionBenchMaker write them). Imports ``robots`` only (for the robot's joints);
the results are the world file format of :mod:`planners.world` and the plan request JSON of
the service.
"""

from __future__ import annotations

from moveit.exceptions import (
    MessageFormatError,
    MissingJointError,
    MoveItError,
    UnsupportedFrameError,
    UnsupportedShapeError,
)
from moveit.problem import LoadedProblem, load_problem
from moveit.request import JointRange, RequestConversion, request_to_plan
from moveit.scene import DEFAULT_FRAMES, DEFAULT_INFLUENCE, WorldConversion, scene_to_world

__all__ = [
    "DEFAULT_FRAMES",
    "DEFAULT_INFLUENCE",
    "JointRange",
    "LoadedProblem",
    "MessageFormatError",
    "MissingJointError",
    "MoveItError",
    "RequestConversion",
    "UnsupportedFrameError",
    "UnsupportedShapeError",
    "WorldConversion",
    "load_problem",
    "request_to_plan",
    "scene_to_world",
]
