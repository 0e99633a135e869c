"""A MoveIt planning scene and motion plan request as armplan plan requests.

:func:`convert` reads the two messages (parsed YAML or JSON) for one robot and gives one
armplan plan request per way to succeed (the request's goal constraint sets, and each
primitive of a goal region); :func:`load_problem` does the same from YAML text.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any, Final

import numpy as np
import pinocchio as pin

import robots
from armplan.moveit.attached import Attachment, allowed_pairs, attachments
from armplan.moveit.fields import child, mapping, text
from armplan.moveit.groups import PlanningGroup, resolve_group
from armplan.moveit.request import RequestConversion, RobotFacts, request_to_plan
from armplan.moveit.scene import (
    DEFAULT_INFLUENCE,
    SceneObject,
    WorldConversion,
    scene_to_world,
    world_of,
)
from armplan.moveit.yaml_text import SAFE_LOADER as SAFE_LOADER
from armplan.moveit.yaml_text import parse_yaml

DEFAULT_PLANNER: Final = "clfcbf"
"""armplan's planner when ``planner_id`` is empty or not one of its own (CLF-CBF, falling back
to RRT-Connect on spatial arms)."""
IDENTITY_TOLERANCE: Final = 1e-9
"""How close to the world's origin a base frame must stand [m] or [rad]."""


@dataclass(frozen=True)
class MoveItProblem:
    """A MoveIt problem as armplan's plan requests.

    Attributes:
        group: The planning group and its robot.
        requests: One plan request (JSON of ``service.protocol.PlanRequest``) per way to
            succeed, in the request's order; they differ in their goal fields only.
        world: The scene's world (after objects taken by the robot left it).
        plan: The motion plan request's conversion.
        attached: The objects the robot holds.
        allowed_collisions: The allowed-collision matrix's pairs.
        warnings: What was changed or left out, a sentence each.
    """

    group: PlanningGroup
    requests: tuple[dict[str, Any], ...]
    world: WorldConversion
    plan: RequestConversion
    attached: tuple[Attachment, ...]
    allowed_collisions: tuple[tuple[str, str], ...]
    warnings: tuple[str, ...]

    @property
    def request(self) -> dict[str, Any]:
        """The first way to succeed's plan request."""
        return self.requests[0]


LoadedProblem = MoveItProblem
"""A MoveIt problem loaded from YAML (:func:`load_problem`)."""


def planning_frame(robot: robots.Robot) -> str:
    """The robot's planning frame, as MoveIt's model frame without a virtual joint.

    Its root link (the first link fixed to the world), else ``world``.
    """
    for frame in robot.model.frames:
        if frame.type == pin.FrameType.BODY and int(frame.parentJoint) == 0:
            return str(frame.name)
    return "world"


def world_frames(robot: robots.Robot) -> tuple[str, ...]:
    """The frames that are the world's.

    ``""``, ``world`` and the robot's fixed frames at its origin (the Panda's ``panda_link0``).
    """
    data = robot.model.createData()
    pin.framesForwardKinematics(robot.model, data, pin.neutral(robot.model))
    out = ["", "world"]
    for i, frame in enumerate(robot.model.frames):
        name = str(frame.name)
        fixed = frame.parentJoint == 0 and data.oMf[i].isIdentity(IDENTITY_TOLERANCE)
        if fixed and name not in out and name != "universe":
            out.append(name)
    return tuple(out)


def robot_facts(robot: robots.Robot) -> RobotFacts:
    """What the conversion reads of ``robot``."""
    lockable = robot.info().lockable_joints
    return RobotFacts(
        joints=tuple(robot.joint_names),
        lockable=tuple(j.name for j in lockable),
        limits={j.name: (j.lower, j.upper) for j in lockable},
        links=robot.link_names,
        frames=world_frames(robot),
    )


def _placements(robot: robots.Robot, start: Sequence[float]) -> Callable[[str], pin.SE3]:
    """The world pose of each of the robot's frames at ``start``."""
    data = robot.model.createData()
    pin.framesForwardKinematics(robot.model, data, np.asarray(start, dtype=float))

    def placement(name: str) -> pin.SE3:
        return pin.SE3(data.oMf[robot.model.getFrameId(name)])

    return placement


