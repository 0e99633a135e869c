"""The ``moveit/plan`` key: a MoveIt planning scene and motion plan request, planned natively.

The messages become armplan plan requests (:func:`moveit.convert`, one per way to succeed),
each planned by the executor as the ``plan`` key would (the same reply for the same request),
in order, for up to ``num_planning_attempts`` attempts (each with the next seed) within
``allowed_planning_time``, until one succeeds. The answer is MoveIt's ``MotionPlanResponse``
with the native reply's status, reason, planner and clearance beside it.

A message that is not well formed is armplan's own error reply (``invalid_request``, naming
the field under ``planning_scene.`` or ``motion_plan_request.``); a well-formed one that
MoveIt would refuse is a response with MoveIt's error code (:class:`moveit.MoveItErrorCode`).
"""

from __future__ import annotations

import json
import math
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any, Final

import numpy as np
import pinocchio as pin
from pydantic import ValidationError

import planners
import robots
from armplan import moveit
from armplan.moveit import MoveItErrorCode as Code
from armplan.moveit.fields import text as moveit_text
from armplan.rrt.collision import CollisionChecker
from planners.protection import BodyProtection
from service.errors import RequestError, error_detail
from service.moveit_protocol import (
    ArmplanOutcome,
    MotionPlanResponse,
    MoveItPlanReply,
    MoveItPlanRequest,
)
from service.planning import PlanExecutor, parse_message
from service.protocol import (
    MAX_TIME_LIMIT_S,
    ErrorCode,
    PlanResponse,
    UrdfRobotSpec,
    WorldSpec,
)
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
from service.worlds import SharedWorld, check_name

SCENE_FIELDS: Final = frozenset(
    {"name", "robot_state", "robot_model_name", "fixed_frame_transforms",
     "allowed_collision_matrix", "link_padding", "link_scale", "object_colors", "world",
     "is_diff"}
)  # fmt: skip
"""Top-level fields of a ``PlanningScene`` (an error's field is placed under its message)."""
FAILED_STATUSES: Final = {
    planners.Status.TIMED_OUT: Code.TIMED_OUT,
    planners.Status.CANCELLED: Code.PREEMPTED,
    planners.Status.UNREACHABLE: Code.NO_IK_SOLUTION,
}
"""MoveIt's code of a native status that is not a success (the rest: PLANNING_FAILED)."""
FINAL_CODES: Final = (Code.START_STATE_IN_COLLISION, Code.INVALID_ROBOT_STATE, Code.PREEMPTED)
"""Codes that end the request: no other goal or attempt can change them."""

WorldPublisher = Callable[[str, WorldSpec], SharedWorld]
"""Puts a shared world's next version (and takes it locally); gives the version taken."""


@dataclass(frozen=True)
class _Outcome:
    """One native plan's outcome.

    Attributes:
        code: MoveIt's code for it.
        reason: One sentence on why.
        response: The native reply, if the request was planned.
        option: Index of the way to succeed it planned.
        seed: The native request's seed.
    """

    code: Code
    reason: str
    response: PlanResponse | None
    option: int
    seed: int = 0


def _placed_field(field: str) -> str:
    """A MoveIt error's field under the message it is in."""
    head = field.split(".", 1)[0].split("[", 1)[0]
    message = "planning_scene" if head in SCENE_FIELDS else "motion_plan_request"
    return f"{message}.{field}" if field else message


def _placed_message(exc: moveit.MoveItError) -> str:
    """A MoveIt error's message, its field's path placed under the message it is in."""
    text = str(exc)
    if exc.field and text.startswith(exc.field):
        return _placed_field(exc.field) + text[len(exc.field) :]
    return f"{_placed_field(exc.field)}: {text}"


class MoveItRequestError(RequestError):
    """A MoveIt message that is not well formed."""

    code = ErrorCode.INVALID_REQUEST


def _native_code(exc: BaseException) -> Code | None:
    """MoveIt's code of a native request's error, or ``None`` when it is armplan's own."""
    if isinstance(exc, ValidationError):
        return None
    detail = error_detail(exc)
    field = detail.field or ""
    if detail.code is ErrorCode.START_IN_COLLISION:
        return Code.START_STATE_IN_COLLISION
    if field == "start" or field.startswith(("start.", "start[")):
        return Code.START_STATE_INVALID  # outside the limits: MoveIt's start-state bounds check
    if field.startswith("fixed_joints"):
        return Code.INVALID_ROBOT_STATE
    if field.startswith(("goal", "tool_frame", "joint_tolerance", "orientation_tolerance")):
        return Code.INVALID_GOAL_CONSTRAINTS
    if isinstance(exc, robots.UnknownLinkError):
        return Code.INVALID_LINK_NAME
    if isinstance(exc, robots.UnknownObjectNameError):
        return Code.INVALID_OBJECT_NAME
    return None


