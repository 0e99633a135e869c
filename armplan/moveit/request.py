"""A ``moveit_msgs/MotionPlanRequest`` as armplan's start, goals, fixed joints and limits.

The start is ``start_state.joint_state`` (names and positions) in the group's joint order; the
values of the robot's lockable joints (a gripper's fingers) become its fixed joints, clipped
into their limits with a warning (as MoveIt's start-state bounds fix does: MotionBenchMaker's
requests open the Panda's fingers to 0.065 against its URDF's limit 0.04). The arm's values
are not clipped: a start outside the limits is the planner's to refuse.

Each of ``goal_constraints`` is one way to succeed (MoveIt's "any of"): a set of
``joint_constraints`` naming every joint of the group is a joint goal, reached within the
smallest of its tolerances (``tolerance_above``/``below``; armplan's default when all are 0);
a ``position_constraints`` region is a position goal at the centre of each of its primitives
(a sphere within its radius, a box within half its smallest side, a cylinder within the
smaller of its radius and half its height: the largest ball about the centre inside it; each
primitive one more way to succeed); an ``orientation_constraints`` entry is an orientation
goal held within the smallest of its three axis tolerances (all three at π or more: any
orientation). A set with both is a pose goal of that link; a ``target_point_offset`` is
honoured exactly when the same set fixes the link's orientation (the region then shrinks by
the offset's swing within the orientation tolerance).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any, Final

import numpy as np
import pinocchio as pin

from armplan.moveit.exceptions import (
    InvalidGoalError,
    InvalidLinkError,
    MessageFormatError,
    MissingJointError,
)
from armplan.moveit.fields import child, field, items, mapping, number, numbers, text
from armplan.moveit.scene import check_frame, pose, quaternion_rotation

JointRange = tuple[float, float]
"""A joint's lower and upper position limits [rad] or [m]."""

MAX_TIME_LIMIT: Final = 30.0
"""The longest time a plan may take [s] (armplan's cap on ``time_limit``)."""
MIN_TOLERANCE: Final = 1e-6
"""Smallest tolerance a goal keeps [m] or [rad]: MoveIt's 0 means exact, which no numeric
goal test can be."""
RRT_CONNECT_NAMES: Final = ("rrtconnect",)
"""A ``planner_id`` whose last part (after ``/`` or ``::``), lowercased and without the
``kConfigDefault`` suffix, is one of these plans with armplan's RRT-Connect."""
NATIVE_PLANNERS: Final = ("potential", "clfcbf", "rrtconnect")
DEFAULT_ORIENTATION_TOLERANCE: Final = 0.01
"""armplan's orientation tolerance when every axis tolerance is 0 [rad]."""
"""armplan's own planner names, accepted as ``planner_id``."""


@dataclass(frozen=True)
class GoalOption:
    """One way to succeed: an armplan goal with its tolerances.

    Attributes:
        fields: The plan request fields of the goal (``goal`` and, as given, ``tool_frame``,
            ``goal_tolerance``, ``orientation_tolerance``, ``joint_tolerance``).
        path: The goal constraints it comes from (e.g. ``goal_constraints[1]``).
    """

    fields: Mapping[str, Any]
    path: str


@dataclass(frozen=True)
class RequestConversion:
    """A motion plan request converted.

    Attributes:
        start: Start configuration, in the group's joint order [rad] or [m].
        fixed_joints: Value of each lockable joint the start state gives, within its limits.
        goals: The ways to succeed, in the request's order.
        group_name: The request's planning group (e.g. ``panda_arm``).
        allowed_planning_time: The request's planning time [s] (0 when absent).
        time_limit: The plan's time limit [s], or ``None`` for armplan's default.
        attempts: How many times to plan (with other seeds) until one plan succeeds.
        planner: armplan's planner, or ``None`` for the default.
        velocity_scale: Joint velocity limits' factor, (0, 1].
        acceleration_scale: Joint acceleration limits' factor, (0, 1].
        workspace: The workspace box's corners [m] if the request gives one.
        warnings: What was changed or left out, a sentence each (e.g. a finger clipped).
    """

    start: tuple[float, ...]
    fixed_joints: dict[str, float]
    goals: tuple[GoalOption, ...]
    group_name: str
    allowed_planning_time: float
    time_limit: float | None
    attempts: int
    planner: str | None
    velocity_scale: float
    acceleration_scale: float
    workspace: tuple[tuple[float, ...], tuple[float, ...]] | None
    warnings: tuple[str, ...]

    @property
    def goal(self) -> tuple[float, ...]:
        """The first goal's configuration (a joint goal's).

        Raises:
            InvalidGoalError: The first goal is not a joint goal.
        """
        configuration = self.goals[0].fields["goal"].get("configuration")
        if configuration is None:
            raise InvalidGoalError(f"{self.goals[0].path} is not a joint goal", self.goals[0].path)
        return tuple(configuration)


