"""A MoveIt planning scene and motion plan request, as YAML text, as one armplan plan request."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Final

import yaml

import robots
from moveit.exceptions import MessageFormatError
from moveit.request import RequestConversion, request_to_plan
from moveit.scene import DEFAULT_INFLUENCE, WorldConversion, scene_to_world

SAFE_LOADER: Final = getattr(yaml, "CSafeLoader", yaml.SafeLoader)
"""PyYAML's safe loader, libyaml's when PyYAML was built with it (the same documents, several
times faster than the pure-Python one)."""


@dataclass(frozen=True)
class LoadedProblem:
    """A MoveIt problem as armplan's plan request.

    Attributes:
        request: The plan request, the JSON document of ``service.protocol.PlanRequest``.
        world: The scene's conversion (with the obstacles' MoveIt ids).
        plan: The motion plan request's conversion (with its warnings).
    """

    request: dict[str, Any]
    world: WorldConversion
    plan: RequestConversion


def _parse(text: str, what: str) -> dict[str, Any]:
    """YAML text as a message (read by PyYAML's safe loader, :data:`SAFE_LOADER`).

    Raises:
        MessageFormatError: The text is not YAML of a mapping.
    """
    try:
        data = yaml.load(text, Loader=SAFE_LOADER)
    except yaml.YAMLError as exc:
        raise MessageFormatError(f"the {what} is not valid YAML: {exc}", "") from exc
    if not isinstance(data, dict):
        raise MessageFormatError(f"the {what} must be a YAML mapping of fields", "")
    return data


def load_problem(
    scene_yaml_text: str,
    request_yaml_text: str,
    robot: robots.Robot,
    *,
    planner: str = "clfcbf",
    time_limit: float | None = None,
    collision_model: str = "meshes",
    margin: float = 0.0,
    influence: float = DEFAULT_INFLUENCE,
) -> LoadedProblem:
    """The armplan plan request of a planning scene and a motion plan request (joint goal).

    The request plans ``robot`` (its name) in the scene's world, from the start state to the
    joint goal, with the start state's lockable joints (the Panda's fingers) as its
    ``fixed_joints``, untimed (``trajectory`` false).

    Args:
        scene_yaml_text: A ``moveit_msgs/PlanningScene`` as YAML.
        request_yaml_text: A ``moveit_msgs/MotionPlanRequest`` as YAML.
        robot: The robot: its joints in order, its lockable joints and their limits.
        planner: The request's ``planner``.
        time_limit: The request's ``time_limit`` [s]; the service's default if ``None``
            (the MoveIt request's ``allowed_planning_time`` is in :attr:`LoadedProblem.plan`).
        collision_model: The request's ``collision_model`` (the Panda's: ``meshes``, convex
            hulls of its collision meshes, or ``capsules``).
        margin: The request's clearance ``margin`` [m].
        influence: Distance below which each obstacle repels [m].

    Raises:
        moveit.MoveItError: A message that does not convert (see :func:`scene_to_world` and
            :func:`request_to_plan`).
    """
    world = scene_to_world(_parse(scene_yaml_text, "planning scene"), influence)
    lockable = robot.info().lockable_joints
    plan = request_to_plan(
        _parse(request_yaml_text, "motion plan request"),
        robot.joint_names,
        [j.name for j in lockable],
        {j.name: (j.lower, j.upper) for j in lockable},
    )
    request: dict[str, Any] = {
        "robot": robot.name,
        "planner": planner,
        "world": world.world,
        "start": list(plan.start),
        "goal": {"configuration": list(plan.goal)},
        "collision_model": collision_model,
        "margin": margin,
        "trajectory": False,
    }
    if plan.fixed_joints:
        request["fixed_joints"] = dict(plan.fixed_joints)
    if time_limit is not None:
        request["time_limit"] = time_limit
    return LoadedProblem(request, world, plan)
