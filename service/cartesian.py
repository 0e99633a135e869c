"""Answering Cartesian path requests (``<prefix>/cartesian``): bytes in, a path or an exception out.

The request's start state names joints: every joint the robot moves, and optionally its
lockable joints (a gripper's fingers), which become its fixed joints, clipped into their
limits with a warning (as MoveIt's start-state bounds fix does); any other name is refused.
The path is :func:`ik.cartesian.cartesian_path`'s, checked (``avoid_collisions``) by the
compiled state and motion checks of a problem with whole-body protection
(:class:`rrt.collision.CollisionChecker`), and its points are timed through
(:func:`trajectories.through.time_through`: TOPP-RA under the joint velocity and acceleration
limits, scaled by the request's factors, on the spline through the points, certified clear
when collisions are avoided; else rest to rest at each point). A robot whose joints do not
have one value each is not timed: each step then takes the time its slowest joint needs at its
velocity limit, with no velocities or accelerations.
"""

from __future__ import annotations

import itertools
import time
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Final

import numpy as np
import pinocchio as pin
from numpy.typing import NDArray

import planners
import robots
from armplan import moveit
from armplan.ik.cartesian import CartesianParams, CartesianPath, cartesian_path
from armplan.rrt.collision import CollisionChecker
from armplan.trajectories import JointLimits, SegmentChecker, TrajectoryError
from armplan.trajectories.through import TimedPoints, time_through
from planners import CancelFlag
from service.cartesian_protocol import (
    ERROR_CODES,
    QUATERNION_SLACK,
    CartesianRequest,
    CartesianResponse,
)
from service.collisions import check_names
from service.errors import RequestError
from service.planning import PlanExecutor, parse_message
from service.protocol import AttachedObjectSpec, ErrorCode, WorldSpec, WorldVersion
from service.ros_messages import (
    DurationReply,
    ErrorCodeReply,
    HeaderReply,
    JointStateReply,
    JointTrajectoryPointReply,
    JointTrajectoryReply,
    RobotStateReply,
    RobotTrajectoryReply,
)

FloatArray = NDArray[np.float64]

STATE: Final = "start_state.joint_state"
"""Where a request's start state is."""
WORLD_FRAMES: Final = ("", "world")
"""Names of the world frame a request's ``header.frame_id`` may give (with the root link)."""


class StartStateError(RequestError):
    """A start state that does not give the robot's configuration.

    A joint unknown or missing, named twice, or a fixed joint given two values.
    """

    code = ErrorCode.INVALID_REQUEST


class MoveItSceneError(RequestError):
    """A ``planning_scene`` that does not convert (the message names its field)."""

    code = ErrorCode.INVALID_REQUEST


class WaypointFrameError(RequestError):
    """Waypoints in a frame other than the world's."""

    code = ErrorCode.INVALID_REQUEST


class NoCollisionGeometryError(RequestError):
    """``avoid_collisions`` on a robot without collision geometry."""

    code = ErrorCode.INVALID_REQUEST


@dataclass(frozen=True)
class StartState:
    """A request's start state on a robot.

    Attributes:
        q: Configuration of the moving joints, in the robot's order [rad] or [m].
        fixed_joints: Values of the lockable joints: the request's ``fixed_joints``, then the
            start state's (clipped into their limits) [rad] or [m].
        warnings: What was changed, a sentence each.
    """

    q: FloatArray
    fixed_joints: dict[str, float]
    warnings: tuple[str, ...]


def start_state(request: CartesianRequest, robot: robots.Robot) -> StartState:
    """The start configuration and fixed joints of ``request`` on ``robot``.

    Raises:
        StartStateError: A name that is neither a moving nor a lockable joint of the robot,
            a name given twice, a moving joint left out, or a lockable joint whose value
            differs from the one ``fixed_joints`` gives.
    """
    state = request.start_state.joint_state
    moving = robot.joint_names
    lockable = {j.name: j for j in robot.info().lockable_joints}
    known = [*moving, *lockable]
    given: dict[str, float] = {}
    for i, (name, value) in enumerate(zip(state.name, state.position, strict=True)):
        where = f"{STATE}.name[{i}]"
        if name in given:
            raise StartStateError(f"{where} = {name!r} is given twice", where)
        if name not in known:
            raise StartStateError(
                f"{where} = {name!r} is not a joint of {robot.name}; its joints: "
                + ", ".join(known),
                where,
                known,
            )
        given[name] = value
    for joint in moving:
        if joint not in given:
            raise StartStateError(
                f"{STATE}.name has no {joint}; it must name every joint {robot.name} moves: "
                + ", ".join(moving),
                f"{STATE}.name",
                moving,
            )
    fixed = dict(request.fixed_joints or {})
    limits = {name: (j.lower, j.upper) for name, j in lockable.items()}
    clipped_values, warnings = moveit.fixed_values(given, list(lockable), limits)
    for name, clipped in clipped_values.items():
        asked = fixed.get(name)
        if asked is not None and asked != clipped:
            raise StartStateError(
                f"fixed_joints gives {name} = {asked:.6g} and {STATE} gives {clipped:.6g}; give "
                "one value",
                f"fixed_joints.{name}",
            )
        fixed[name] = clipped
    if any(v != 0.0 for v in state.velocity):
        warnings.append(f"{STATE}.velocity is not used: the path starts at rest")
    q = np.array([given[j] for j in moving], dtype=float)
    return StartState(q, fixed, tuple(warnings))