@dataclass(frozen=True)
class RobotFacts:
    """What the conversion reads of the robot.

    Attributes:
        joints: The group's joints, in configuration order.
        lockable: The joints the robot can hold fixed (a gripper's fingers).
        limits: Position limits of the lockable joints; one without is not clipped.
        links: The robot's links (frames a constraint may name).
        frames: Frames that are the world's (a constraint's header may name them).
    """

    joints: tuple[str, ...]
    lockable: tuple[str, ...] = ()
    limits: Mapping[str, JointRange] | None = None
    links: tuple[str, ...] = ()
    frames: tuple[str, ...] = ("", "world")


def joint_state(start: Mapping[str, object], path: str) -> dict[str, float]:
    """A ``sensor_msgs/JointState`` at ``path`` as a name → position mapping."""
    state = mapping(field(start, "joint_state", path), child(path, "joint_state"))
    path = child(path, "joint_state")
    names = [
        text(n, child(child(path, "name"), i))
        for i, n in enumerate(items(field(state, "name", path), child(path, "name")))
    ]
    at = child(path, "position")
    positions = numbers(field(state, "position", path), at)
    if len(positions) != len(names):
        raise MessageFormatError(
            f"{at} must have one value per name ({len(names)}), got {len(positions)}", at
        )
    out: dict[str, float] = {}
    for i, (name, value) in enumerate(zip(names, positions, strict=True)):
        if name in out:
            where = child(child(path, "name"), i)
            raise MessageFormatError(f"{where} = {name!r} is given twice", where)
        out[name] = value
    return out


def fixed_values(
    state: Mapping[str, float],
    lockable: Sequence[str],
    limits: Mapping[str, JointRange],
) -> tuple[dict[str, float], list[str]]:
    """The lockable joints' start values, each clipped into its limits, with the warnings."""
    fixed: dict[str, float] = {}
    warnings: list[str] = []
    for joint in lockable:
        if joint not in state:
            continue
        value = state[joint]
        lower, upper = limits.get(joint, (-float("inf"), float("inf")))
        clipped = min(max(value, lower), upper)
        if clipped != value:
            side = "above its upper" if value > upper else "below its lower"
            warnings.append(
                f"start_state.joint_state: {joint} = {value:.6g} is {side} limit "
                f"{clipped:.6g}; clipped to {clipped:.6g}"
            )
        fixed[joint] = clipped
    return fixed, warnings


def _tolerance(values: Sequence[float]) -> float | None:
    """The smallest of ``values``, floored at :data:`MIN_TOLERANCE`; ``None`` when all are 0.

    A 0 beside positive tolerances holds that side (or axis) exact, as MoveIt does; all at 0
    leave armplan's default (no numeric goal test is exact).
    """
    if not values or max(values) <= 0.0:
        return None
    return max(min(values), MIN_TOLERANCE)