def _goal_in_collision(executor: PlanExecutor, payload: bytes) -> str | None:
    """Why a joint goal touches an obstacle or the robot itself, if it does (whole-body rows).

    Raises:
        Exception: What :meth:`PlanExecutor.prepared` raises.
    """
    request, problem = executor.prepared(payload)
    goal = request.goal
    if isinstance(goal, list) or goal.configuration is None:
        return None
    if not isinstance(problem.protection, BodyProtection):
        return None
    checker = CollisionChecker.of(problem)
    nearest = checker.nearest(np.asarray(goal.configuration))
    if nearest.distance > problem.margin or nearest.row is None:
        return None
    return (
        f"the goal configuration is in collision: {checker.label(nearest.row)} (signed distance "
        f"{nearest.distance:.6g} m, margin {problem.margin:g} m)"
    )


def _uncertified(executor: PlanExecutor, payload: bytes, response: PlanResponse) -> str | None:
    """Why a converged local plan without a fallback is not clear between its points, if not.

    A plan with a fallback was certified by the executor, and RRT-Connect's by construction.
    """
    request, problem = executor.prepared(payload)
    if request.planner == "rrtconnect" or request.fallback != "none":
        return None
    if not isinstance(problem.protection, BodyProtection):
        return None
    checker = CollisionChecker.of(problem)
    check = checker.path(np.asarray(response.path, dtype=float))
    if check.clear:
        return None
    motion = check.motion
    where = "" if motion.row is None else f" ({checker.label(motion.row)}, {motion.distance:.3g} m)"
    return (
        f"the local plan reached its goal, but the motion from point {check.failed} to the next "
        f"is not certified clear{where}; nothing to fall back on (fallback none)"
    )


def _plan_once(
    executor: PlanExecutor,
    request: dict[str, Any],
    option: int,
    cancel: planners.CancelFlag | None,
) -> _Outcome:
    """Plan one native request and say what MoveIt's code for it is.

    A joint goal in collision is refused before planning, as MoveIt refuses an invalid goal.
    """
    payload = json.dumps(request).encode()
    seed = int(request.get("seed", 0))
    try:
        touching = _goal_in_collision(executor, payload)
        if touching is not None:
            return _Outcome(Code.GOAL_IN_COLLISION, touching, None, option, seed)
        response = executor.plan(payload, cancel)
    except Exception as exc:
        code = _native_code(exc)
        if code is None:
            raise
        return _Outcome(code, str(exc), None, option, seed)
    if response.status is planners.Status.CONVERGED:
        uncertified = _uncertified(executor, payload, response)
        if uncertified is not None:
            return _Outcome(Code.INVALID_MOTION_PLAN, uncertified, response, option, seed)
        trajectory = response.trajectory
        if trajectory is not None and trajectory.status == "path_not_clear":
            return _Outcome(Code.INVALID_MOTION_PLAN, trajectory.reason, response, option, seed)
        if trajectory is None and response.trajectory_error is not None:
            return _Outcome(
                Code.INVALID_MOTION_PLAN, response.trajectory_error, response, option, seed
            )
        return _Outcome(Code.SUCCESS, response.reason, response, option, seed)
    code = FAILED_STATUSES.get(planners.Status(response.status), Code.PLANNING_FAILED)
    return _Outcome(code, response.reason, response, option, seed)


def _shared_base(
    executor: PlanExecutor, scene: Mapping[str, Any]
) -> tuple[str | None, dict[str, moveit.SceneObject] | None]:
    """The shared world a diff names, and its objects (none if it is not held yet)."""
    name = moveit_text(scene.get("name", ""), "name")
    if scene.get("is_diff", False) is not True or not name:
        return None, None
    try:
        check_name(name, executor.shared_worlds.shipped)
    except RequestError as exc:
        raise MoveItRequestError(f"planning_scene.name: {exc}", "planning_scene.name") from exc
    held = executor.shared_worlds.get(name)
    if held is None:
        return name, {}
    data = held.spec.model_dump(exclude_none=True)
    poses = {
        key: moveit.placement_of(value) for key, value in (data.get("object_poses") or {}).items()
    }
    return name, moveit.objects_of_world(data, poses)