@dataclass(frozen=True)
class SceneParts:
    """A planning scene for one robot at its start state.

    Attributes:
        world: The world (after objects the robot took left it).
        attached: The objects the robot holds.
        allowed_collisions: The allowed-collision matrix's pairs.
        warnings: What was changed or left out, a sentence each.
    """

    world: WorldConversion
    attached: tuple[Attachment, ...]
    allowed_collisions: tuple[tuple[str, str], ...]
    warnings: tuple[str, ...]

    def native(self, influence: float = DEFAULT_INFLUENCE) -> dict[str, Any]:
        """The request fields of the scene.

        ``world``, and ``attached_objects`` and ``allowed_collisions`` when not empty.
        """
        out: dict[str, Any] = {"world": self.world.world}
        if self.attached:
            out["attached_objects"] = [h.native(influence) for h in self.attached]
        if self.allowed_collisions:
            out["allowed_collisions"] = [list(p) for p in self.allowed_collisions]
        return out


def scene_parts(
    scene: Mapping[str, Any],
    robot: robots.Robot,
    start: Sequence[float],
    *,
    influence: float = DEFAULT_INFLUENCE,
    base: Mapping[str, SceneObject] | None = None,
    facts: RobotFacts | None = None,
    held: object = None,
    held_path: str = "start_state.attached_collision_objects",
    allowed_collisions: bool = True,
) -> SceneParts:
    """The world, held objects and allowed pairs of a planning scene.

    Args:
        scene: A ``moveit_msgs/PlanningScene``.
        robot: The robot (its links and frames; its start state places held objects given
            in the world's frame).
        start: The robot's start configuration [rad] or [m].
        influence: Distance below which each obstacle repels [m].
        base: The objects a scene with ``is_diff`` applies to.
        facts: What the conversion reads of ``robot`` (read from it if omitted).
        held: A further ``attached_collision_objects`` list (a request's start state's).
        held_path: That list's field path.
        allowed_collisions: Whether the allowed-collision matrix is honoured.

    Raises:
        moveit.MoveItError: A scene that does not convert.
    """
    scene = mapping(scene, "")
    facts = facts or robot_facts(robot)
    world = scene_to_world(scene, influence, facts.frames, base)
    objects = dict(world.objects)
    lists: list[tuple[object, str]] = []
    state = scene.get("robot_state")
    if state is not None:
        at = child("robot_state", "attached_collision_objects")
        lists.append((mapping(state, "robot_state").get("attached_collision_objects"), at))
    lists.append((held, held_path))
    attached = attachments(lists, facts.links, facts.frames, _placements(robot, start), objects)
    if objects != world.objects:  # held objects left the world, detached ones joined it
        world = world_of(objects, influence, world.warnings)
    pairs: list[list[str]] = []
    notes: list[str] = []
    if allowed_collisions:
        pairs, notes = allowed_pairs(scene, facts.links, world, attached)
    return SceneParts(
        world, tuple(attached), tuple((a, b) for a, b in pairs), world.warnings + tuple(notes)
    )