def _joint_goal(
    constraints: Sequence[object], path: str, joints: Sequence[str]
) -> tuple[dict[str, Any], list[str]]:
    """A set's joint constraints as a configuration goal, with warnings."""
    positions: dict[str, float] = {}
    tolerances: list[float] = []
    for i, raw in enumerate(constraints):
        where = child(path, i)
        constraint = mapping(raw, where)
        at = child(where, "joint_name")
        name = text(field(constraint, "joint_name", where), at)
        if name in positions:
            raise InvalidGoalError(f"{at} = {name!r} is constrained twice", at)
        positions[name] = number(field(constraint, "position", where), child(where, "position"))
        for side in ("tolerance_above", "tolerance_below"):
            value = number(constraint.get(side, 0.0), child(where, side))
            if value < 0.0:
                raise InvalidGoalError(
                    f"{child(where, side)} = {value:g} must be >= 0", child(where, side)
                )
            if name in joints:
                tolerances.append(value)
    for joint in joints:
        if joint not in positions:
            raise InvalidGoalError(
                f"{path} has no {joint}; a joint goal must constrain every joint of the group: "
                + ", ".join(joints),
                path,
            )
    warnings = [
        f"{path}: {name} is not a joint the plan moves; its constraint is left out"
        for name in positions
        if name not in joints
    ]
    out: dict[str, Any] = {"goal": {"configuration": [positions[j] for j in joints]}}
    tolerance = _tolerance(tolerances)
    if tolerance is not None:
        out["joint_tolerance"] = tolerance
    return out, warnings


def _link(constraint: Mapping[str, object], path: str, facts: RobotFacts) -> str:
    at = child(path, "link_name")
    link = text(field(constraint, "link_name", path), at)
    if link not in facts.links:
        raise InvalidLinkError(at, link, facts.links)
    return link


def _regions(constraint: Mapping[str, object], path: str) -> list[tuple[np.ndarray, float]]:
    """A position constraint's region as balls (centre [m], radius [m]) in the header frame."""
    at = child(path, "constraint_region")
    region = mapping(field(constraint, "constraint_region", path), at)
    if items(region.get("meshes"), child(at, "meshes")):
        where = child(at, "meshes")
        raise InvalidGoalError(f"{where} is not supported; give the region as primitives", where)
    primitives = items(region.get("primitives"), child(at, "primitives"))
    poses = items(region.get("primitive_poses"), child(at, "primitive_poses"))
    if not primitives:
        where = child(at, "primitives")
        raise InvalidGoalError(f"{where} is empty: the region holds no point", where)
    if len(poses) != len(primitives):
        where = child(at, "primitive_poses")
        raise MessageFormatError(
            f"{where} must have one pose per primitive ({len(primitives)}), got {len(poses)}",
            where,
        )
    balls = []
    for k, raw in enumerate(primitives):
        where = child(child(at, "primitives"), k)
        primitive = mapping(raw, where)
        kind = primitive.get("type")
        kind = kind.lower() if isinstance(kind, str) else kind
        dims = numbers(primitive.get("dimensions"), child(where, "dimensions"))
        sizes: dict[object, int] = {1: 3, 2: 1, 3: 2, "box": 3, "sphere": 1, "cylinder": 2}
        known = isinstance(kind, int | str) and not isinstance(kind, bool) and kind in sizes
        if not known or len(dims) != sizes[kind] or min(dims, default=0.0) <= 0.0:
            raise InvalidGoalError(
                f"{where} = {dict(primitive)!r} is not a goal region; choose a box (type 1, "
                "3 sizes), a sphere (2, [radius]) or a cylinder (3, [height, radius]), sizes > 0",
                where,
            )
        if kind in (1, "box"):
            radius = min(dims) / 2.0
        elif kind in (2, "sphere"):
            radius = dims[0]
        else:
            radius = min(dims[0] / 2.0, dims[1])
        centre = pose(poses[k], child(child(at, "primitive_poses"), k)).translation
        balls.append((np.array(centre, dtype=float), radius))
    return balls