def _publish_locally(executor: PlanExecutor) -> WorldPublisher:
    """A publisher that takes the new version into the executor's own store only."""

    def publish(name: str, spec: WorldSpec) -> SharedWorld:
        return executor.shared_worlds.take_next(name, spec)[0]

    return publish


def _world_document(conversion: moveit.WorldConversion) -> WorldSpec:
    """The scene's world with its objects' poses (for a later MOVE of a shared world)."""
    poses = {
        obj.id: {
            "position": [float(v) for v in obj.pose.translation],
            "orientation": [float(v) for v in pin.Quaternion(obj.pose.rotation).coeffs()],
        }
        for obj in conversion.objects.values()
        if not obj.pose.isIdentity(1e-12)
    }
    data = dict(conversion.world)
    if poses:
        data["object_poses"] = poses
    return WorldSpec.model_validate(data)


def _start_state(
    problem: moveit.MoveItProblem | None, joints: list[str], start: list[float]
) -> RobotStateReply:
    """The answer's start state: the group's joints, then the fixed joints at their values."""
    names, positions = list(joints), list(start)
    if problem is not None:
        for joint, value in problem.plan.fixed_joints.items():
            names.append(joint)
            positions.append(value)
    return RobotStateReply(joint_state=JointStateReply(name=names, position=positions))


def _trajectory(response: PlanResponse | None, frame: str) -> RobotTrajectoryReply:
    """The native reply's timed trajectory as MoveIt's (no point without one)."""
    header = HeaderReply(stamp=DurationReply.of(0.0), frame_id=frame)
    if response is None or response.trajectory is None:
        return RobotTrajectoryReply(
            joint_trajectory=JointTrajectoryReply(header=header, joint_names=[], points=[])
        )
    timed = response.trajectory
    points = [
        JointTrajectoryPointReply(
            positions=list(p.positions),
            velocities=list(p.velocities),
            accelerations=list(p.accelerations),
            time_from_start=DurationReply.of(p.time_from_start),
        )
        for p in timed.points
    ]
    return RobotTrajectoryReply(
        joint_trajectory=JointTrajectoryReply(
            header=header, joint_names=list(timed.joint_names), points=points
        )
    )


def _refused(
    envelope: MoveItPlanRequest,
    exc: moveit.MoveItError,
    executor: PlanExecutor,
    began: float,
    warnings: list[str],
) -> MoveItPlanReply:
    """The answer to well-formed messages that MoveIt would refuse."""
    request = envelope.motion_plan_request
    group = request.get("group_name", "")
    names: list[str] = []
    positions: list[float] = []
    state = request.get("start_state")
    if isinstance(state, Mapping) and isinstance(state.get("joint_state"), Mapping):
        joint_state = state["joint_state"]
        raw_names, raw_positions = joint_state.get("name"), joint_state.get("position")
        lists = isinstance(raw_names, list) and isinstance(raw_positions, list)
        if lists and len(raw_names) == len(raw_positions):
            names = [str(n) for n in raw_names]
            positions = [float(p) for p in raw_positions if isinstance(p, int | float)]
    code = exc.code
    return MoveItPlanReply(
        id=envelope.id,
        motion_plan_response=MotionPlanResponse(
            trajectory_start=RobotStateReply(
                joint_state=JointStateReply(name=names, position=positions)
            ),
            group_name=group if isinstance(group, str) else "",
            trajectory=_trajectory(None, ""),
            planning_time=time.perf_counter() - began,
            error_code=ErrorCodeReply(val=int(code)),
        ),
        armplan=ArmplanOutcome(
            status="invalid",
            reason=_placed_message(exc),
            error_name=code.name,
            warnings=warnings,
            worker=executor.worker_id,
        ),
    )


def _robot(executor: PlanExecutor, envelope: MoveItPlanRequest) -> tuple[Any, tuple[str, ...]]:
    """The robot to plan, and the robots a group may name."""
    spec = envelope.armplan.robot
    if isinstance(spec, UrdfRobotSpec):
        robot = executor.robot(spec)
        return robot, (robot.name,)
    names = tuple(r.name for r in executor.robots_reply.robots)
    if spec is not None:
        return executor.robot(spec), (spec,)
    scene_model = moveit_text(
        envelope.planning_scene.get("robot_model_name", ""), "robot_model_name"
    )
    group = moveit.resolve_group(
        moveit_text(envelope.motion_plan_request.get("group_name", ""), "group_name"),
        scene_model,
        names,
    )
    return executor.robot(group.robot), names


