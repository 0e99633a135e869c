"""A ``moveit_msgs/MotionPlanRequest`` with a joint goal as armplan's start, goal and fixed joints.

The start is ``start_state.joint_state`` (names and positions) in the robot's joint order; the
values of the robot's lockable joints (a gripper's fingers) become its fixed joints, clipped
into their limits with a warning (as MoveIt's start-state bounds fix does: MotionBenchMaker's
requests open the Panda's fingers to 0.065 against its URDF's limit 0.04). The goal is the one
``goal_constraints[0].joint_constraints[]`` set, in the robot's joint order. The arm's values
are not clipped: a start or goal outside the limits is the planner's to refuse.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

from moveit.exceptions import MessageFormatError, MissingJointError
from moveit.fields import child, field, items, mapping, number, numbers, text

JointRange = tuple[float, float]
"""A joint's lower and upper position limits [rad] or [m]."""


@dataclass(frozen=True)
class RequestConversion:
    """A motion plan request converted.

    Attributes:
        start: Start configuration, in the robot's joint order [rad] or [m].
        goal: Joint goal, in the robot's joint order [rad] or [m].
        fixed_joints: Value of each lockable joint the start state gives, within its limits.
        group_name: The request's planning group (e.g. ``panda_arm``).
        allowed_planning_time: The request's planning time [s] (0 when absent).
        warnings: What was changed or left out, a sentence each (e.g. a finger clipped).
    """

    start: tuple[float, ...]
    goal: tuple[float, ...]
    fixed_joints: dict[str, float]
    group_name: str
    allowed_planning_time: float
    warnings: tuple[str, ...]


def _joint_state(request: Mapping[str, object]) -> dict[str, float]:
    """``start_state.joint_state`` as a name → position mapping."""
    path = "start_state.joint_state"
    start = mapping(field(request, "start_state", ""), "start_state")
    state = mapping(field(start, "joint_state", "start_state"), path)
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


def _goal(request: Mapping[str, object]) -> tuple[dict[str, float], str]:
    """The joint constraints of the one goal, name → position, and their field's path."""
    at = "goal_constraints"
    goals = items(field(request, at, ""), at)
    if len(goals) != 1:
        raise MessageFormatError(f"{at} must hold one goal, got {len(goals)}", at)
    goal = mapping(goals[0], child(at, 0))
    for kind in ("position_constraints", "orientation_constraints", "visibility_constraints"):
        where = child(child(at, 0), kind)
        if items(goal.get(kind), where):
            raise MessageFormatError(
                f"{where} is not supported; give the goal as joint_constraints", where
            )
    path = child(child(at, 0), "joint_constraints")
    out: dict[str, float] = {}
    for i, raw in enumerate(items(goal.get("joint_constraints"), path)):
        where = child(path, i)
        constraint = mapping(raw, where)
        at = child(where, "joint_name")
        name = text(field(constraint, "joint_name", where), at)
        if name in out:
            raise MessageFormatError(f"{at} = {name!r} is given twice", at)
        out[name] = number(field(constraint, "position", where), child(where, "position"))
    return out, path


def _fixed(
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


def request_to_plan(
    request: Mapping[str, Any],
    robot_joints: Sequence[str],
    lockable: Sequence[str],
    limits: Mapping[str, JointRange],
) -> RequestConversion:
    """The start, joint goal and fixed joints of a ``moveit_msgs/MotionPlanRequest``.

    Args:
        request: The request as parsed YAML (e.g. ``yaml.safe_load``).
        robot_joints: The robot's joints, in its configuration order.
        lockable: The joints the robot can hold fixed (a gripper's fingers).
        limits: Position limits of the lockable joints; one without is not clipped.

    Raises:
        MissingJointError: The start state or the goal leaves out a joint of the robot.
        MessageFormatError: A field is missing or malformed, or the goal is not one joint
            goal.
    """
    request = mapping(request, "")
    state = _joint_state(request)
    joints = list(robot_joints)
    for joint in joints:
        if joint not in state:
            raise MissingJointError("start_state.joint_state.name", joint, joints)
    known = {*joints, *lockable}
    warnings = [
        f"start_state.joint_state: {name} is not a joint of the robot; it is left out"
        for name in state
        if name not in known
    ]
    fixed, clipped = _fixed(state, lockable, limits)
    warnings += clipped
    goal, path = _goal(request)
    for joint in joints:
        if joint not in goal:
            raise MissingJointError(path, joint, joints)
    warnings += [
        f"{path}: {name} is not a joint the plan moves; its constraint is left out"
        for name in goal
        if name not in joints
    ]
    group = request.get("group_name", "")
    planning_time = request.get("allowed_planning_time", 0.0)
    return RequestConversion(
        start=tuple(state[j] for j in joints),
        goal=tuple(goal[j] for j in joints),
        fixed_joints=fixed,
        group_name=text(group, "group_name"),
        allowed_planning_time=number(planning_time, "allowed_planning_time"),
        warnings=tuple(warnings),
    )