def _orientation(
    constraint: Mapping[str, object], path: str
) -> tuple[np.ndarray | None, float | None]:
    """An orientation constraint's rotation and tolerance [rad]; ``None`` when it is free."""
    rotation = quaternion_rotation(
        field(constraint, "orientation", path), child(path, "orientation")
    )
    tolerances = []
    for axis in "xyz":
        key = f"absolute_{axis}_axis_tolerance"
        value = number(constraint.get(key, 0.0), child(path, key))
        if value < 0.0:
            raise InvalidGoalError(f"{child(path, key)} = {value:g} must be >= 0", child(path, key))
        tolerances.append(value)
    if min(tolerances) >= math.pi:
        return None, None
    if max(tolerances) >= math.pi:
        key = f"absolute_{'xyz'[int(np.argmax(tolerances))]}_axis_tolerance"
        raise InvalidGoalError(
            f"{child(path, key)} = {max(tolerances):g} frees one axis while another is held; "
            "armplan holds every axis within one angle: give all three below π, or all at π",
            child(path, key),
        )
    return rotation, _tolerance(tolerances)


def _pose_goals(
    constraints: Mapping[str, object], path: str, facts: RobotFacts
) -> list[dict[str, Any]]:
    """A set's position and orientation constraints as goals (one per region primitive)."""
    positions = items(constraints.get("position_constraints"), child(path, "position_constraints"))
    orientations = items(
        constraints.get("orientation_constraints"), child(path, "orientation_constraints")
    )
    for key, listed in (
        ("position_constraints", positions),
        ("orientation_constraints", orientations),
    ):
        if len(listed) > 1:
            where = child(child(path, key), 1)
            raise InvalidGoalError(
                f"{where}: armplan's goals constrain one link once; give one {key[:-1]} per set "
                "(several sets are several ways to succeed)",
                where,
            )
    link = None
    rotation: np.ndarray | None = None
    orientation_tolerance: float | None = None
    if orientations:
        where = child(child(path, "orientation_constraints"), 0)
        constraint = mapping(orientations[0], where)
        link = _link(constraint, where, facts)
        check_frame(constraint, where, facts.frames)
        rotation, orientation_tolerance = _orientation(constraint, where)
    if not positions:
        if rotation is None:
            where = child(path, "orientation_constraints")
            raise InvalidGoalError(
                f"{where} leaves every axis free: the set constrains nothing", where
            )
        quat = pin.Quaternion(rotation).coeffs()
        option: dict[str, Any] = {
            "goal": {"orientation": [float(v) for v in quat]},
            "tool_frame": link,
        }
        if orientation_tolerance is not None:
            option["orientation_tolerance"] = orientation_tolerance
        return [option]
    where = child(child(path, "position_constraints"), 0)
    constraint = mapping(positions[0], where)
    position_link = _link(constraint, where, facts)
    if link is not None and position_link != link:
        at = child(where, "link_name")
        raise InvalidGoalError(
            f"{at} = {position_link!r} is not the orientation constraint's link {link!r}; "
            "armplan's goals constrain one link",
            at,
        )
    check_frame(constraint, where, facts.frames)
    at = child(where, "target_point_offset")
    offset = np.zeros(3)
    if constraint.get("target_point_offset") is not None:
        raw = constraint["target_point_offset"]
        offset = np.array(
            [number(mapping(raw, at).get(k, 0.0), child(at, k)) for k in "xyz"]
            if isinstance(raw, Mapping)
            else numbers(raw, at, 3)
        )
    swing = 0.0
    if np.linalg.norm(offset) > 0.0:
        if rotation is None:
            raise InvalidGoalError(
                f"{at} = {offset.tolist()} needs the link's orientation fixed in the same set "
                "(an orientation constraint on it); or give the offset as 0",
                at,
            )
        held = (
            DEFAULT_ORIENTATION_TOLERANCE
            if orientation_tolerance is None
            else orientation_tolerance
        )
        swing = float(np.linalg.norm(offset)) * held
    out = []
    for centre, radius in _regions(constraint, where):
        tolerance = radius - swing
        if tolerance <= 0.0:
            raise InvalidGoalError(
                f"{child(where, 'constraint_region')}: a region of radius {radius:g} m is "
                f"smaller than the offset's swing {swing:g} m within the orientation tolerance",
                child(where, "constraint_region"),
            )
        target = centre if rotation is None else centre - rotation @ offset
        goal: dict[str, Any] = {"position": [float(v) for v in target]}
        fields: dict[str, Any] = {
            "tool_frame": position_link,
            "goal_tolerance": max(tolerance, MIN_TOLERANCE),
        }
        if rotation is not None:
            goal["orientation"] = [float(v) for v in pin.Quaternion(rotation).coeffs()]
            if orientation_tolerance is not None:
                fields["orientation_tolerance"] = orientation_tolerance
        out.append({"goal": goal, **fields})
    return out