def check_frame(request: CartesianRequest, robot: robots.Robot) -> None:
    """Refuse waypoints given in a frame other than the world's.

    Raises:
        WaypointFrameError: ``header.frame_id`` names another frame.
    """
    allowed = list(dict.fromkeys([*WORLD_FRAMES, moveit.planning_frame(robot)]))
    frame = request.header.frame_id
    if frame not in allowed:
        names = ", ".join(repr(f) for f in allowed)
        raise WaypointFrameError(
            f"header.frame_id = {frame!r} is not supported; the waypoints must be in the world "
            f"frame: choose one of {names}",
            "header.frame_id",
            allowed,
        )


def waypoint_poses(request: CartesianRequest) -> tuple[list[pin.SE3], list[str]]:
    """The waypoints as poses, their quaternions normalized, and the warnings."""
    poses: list[pin.SE3] = []
    warnings: list[str] = []
    for i, waypoint in enumerate(request.waypoints):
        o, p = waypoint.orientation, waypoint.position
        norm = o.norm
        if abs(norm - 1.0) > QUATERNION_SLACK:
            warnings.append(f"waypoints[{i}].orientation has norm {norm:.6g}; it is normalized")
        rotation = pin.Quaternion(o.w / norm, o.x / norm, o.y / norm, o.z / norm).matrix()
        poses.append(pin.SE3(np.asarray(rotation), np.array([p.x, p.y, p.z], dtype=float)))
    return poses, warnings


def _checker(
    robot: robots.Robot,
    world: planners.World,
    start: FloatArray,
    request: CartesianRequest,
    margin: float,
) -> tuple[CollisionChecker, SegmentChecker]:
    """The compiled checks and the certified curve checks of whole-body protection.

    Raises:
        NoCollisionGeometryError: The robot has no collision geometry.
    """
    try:
        problem = planners.Problem.create(
            robot,
            world,
            start,
            robot.tool_position(start),
            protect=planners.Protect.BODY,
            margin=margin,
            self_collision=request.self_collision,
        )
    except planners.NoCollisionBodiesError as exc:
        raise NoCollisionGeometryError(
            f"avoid_collisions = true needs collision geometry, which {robot.name} has none of; "
            "set avoid_collisions to false",
            "avoid_collisions",
            ["false"],
        ) from exc
    return CollisionChecker.of(problem), SegmentChecker(problem)


def _untimed(robot: robots.Robot, points: FloatArray, limits: JointLimits) -> FloatArray:
    """Times of ``points`` with each step at its slowest joint's velocity limit [s]."""
    steps = [
        float(np.max(np.abs(pin.difference(robot.model, a, b)) / limits.velocity))
        for a, b in itertools.pairwise(points)
    ]
    return np.concatenate([[0.0], np.cumsum(steps)])


def _points(
    path: FloatArray, timed: TimedPoints | None, times: Sequence[float]
) -> list[JointTrajectoryPointReply]:
    """The trajectory's points: the path's configurations with their timing."""
    out = []
    for k, q in enumerate(path):
        out.append(
            JointTrajectoryPointReply.model_construct(
                positions=q.tolist(),
                velocities=[] if timed is None else timed.velocities[k].tolist(),
                accelerations=[] if timed is None else timed.accelerations[k].tolist(),
                effort=[],
                time_from_start=DurationReply.of(float(times[k])),
            )
        )
    return out


@dataclass(frozen=True)
class _Scene:
    """What the path is kept clear of.

    Attributes:
        world: The world.
        world_version: The shared world's version, if the world is one.
        attached_objects: The objects the robot holds.
        allowed_collisions: The pairs never checked.
        warnings: What the planning scene's conversion changed or left out.
    """

    world: planners.World
    world_version: WorldVersion | None
    attached_objects: list[AttachedObjectSpec] | None
    allowed_collisions: list[list[str]] | None
    warnings: tuple[str, ...] = ()


def _scene(
    executor: PlanExecutor, request: CartesianRequest, robot: robots.Robot, start: FloatArray
) -> _Scene:
    """The request's world, held objects and allowed pairs: its own, or its planning scene's.

    Raises:
        MoveItSceneError: A planning scene that does not convert.
    """
    if request.planning_scene is None:
        world, _ = executor.world_entry(request.world)
        return _Scene(
            world,
            executor.world_stamp(request.world, world),
            request.attached_objects,
            request.allowed_collisions,
        )
    try:
        parts = moveit.scene_parts(request.planning_scene, robot, start.tolist())
    except moveit.MoveItError as exc:
        field = f"planning_scene.{exc.field}" if exc.field else "planning_scene"
        raise MoveItSceneError(f"{field}: {exc}", field) from exc
    native = parts.native()
    spec = WorldSpec.model_validate(native["world"])
    attached = [AttachedObjectSpec.model_validate(a) for a in native.get("attached_objects", [])]
    return _Scene(
        executor.build_world(spec),
        None,
        attached or None,
        native.get("allowed_collisions"),
        parts.warnings,
    )