def convert(
    scene: Mapping[str, Any],
    request: Mapping[str, Any],
    robot: robots.Robot,
    *,
    robot_spec: object | None = None,
    base: Mapping[str, SceneObject] | None = None,
    planner: str | None = None,
    collision_model: str | None = None,
    margin: float = 0.0,
    influence: float = DEFAULT_INFLUENCE,
    trajectory: bool = True,
    seed: int = 0,
    allowed_collisions: bool = True,
    robots_known: tuple[str, ...] | None = None,
    fallback: str | None = None,
) -> MoveItProblem:
    """Armplan's plan requests of a planning scene and a motion plan request.

    Args:
        scene: A ``moveit_msgs/PlanningScene``.
        request: A ``moveit_msgs/MotionPlanRequest``.
        robot: The group's robot (its default variant: joints, limits, links).
        robot_spec: The requests' ``robot`` (a name or a URDF robot); ``robot.name`` if omitted.
        base: The objects a scene with ``is_diff`` applies to (a shared world's).
        planner: The planner, overriding ``planner_id``.
        collision_model: The requests' ``collision_model`` (the robot's default if ``None``).
        margin: The requests' clearance ``margin`` [m] (MoveIt pads nothing by default).
        influence: Distance below which each obstacle repels [m].
        trajectory: Whether the plans are timed (MoveIt's responses are).
        seed: Seed of the first attempt.
        allowed_collisions: Whether the scene's allowed-collision matrix is honoured.
        robots_known: The robots groups may name; ``robot.name`` alone if omitted.
        fallback: The requests' ``fallback`` (the robot's default if ``None``).

    Raises:
        moveit.MoveItError: A message that does not convert (see :func:`scene_to_world` and
            :func:`request_to_plan`), or a group of another robot.
    """
    scene = mapping(scene, "")
    request = mapping(request, "")
    group = resolve_group(
        text(request.get("group_name", ""), "group_name"),
        text(scene.get("robot_model_name", ""), "robot_model_name"),
        robots_known or (robot.name,),
    )
    facts = robot_facts(robot)
    plan = request_to_plan(request, facts)
    start_state = mapping(request.get("start_state"), "start_state")
    parts = scene_parts(
        scene, robot, plan.start, influence=influence, base=base, facts=facts,
        held=start_state.get("attached_collision_objects"), allowed_collisions=allowed_collisions,
    )  # fmt: skip
    world, held, pairs = parts.world, parts.attached, parts.allowed_collisions
    common: dict[str, Any] = {
        "robot": robot.name if robot_spec is None else robot_spec,
        "planner": planner or plan.planner or DEFAULT_PLANNER,
        **parts.native(influence),
        "start": list(plan.start),
        "margin": margin,
        "trajectory": trajectory,
        "seed": seed,
    }
    if collision_model is not None:
        common["collision_model"] = collision_model
    if fallback is not None:
        common["fallback"] = fallback
    if plan.fixed_joints:
        common["fixed_joints"] = dict(plan.fixed_joints)
    if plan.time_limit is not None:
        common["time_limit"] = plan.time_limit
    if plan.velocity_scale != 1.0:
        common["velocity_scale"] = plan.velocity_scale
    if plan.acceleration_scale != 1.0:
        common["acceleration_scale"] = plan.acceleration_scale
    requests = tuple({**common, **option.fields} for option in plan.goals)
    return MoveItProblem(
        group=group,
        requests=requests,
        world=world,
        plan=plan,
        attached=held,
        allowed_collisions=pairs,
        warnings=plan.warnings + parts.warnings,
    )


def load_problem(
    scene_yaml_text: str,
    request_yaml_text: str,
    robot: robots.Robot,
    *,
    planner: str = DEFAULT_PLANNER,
    time_limit: float | None = None,
    collision_model: str = "meshes",
    margin: float = 0.0,
    influence: float = DEFAULT_INFLUENCE,
    allowed_collisions: bool = False,
) -> MoveItProblem:
    """The armplan plan request of a planning scene and a motion plan request, from YAML.

    The request plans ``robot`` (its name) in the scene's world, from the start state to the
    first goal, with the start state's lockable joints (the Panda's fingers) as its
    ``fixed_joints``, untimed (``trajectory`` false), every pair checked unless
    ``allowed_collisions`` (the benchmark's independent check checks every pair).

    Args:
        scene_yaml_text: A ``moveit_msgs/PlanningScene`` as YAML.
        request_yaml_text: A ``moveit_msgs/MotionPlanRequest`` as YAML.
        robot: The robot: its joints in order, its lockable joints and their limits.
        planner: The request's ``planner``.
        time_limit: The request's ``time_limit`` [s]; the service's default if ``None``
            (the MoveIt request's ``allowed_planning_time`` is in :attr:`MoveItProblem.plan`).
        collision_model: The request's ``collision_model`` (the Panda's: ``meshes``, convex
            hulls of its collision meshes, or ``capsules``).
        margin: The request's clearance ``margin`` [m].
        influence: Distance below which each obstacle repels [m].
        allowed_collisions: Whether the scene's allowed-collision matrix is honoured.

    Raises:
        moveit.MoveItError: A message that does not convert (see :func:`convert`).
    """
    problem = convert(
        parse_yaml(scene_yaml_text, "planning scene"),
        parse_yaml(request_yaml_text, "motion plan request"),
        robot,
        planner=planner,
        collision_model=collision_model,
        margin=margin,
        influence=influence,
        trajectory=False,
        allowed_collisions=allowed_collisions,
    )
    requests = []
    for request in problem.requests:
        request = {k: v for k, v in request.items() if k not in ("seed", "time_limit")}
        if time_limit is not None:
            request["time_limit"] = time_limit
        requests.append(request)
    return dataclasses.replace(problem, requests=tuple(requests))