def _goals(request: Mapping[str, object], facts: RobotFacts) -> tuple[list[GoalOption], list[str]]:
    """Every way to succeed of ``goal_constraints``, with warnings."""
    at = "goal_constraints"
    sets = items(field(request, at, ""), at)
    if not sets:
        raise InvalidGoalError(f"{at} is empty: give at least one set of goal constraints", at)
    options: list[GoalOption] = []
    warnings: list[str] = []
    for i, raw in enumerate(sets):
        path = child(at, i)
        constraints = mapping(raw, path)
        where = child(path, "visibility_constraints")
        if items(constraints.get("visibility_constraints"), where):
            raise InvalidGoalError(
                f"{where} is not supported; give joint, position or orientation constraints", where
            )
        joints = items(constraints.get("joint_constraints"), child(path, "joint_constraints"))
        posed = items(constraints.get("position_constraints"), child(path, "position_constraints"))
        oriented = items(
            constraints.get("orientation_constraints"), child(path, "orientation_constraints")
        )
        if joints and (posed or oriented):
            raise InvalidGoalError(
                f"{path} mixes joint constraints with link constraints; give them as separate sets",
                path,
            )
        if joints:
            fields, notes = _joint_goal(joints, child(path, "joint_constraints"), facts.joints)
            options.append(GoalOption(fields, path))
            warnings += notes
        elif posed or oriented:
            options += [GoalOption(f, path) for f in _pose_goals(constraints, path, facts)]
        else:
            raise InvalidGoalError(f"{path} constrains nothing", path)
    return options, warnings


def _refuse_path_constraints(request: Mapping[str, object]) -> None:
    """Refuse path or trajectory constraints that constrain something (armplan keeps none).

    Raises:
        InvalidGoalError: A non-empty ``path_constraints`` or ``trajectory_constraints``.
    """
    kinds = ("joint_constraints", "position_constraints", "orientation_constraints",
             "visibility_constraints")  # fmt: skip
    raw = request.get("path_constraints")
    if raw is not None:
        path = mapping(raw, "path_constraints")
        for kind in kinds:
            if items(path.get(kind), child("path_constraints", kind)):
                at = child("path_constraints", kind)
                raise InvalidGoalError(
                    f"{at} is not supported: armplan keeps no constraint along the path; "
                    "leave path_constraints empty",
                    at,
                )
    raw = request.get("trajectory_constraints")
    if raw is not None:
        at = child("trajectory_constraints", "constraints")
        if items(mapping(raw, "trajectory_constraints").get("constraints"), at):
            raise InvalidGoalError(f"{at} is not supported; leave trajectory_constraints empty", at)


def planner_of(planner_id: str) -> tuple[str | None, list[str]]:
    """Armplan's planner of a ``planner_id`` (``None``: the default), with a warning if unknown."""
    if not planner_id:
        return None, []
    if planner_id in NATIVE_PLANNERS:
        return planner_id, []
    last = planner_id.replace("::", "/").rsplit("/", 1)[-1].lower()
    last = last.removesuffix("kconfigdefault")
    if last in RRT_CONNECT_NAMES:
        return "rrtconnect", []
    return None, [
        f"planner_id = {planner_id!r} is not one of armplan's planners "
        f"({', '.join(NATIVE_PLANNERS)}, or an RRTConnect name); the default planner is used"
    ]


def scaling_factor(value: float, field: str, warnings: list[str]) -> float:
    """A velocity or acceleration scaling factor as MoveIt reads it: in (0, 1], else 1.

    0 (the message's default) means 1; another value outside (0, 1] adds a warning.
    """
    if 0.0 < value <= 1.0:
        return value
    if value != 0.0:
        warnings.append(f"{field} = {value:g} is outside (0, 1]; 1 is used")
    return 1.0