def cartesian(
    executor: PlanExecutor, payload: bytes, cancel: CancelFlag | None = None
) -> CartesianResponse:
    """Validate and answer one Cartesian path request.

    Args:
        executor: The worker's executor: its robots, worlds and id.
        payload: The request's JSON (:class:`service.cartesian_protocol.CartesianRequest`).
        cancel: Set (from another thread) to stop the path ``cancelled`` at its next step.

    Returns:
        The path as far as it was followed, timed, whatever its status.

    Raises:
        Exception: Any failure; :func:`service.errors.error_detail` gives its code.
    """
    began = time.perf_counter()
    request = parse_message(payload, CartesianRequest)
    asked = executor.robot(request.robot, request.collision_model, request.fixed_joints)
    start = start_state(request, asked)
    asked.check_configuration(start.q, f"{STATE}.position")
    scene = _scene(executor, request, asked, start.q)
    robot = executor.robot(
        request.robot,
        request.collision_model,
        start.fixed_joints or None,
        scene.attached_objects,
        scene.allowed_collisions,
    )
    check_frame(request, robot)
    waypoints, pose_warnings = waypoint_poses(request)
    warnings = [*start.warnings, *pose_warnings, *scene.warnings]
    velocity_scale = moveit.scaling_factor(
        request.max_velocity_scaling_factor, "max_velocity_scaling_factor", warnings
    )
    acceleration_scale = moveit.scaling_factor(
        request.max_acceleration_scaling_factor, "max_acceleration_scaling_factor", warnings
    )
    world = scene.world
    check_names(robot, world)
    margin = request.margin if request.margin is not None else (
        planners.SPATIAL_MARGIN if robot.spatial else 0.0
    )  # fmt: skip
    params = CartesianParams(
        max_step=request.max_step,
        max_rotation_step=request.max_rotation_step,
        jump_threshold=request.jump_threshold,
        revolute_jump_threshold=request.revolute_jump_threshold,
        prismatic_jump_threshold=request.prismatic_jump_threshold,
    )
    checks = _checker(robot, world, start.q, request, margin) if request.avoid_collisions else None
    if checks is None:
        warnings.append(
            "avoid_collisions is false: the path is not checked against the obstacles or the "
            "robot itself"
        )
    result: CartesianPath = cartesian_path(
        robot,
        start.q,
        waypoints,
        params,
        link=request.link_name or None,
        checker=None if checks is None else checks[0],
        cancel=cancel,
    )
    limits = JointLimits.for_robot(
        robot, velocity_scale=velocity_scale, acceleration_scale=acceleration_scale
    )
    timed: TimedPoints | None
    try:
        timed = time_through(
            robot, result.path, limits, checker=None if checks is None else checks[1]
        )
        times: Sequence[float] = timed.times.tolist()
        timing = timed.reason
    except TrajectoryError as exc:
        timed = None
        times = _untimed(robot, result.path, limits).tolist()
        timing = (
            f"not timed ({exc}); each step takes the time its slowest joint needs at its "
            "velocity limit"
        )
        warnings.append(f"the path could not be timed: {exc}")
    names = robot.joint_names
    fixed = dict(robot.fixed_joints)
    start_reply = RobotStateReply.model_construct(
        joint_state=JointStateReply.model_construct(
            name=[*names, *fixed],
            position=[*start.q.tolist(), *fixed.values()],
            velocity=[],
            effort=[],
        ),
        is_diff=False,
    )
    trajectory = JointTrajectoryReply.model_construct(
        header=HeaderReply.model_construct(
            stamp=DurationReply.of(0.0), frame_id=moveit.planning_frame(robot)
        ),
        joint_names=names,
        points=_points(result.path, timed, times),
    )
    return CartesianResponse.model_construct(
        id=request.id,
        robot=request.robot_name,
        start_state=start_reply,
        solution=RobotTrajectoryReply.model_construct(joint_trajectory=trajectory),
        fraction=result.fraction,
        error_code=ErrorCodeReply.model_construct(val=ERROR_CODES[result.status]),
        status=result.status.value,
        reason=result.reason,
        warnings=warnings,
        link_name=result.link,
        group_name=request.group_name,
        steps=result.steps,
        path_length=result.length,
        position_error=result.position_error,
        orientation_error=result.orientation_error,
        margin=float(margin),
        avoid_collisions=request.avoid_collisions,
        timing=timing,
        duration=float(times[-1]),
        planning_time_s=time.perf_counter() - began,
        worker=executor.worker_id,
        world_version=scene.world_version,
    )