def moveit_plan(
    executor: PlanExecutor,
    payload: bytes,
    cancel: planners.CancelFlag | None = None,
    publish: WorldPublisher | None = None,
) -> MoveItPlanReply:
    """Answer one ``moveit/plan`` request.

    Args:
        executor: The worker's executor (robots, worlds, planners).
        payload: The request's JSON (:class:`MoveItPlanRequest`).
        cancel: Set (from another thread) to end the plan, answered PREEMPTED.
        publish: Puts a changed shared world (a scene diff naming it); the executor's own
            store only if omitted.

    Raises:
        RequestError: A message that is not well formed (``invalid_request`` naming the
            field), or a native error that MoveIt has no code for.
        pydantic.ValidationError: The envelope does not follow :class:`MoveItPlanRequest`.
    """
    began = time.perf_counter()
    envelope = parse_message(payload, MoveItPlanRequest)
    options = envelope.armplan
    try:
        robot, known = _robot(executor, envelope)
        shared_name, base = _shared_base(executor, envelope.planning_scene)
        problem = moveit.convert(
            envelope.planning_scene,
            envelope.motion_plan_request,
            robot,
            robot_spec=(
                options.robot.model_dump(exclude_none=True)
                if isinstance(options.robot, UrdfRobotSpec)
                else robot.name
            ),
            base=base,
            planner=options.planner,
            collision_model=options.collision_model,
            margin=options.margin,
            influence=options.influence,
            seed=options.seed,
            robots_known=known,
            fallback=options.fallback,
        )
    except moveit.MessageFormatError as exc:
        raise MoveItRequestError(_placed_message(exc), _placed_field(exc.field)) from exc
    except moveit.MoveItError as exc:
        return _refused(envelope, exc, executor, began, [])
    warnings = list(problem.warnings)
    requests = list(problem.requests)
    world_version: dict[str, Any] | None = None
    if shared_name is not None:
        entry = (publish or _publish_locally(executor))(shared_name, _world_document(problem.world))
        world_version = entry.stamp.model_dump()
        requests = [{**r, "world": shared_name} for r in requests]
    budget = problem.plan.time_limit or MAX_TIME_LIMIT_S
    outcomes: list[_Outcome] = []
    for attempt in range(problem.plan.attempts):
        for option, request in enumerate(requests):
            left = budget - (time.perf_counter() - began)
            if left <= 0.0:
                break
            native = {**request, "seed": options.seed + attempt, "time_limit": left}
            if envelope.id is not None:
                native["id"] = envelope.id
            outcome = _plan_once(executor, native, option, cancel)
            outcomes.append(outcome)
            if outcome.code is Code.SUCCESS or outcome.code in FINAL_CODES:
                break
        if outcomes and (outcomes[-1].code is Code.SUCCESS or outcomes[-1].code in FINAL_CODES):
            break
    planned = len(outcomes)
    if not outcomes:
        outcomes.append(_Outcome(Code.TIMED_OUT, "no time was left to plan", None, 0))
    chosen = next((o for o in outcomes if o.code is Code.SUCCESS), None)
    if chosen is None:
        chosen = next((o for o in outcomes if o.code in FINAL_CODES), outcomes[0])
    native_reply = chosen.response
    if native_reply is not None:
        warnings += [w for w in native_reply.warnings if w not in warnings]
        if native_reply.world_version is not None:
            world_version = native_reply.world_version.model_dump()
    joints = list(robot.joint_names)
    start = list(problem.plan.start)
    clearance = None if native_reply is None else native_reply.min_clearance
    return MoveItPlanReply(
        id=envelope.id,
        motion_plan_response=MotionPlanResponse(
            trajectory_start=_start_state(problem, joints, start),
            group_name=problem.group.name,
            trajectory=_trajectory(
                native_reply if chosen.code is Code.SUCCESS else None, moveit.planning_frame(robot)
            ),
            planning_time=time.perf_counter() - began,
            error_code=ErrorCodeReply(val=int(chosen.code)),
        ),
        armplan=ArmplanOutcome(
            status=(
                native_reply.status
                if native_reply is not None
                else "timed_out"
                if chosen.code is Code.TIMED_OUT
                else "invalid"
            ),
            reason=chosen.reason,
            error_name=chosen.code.name,
            planner_used=(
                None
                if native_reply is None
                else (native_reply.planner_used or native_reply.planner)
            ),
            clearance=None if clearance is None or not math.isfinite(clearance) else clearance,
            goal_index=chosen.option if chosen.code is Code.SUCCESS else None,
            seed=chosen.seed,
            goal_constraints=problem.plan.goals[chosen.option].path,
            attempts=planned,
            world_version=world_version,
            warnings=warnings,
            worker=executor.worker_id,
        ),
    )