def _workspace(
    request: Mapping[str, object], facts: RobotFacts
) -> tuple[tuple[float, ...], tuple[float, ...]] | None:
    raw = request.get("workspace_parameters")
    if raw is None:
        return None
    path = "workspace_parameters"
    params = mapping(raw, path)
    check_frame(params, path, facts.frames)
    corners = []
    for key in ("min_corner", "max_corner"):
        at = child(path, key)
        value = params.get(key)
        if value is None:
            return None
        corners.append(
            tuple(number(mapping(value, at).get(k, 0.0), child(at, k)) for k in "xyz")
            if isinstance(value, Mapping)
            else numbers(value, at, 3)
        )
    low, high = corners
    if not all(a <= b for a, b in zip(low, high, strict=True)):
        raise MessageFormatError(
            f"{path}: min_corner {list(low)} must not exceed max_corner {list(high)}", path
        )
    return low, high


def request_to_plan(request: Mapping[str, Any], facts: RobotFacts) -> RequestConversion:
    """The start, goals, fixed joints and limits of a ``moveit_msgs/MotionPlanRequest``.

    Args:
        request: The request as parsed YAML or JSON.
        facts: The group's joints and the robot's lockable joints, limits, links and frames.

    Raises:
        MissingJointError: The start state leaves out a joint of the group.
        InvalidGoalError: Goal constraints that armplan cannot honour.
        InvalidLinkError: A constraint on a link the robot does not have.
        UnsupportedFrameError: A constraint in a frame that is not the world's.
        MessageFormatError: A field is missing or malformed.
    """
    request = mapping(request, "")
    start = mapping(field(request, "start_state", ""), "start_state")
    state = joint_state(start, "start_state")
    joints = list(facts.joints)
    for joint in joints:
        if joint not in state:
            raise MissingJointError("start_state.joint_state.name", joint, joints)
    known = {*joints, *facts.lockable}
    warnings = [
        f"start_state.joint_state: {name} is not a joint of the robot; it is left out"
        for name in state
        if name not in known
    ]
    fixed, clipped = fixed_values(state, facts.lockable, facts.limits or {})
    warnings += clipped
    options, notes = _goals(request, facts)
    warnings += notes
    _refuse_path_constraints(request)
    planning_time = number(request.get("allowed_planning_time", 0.0), "allowed_planning_time")
    if planning_time < 0.0:
        raise MessageFormatError(
            f"allowed_planning_time = {planning_time:g} is not allowed; it must be >= 0",
            "allowed_planning_time",
        )
    time_limit = None
    if planning_time > 0.0:
        time_limit = min(planning_time, MAX_TIME_LIMIT)
        if planning_time > MAX_TIME_LIMIT:
            warnings.append(
                f"allowed_planning_time = {planning_time:g} s is above armplan's cap; "
                f"{MAX_TIME_LIMIT:g} s is used"
            )
    attempts = request.get("num_planning_attempts", 1)
    if isinstance(attempts, bool) or not isinstance(attempts, int) or attempts < 0:
        raise MessageFormatError(
            f"num_planning_attempts = {attempts!r} is not allowed; it must be an integer >= 0",
            "num_planning_attempts",
        )
    planner, planner_notes = planner_of(text(request.get("planner_id", ""), "planner_id"))
    warnings += planner_notes
    scales = [
        scaling_factor(number(request.get(key, 0.0), key), key, warnings)
        for key in ("max_velocity_scaling_factor", "max_acceleration_scaling_factor")
    ]
    return RequestConversion(
        start=tuple(state[j] for j in joints),
        fixed_joints=fixed,
        goals=tuple(options),
        group_name=text(request.get("group_name", ""), "group_name"),
        allowed_planning_time=planning_time,
        time_limit=time_limit,
        attempts=max(attempts, 1),
        planner=planner,
        velocity_scale=scales[0],
        acceleration_scale=scales[1],
        workspace=_workspace(request, facts),
        warnings=tuple(warnings),
    )
