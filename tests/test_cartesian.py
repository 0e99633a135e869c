"""Cartesian paths (``<prefix>/cartesian``, MoveIt's ``GetCartesianPath``) on the Panda.

Paths are asked of a worker's executor and, once, of a real worker over zenoh (the fixtures of
conftest.py). Every answer is judged independently: the hand's poses by the forward kinematics
of ``benchmarks/clearance.py``'s own Pinocchio model of example-robot-data's URDF, the points
and the straight motions between them by its coal distances every 0.005 rad, the jump rule by
its definition recomputed from the path.
"""

from __future__ import annotations

import json
from typing import Any, Final

import numpy as np
import pinocchio as pin
import pytest
from benchmark_modules import load
from numpy.typing import NDArray

import robots
from armplan import ik
from armplan.ik.cartesian import MIN_STEPS_FOR_JUMP, CartesianParams, absolute_jump, relative_jump
from armplan.trajectories import JointLimits
from clients import PlanClient, PlanError
from planners import CancelFlag
from service.cartesian import cartesian
from service.cartesian_protocol import (
    MAX_WAYPOINTS,
    PREEMPTED,
    START_STATE_IN_COLLISION,
    SUCCESS,
    CartesianRequest,
    CartesianResponse,
    cartesian_schemas,
)
from service.errors import error_detail
from service.planning import PlanExecutor
from service.protocol import ErrorCode
from service.ros_messages import DurationReply

CL = load("clearance")
FloatArray = NDArray[np.float64]

READY: Final = np.array([0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785])
"""The Panda's ready configuration: the hand points straight down over free space."""
HAND: Final = "panda_hand_tcp"
MAX_STEP: Final = 0.01
DROP: Final = 0.2
MARGIN: Final = 0.01
LINE_TOLERANCE: Final = 1e-4
"""Largest distance of a point's hand from its line [m] and angle from its orientation [rad]."""
FINGERS: Final = ("panda_finger_joint1", "panda_finger_joint2")


@pytest.fixture(scope="module")
def executor() -> PlanExecutor:
    return PlanExecutor("test-cartesian")


@pytest.fixture(scope="module")
def panda(executor: PlanExecutor) -> robots.Robot:
    return executor.robot("panda")


@pytest.fixture(scope="module")
def independent() -> Any:
    """The independent checker's Panda (fingers closed), without obstacles."""
    return CL.ClearanceChecker(CL.panda_files("meshes", 0.0))


def hand_pose(check: Any, q: FloatArray, frame: str = HAND) -> pin.SE3:
    """The frame's pose at ``q`` by the independent model's forward kinematics."""
    pin.framesForwardKinematics(check.model, check.data, np.asarray(q, dtype=float))
    pose: pin.SE3 = pin.SE3(check.data.oMf[check.model.getFrameId(frame)])
    return pose


def pose_message(pose: pin.SE3) -> dict[str, Any]:
    """A ``geometry_msgs/Pose`` of ``pose``."""
    x, y, z = pose.translation.tolist()
    qx, qy, qz, qw = pin.Quaternion(pose.rotation).coeffs().tolist()
    return {
        "position": {"x": x, "y": y, "z": z},
        "orientation": {"x": qx, "y": qy, "z": qz, "w": qw},
    }


def moved(pose: pin.SE3, offset: tuple[float, float, float], rotation: Any = None) -> pin.SE3:
    """``pose`` translated by ``offset`` [m] (world axes) and turned by ``rotation`` (local)."""
    out = pin.SE3(pose)
    out.translation = pose.translation + np.array(offset)
    if rotation is not None:
        out.rotation = pose.rotation @ rotation
    return out


def request(
    waypoints: list[pin.SE3], q: FloatArray = READY, names: list[str] | None = None, **extra: Any
) -> dict[str, Any]:
    """A Cartesian request for the Panda's hand from ``q`` through ``waypoints``."""
    joints = names if names is not None else [f"panda_joint{k}" for k in range(1, 8)]
    return {
        "start_state": {"joint_state": {"name": joints, "position": list(map(float, q))}},
        "group_name": "panda_arm",
        "link_name": HAND,
        "waypoints": [pose_message(w) for w in waypoints],
        "max_step": MAX_STEP,
        "margin": MARGIN,
        **extra,
    }


def answer(executor: PlanExecutor, message: dict[str, Any]) -> CartesianResponse:
    return cartesian(executor, json.dumps(message).encode())


def refused(executor: PlanExecutor, message: dict[str, Any]) -> Any:
    """The error detail of a request the executor refuses."""
    with pytest.raises(Exception) as raised:
        answer(executor, message)
    return error_detail(raised.value)


def positions(reply: CartesianResponse) -> FloatArray:
    return np.array([p.positions for p in reply.solution.joint_trajectory.points])


def line_distance(p: FloatArray, a: FloatArray, b: FloatArray) -> float:
    """Distance of ``p`` from the segment ``a → b`` [m]."""
    ab = b - a
    s = float(np.clip((p - a) @ ab / (ab @ ab), 0.0, 1.0))
    return float(np.linalg.norm(p - (a + s * ab)))


def angle(a: FloatArray, b: FloatArray) -> float:
    """Angle of the rotation from ``a`` to ``b`` [rad]."""
    return float(np.linalg.norm(pin.log3(a.T @ b)))


def box_world(top: float, x: float) -> dict[str, Any]:
    """A 12 cm square slab under the hand, its top at height ``top`` [m]."""
    return {
        "spheres": [],
        "obstacles": [
            {
                "type": "box",
                "size": [0.12, 0.12, 0.04],
                "position": [x, 0.0, top - 0.02],
                "influence": 0.05,
            }
        ],
    }


def box_checker(world: dict[str, Any]) -> Any:
    return CL.ClearanceChecker(CL.panda_files("meshes", 0.0), obstacles=CL.world_obstacles(world))


def obstacle_distance(check: Any, q: FloatArray) -> float:
    """Smallest distance of any body to the obstacles at ``q`` (self pairs left out) [m]."""
    return float(check.distances(q)[check.n_self :].min())


# A straight drop over free space.


def test_a_straight_drop_is_followed_on_its_line_in_steps_of_at_most_max_step(
    executor: PlanExecutor, independent: Any
) -> None:
    start = hand_pose(independent, READY)
    goal = moved(start, (0.0, 0.0, -DROP))
    reply = answer(executor, request([goal]))
    assert (reply.status, reply.fraction, reply.error_code.val) == ("complete", 1.0, SUCCESS)
    assert reply.link_name == HAND and reply.group_name == "panda_arm"
    assert reply.steps == round(DROP / MAX_STEP)
    trajectory = reply.solution.joint_trajectory
    assert trajectory.joint_names == [f"panda_joint{k}" for k in range(1, 8)]
    assert trajectory.header.frame_id == "panda_link0"
    path = positions(reply)
    assert len(path) == reply.steps + 1
    np.testing.assert_array_equal(path[0], READY)
    hands = [hand_pose(independent, q) for q in path]
    where = np.array([h.translation for h in hands])
    for h in hands:
        assert line_distance(h.translation, start.translation, goal.translation) < LINE_TOLERANCE
        assert angle(h.rotation, start.rotation) < LINE_TOLERANCE
    assert np.all(np.diff(where[:, 2]) < 0.0)  # always down
    assert np.max(np.linalg.norm(np.diff(where, axis=0), axis=1)) <= MAX_STEP + 1e-6
    assert np.linalg.norm(where[-1] - goal.translation) < 1e-5
    check = independent.inspect(path, margin=MARGIN - 1e-6)
    assert check.clear, check
    assert reply.start_state.joint_state.name == [*trajectory.joint_names, *FINGERS]
    assert reply.start_state.joint_state.position == [*READY.tolist(), 0.0, 0.0]


def test_the_points_are_timed_within_the_joint_limits_at_rest_at_both_ends(
    executor: PlanExecutor, panda: robots.Robot, independent: Any
) -> None:
    goal = moved(hand_pose(independent, READY), (0.0, 0.0, -DROP))
    reply = answer(executor, request([goal], max_velocity_scaling_factor=0.5))
    points = reply.solution.joint_trajectory.points
    times = np.array([p.time_from_start.sec + p.time_from_start.nanosec * 1e-9 for p in points])
    assert times[0] == 0.0 and np.all(np.diff(times) > 0.0)
    assert all(0 <= p.time_from_start.nanosec < 1_000_000_000 for p in points)
    assert reply.duration == pytest.approx(times[-1], abs=1e-9)
    assert "TOPP-RA" in reply.timing and "certified clear" in reply.timing
    v = np.array([p.velocities for p in points])
    limits = JointLimits.for_robot(panda, velocity_scale=0.5)
    assert np.all(np.abs(v) <= limits.velocity * (1 + 1e-6))
    assert not np.any(v[0]) and not np.any(v[-1])
    path = positions(reply)
    for k in range(1, len(path) - 1):  # each velocity points along the path
        assert float(v[k] @ (path[k + 1] - path[k - 1])) > 0.0
    slower = answer(executor, request([goal]))  # full speed: shorter
    assert slower.duration < reply.duration


# A box halfway down.


def test_a_box_halfway_down_stops_the_path_clear_of_it(
    executor: PlanExecutor, independent: Any
) -> None:
    start = hand_pose(independent, READY)
    x = float(start.translation[0])
    probe_top = 0.3  # well below the hand: its distance to the hand is the hand's height above
    gap = obstacle_distance(box_checker(box_world(probe_top, x)), READY)
    contact = 0.105  # the hand comes within the margin of the box after this much of the drop
    top = probe_top + gap - contact - MARGIN
    world = box_world(top, x)
    reply = answer(executor, request([moved(start, (0.0, 0.0, -DROP))], world=world))
    assert (reply.status, reply.error_code.val) == ("collision", SUCCESS)
    assert abs(reply.fraction - contact / DROP) <= MAX_STEP / DROP
    assert "box 0" in reply.reason
    path = positions(reply)
    assert reply.fraction == pytest.approx((len(path) - 1) * MAX_STEP / DROP)
    check = box_checker(world)
    assert obstacle_distance(check, path[-1]) > MARGIN
    assert obstacle_distance(check, path[-1]) < MARGIN + MAX_STEP + 1e-6  # stopped near it
    whole = check.inspect(path, margin=MARGIN - 1e-6)
    assert whole.clear, whole


def test_without_avoid_collisions_the_path_goes_through_the_box(
    executor: PlanExecutor, independent: Any
) -> None:
    start = hand_pose(independent, READY)
    x = float(start.translation[0])
    world = box_world(float(start.translation[2]) - DROP / 2, x)
    message = request([moved(start, (0.0, 0.0, -DROP))], world=world, avoid_collisions=False)
    reply = answer(executor, message)
    assert (reply.status, reply.fraction, reply.avoid_collisions) == ("complete", 1.0, False)
    assert any("avoid_collisions is false" in w for w in reply.warnings)
    assert box_checker(world).inspect(positions(reply)).min_distance < 0.0
    assert answer(executor, {**message, "avoid_collisions": True}).status == "collision"


def test_a_start_in_collision_follows_nothing(executor: PlanExecutor, independent: Any) -> None:
    start = hand_pose(independent, READY)
    world = box_world(float(start.translation[2]) + 0.01, float(start.translation[0]))
    reply = answer(executor, request([moved(start, (0.0, 0.0, -DROP))], world=world))
    assert (reply.status, reply.fraction) == ("start_in_collision", 0.0)
    assert reply.error_code.val == START_STATE_IN_COLLISION
    np.testing.assert_array_equal(positions(reply), [READY])


# Joint-space jumps.


def test_the_relative_jump_rule_on_a_constructed_sequence() -> None:
    # MoveIt's own case: steps 0.01, 0.01, 0, 1.01, 0, 1.01 have mean 0.34, and
    # 1.01 > 2.97 × 0.34 = 1.0098: the path keeps the 4 points before the first 1.01.
    path = np.array([[0.0], [0.01], [0.02], [0.02], [1.03], [1.03], [2.04]])
    deltas = np.diff(path, axis=0)
    assert relative_jump(deltas, 2.97) == 4
    assert relative_jump(deltas, 2.98) is None  # 2.98 × 0.34 = 1.0132 > 1.01
    # The distance of a step is the sum of its joints' changes.
    two = np.array([[0.1, -0.1], [0.1, 0.1], [0.3, -0.3], [0.1, 0.1]])
    assert relative_jump(two, 1.5) == 3  # 1.2 > 1.5 × 0.6
    assert relative_jump(two, 2.0) is None
    kinds = ["revolute", "prismatic"]
    assert absolute_jump(two, 0.25, 0.0, kinds) == 3
    assert absolute_jump(two, 0.0, 0.25, kinds) == 3
    assert absolute_jump(two, 0.35, 0.35, kinds) is None
    assert absolute_jump(two, 0.0, 0.0, kinds) is None


def test_jump_threshold_cuts_the_path_where_the_rule_says(
    executor: PlanExecutor, independent: Any
) -> None:
    goal = moved(hand_pose(independent, READY), (0.0, 0.0, -DROP))
    full = positions(answer(executor, request([goal])))
    d = np.abs(np.diff(full, axis=0)).sum(axis=1)
    factor = 1.0  # every step above the mean is a jump
    keep = int(np.flatnonzero(d > factor * d.mean())[0]) + 1
    reply = answer(executor, request([goal], jump_threshold=factor))
    assert (reply.status, reply.error_code.val) == ("jump", SUCCESS)
    assert len(full) - 1 >= MIN_STEPS_FOR_JUMP
    np.testing.assert_array_equal(positions(reply), full[:keep])
    assert reply.fraction == pytest.approx(keep / len(full), abs=1e-15)
    assert f"from point {keep - 1} to point {keep}" in reply.reason
    assert answer(executor, request([goal], jump_threshold=3.0)).fraction == 1.0
    # An absolute threshold: the first step that turns a revolute joint by more than it.
    limit = 0.02
    first = int(np.flatnonzero(np.any(np.abs(np.diff(full, axis=0)) > limit, axis=1))[0])
    cut = answer(executor, request([goal], revolute_jump_threshold=limit))
    assert cut.status == "jump"
    np.testing.assert_array_equal(positions(cut), full[: first + 1])
    assert cut.fraction == pytest.approx((first + 1) / len(full), abs=1e-15)


# Joint limits and reach.


def test_a_turn_past_joint_7s_limit_stops_inside_the_limits(
    executor: PlanExecutor, panda: robots.Robot, independent: Any
) -> None:
    start = hand_pose(independent, READY)
    down = moved(start, (0.0, 0.0, -0.05))
    turned = moved(down, (0.0, 0.0, 0.0), pin.utils.rotate("z", 3.0))
    reply = answer(executor, request([down, turned]))
    assert (reply.status, reply.error_code.val) == ("joint_limit", SUCCESS)
    assert "panda_joint7" in reply.reason
    path = positions(reply)
    assert np.all(path >= panda.lower_limits) and np.all(path <= panda.upper_limits)
    rotation_step = MAX_STEP / 0.3
    assert panda.upper_limits[6] - path[-1, 6] < 2 * rotation_step
    # MoveIt's fraction: the first segment done, then k of the second's n steps.
    params = CartesianParams(MAX_STEP)
    result = ik.cartesian_path(panda, READY, [down, turned], params, link=HAND)
    first, second = result.segment_steps
    assert result.stopped_at is not None
    k = result.stopped_at - first - 1
    assert 0 < k < second
    assert reply.fraction == pytest.approx((1 + k / second) / 2, abs=1e-15)
    for q in path:  # on the line, every orientation between the two (about the hand's z)
        pose = hand_pose(independent, q)
        assert line_distance(pose.translation, start.translation, down.translation) < 1e-4
        assert angle(start.rotation, pose.rotation) <= 3.0 + LINE_TOLERANCE


def test_a_path_out_of_reach_stops_where_the_inverse_kinematics_fails(
    executor: PlanExecutor, independent: Any
) -> None:
    start = hand_pose(independent, READY)
    up = moved(start, (0.0, 0.0, 0.6))
    reply = answer(executor, request([up], avoid_collisions=False))
    assert (reply.status, reply.error_code.val) == ("ik_failed", SUCCESS)
    assert 0.0 < reply.fraction < 1.0
    assert "did not converge" in reply.reason
    last = hand_pose(independent, positions(reply)[-1])
    reached = float(last.translation[2] - start.translation[2])
    assert reached == pytest.approx(reply.fraction * 0.6, abs=1e-5)


def test_a_cancelled_path_stops_at_its_first_step(panda: robots.Robot) -> None:
    flag = CancelFlag()
    flag.set("test")
    panda.kinematics(READY)
    goal = moved(pin.SE3(panda.data.oMf[panda.tool_frame_id]), (0.0, 0.0, -DROP))
    result = ik.cartesian_path(panda, READY, [goal], CartesianParams(MAX_STEP), cancel=flag)
    assert (result.status, result.fraction, result.stopped_at) == ("cancelled", 0.0, 1)
    assert "test" in result.reason
    assert PREEMPTED == -7


# Start states and malformed requests.


def test_finger_values_become_fixed_joints_clipped_into_their_limits(
    executor: PlanExecutor, independent: Any
) -> None:
    goal = moved(hand_pose(independent, READY), (0.0, 0.0, -0.05))
    names = [*(f"panda_joint{k}" for k in range(1, 8)), *FINGERS]
    reply = answer(executor, request([goal], np.r_[READY, 0.065, 0.02], names))
    assert reply.status == "complete"
    assert reply.warnings[0] == (
        "start_state.joint_state: panda_finger_joint1 = 0.065 is above its upper limit 0.04; "
        "clipped to 0.04"
    )
    assert reply.start_state.joint_state.position[-2:] == [0.04, 0.02]


def test_odd_quaternions_and_scaling_factors_are_read_as_moveit_reads_them(
    executor: PlanExecutor, independent: Any
) -> None:
    start = hand_pose(independent, READY)
    message = request([moved(start, (0.0, 0.0, -0.05))], max_acceleration_scaling_factor=1.5)
    message["waypoints"][0]["orientation"] = {
        k: 2.0 * v for k, v in message["waypoints"][0]["orientation"].items()
    }
    reply = answer(executor, message)
    assert reply.status == "complete"
    assert reply.warnings == [
        "waypoints[0].orientation has norm 2; it is normalized",
        "max_acceleration_scaling_factor = 1.5 is outside (0, 1]; 1 is used",
    ]
    last = hand_pose(independent, positions(reply)[-1])
    assert angle(last.rotation, start.rotation) < LINE_TOLERANCE


def test_durations_are_whole_seconds_and_nanoseconds() -> None:
    assert (DurationReply.of(1.25).sec, DurationReply.of(1.25).nanosec) == (1, 250_000_000)
    assert (DurationReply.of(1.9999999999).sec, DurationReply.of(1.9999999999).nanosec) == (2, 0)
    assert DurationReply.of(0.0).seconds == 0.0


BAD: Final[dict[str, tuple[dict[str, Any], ErrorCode, str]]] = {
    "max-step-0": ({"max_step": 0}, ErrorCode.INVALID_REQUEST, "max_step"),
    "no-waypoint": ({"waypoints": []}, ErrorCode.INVALID_REQUEST, "waypoints"),
    "too-many-steps": ({"max_step": 1e-6}, ErrorCode.TOO_LARGE, "max_step"),
    "frame": ({"header": {"frame_id": "panda_hand"}}, ErrorCode.INVALID_REQUEST, "header.frame_id"),
    "is-diff": (
        {"start_state": {"joint_state": {"name": [], "position": []}, "is_diff": True}},
        ErrorCode.INVALID_REQUEST,
        "start_state.is_diff",
    ),
    "unknown-field": ({"path_constrain": {}}, ErrorCode.INVALID_REQUEST, "path_constrain"),
    "path-constraint": (
        {"path_constraints": {"joint_constraints": [{"joint_name": "panda_joint1"}]}},
        ErrorCode.INVALID_REQUEST,
        "path_constraints.joint_constraints",
    ),
    "speed-limit": ({"max_cartesian_speed": 0.1}, ErrorCode.INVALID_REQUEST, "max_cartesian_speed"),
    "negative-jump": ({"jump_threshold": -1}, ErrorCode.INVALID_REQUEST, "jump_threshold"),
}


@pytest.mark.parametrize("case", sorted(BAD))
def test_a_malformed_request_is_refused_naming_its_field(
    executor: PlanExecutor, independent: Any, case: str
) -> None:
    changes, code, field = BAD[case]
    message = {**request([moved(hand_pose(independent, READY), (0.0, 0.0, -DROP))]), **changes}
    detail = refused(executor, message)
    assert (detail.code, detail.field) == (code, field), detail


def test_a_bad_link_name_is_refused_listing_the_links(executor: PlanExecutor) -> None:
    goal = pin.SE3(np.eye(3), np.array([0.3, 0.0, 0.4]))
    detail = refused(executor, request([goal], link_name="panda_gripper"))
    assert (detail.code, detail.field) == (ErrorCode.INVALID_REQUEST, "link_name")
    assert detail.allowed is not None and HAND in detail.allowed and "panda_link0" in detail.allowed
    assert detail.message.startswith("link_name = 'panda_gripper' is not a link of the robot")
    assert ik.UnknownLinkError.moveit_code == -18


def test_a_start_state_must_name_the_robots_joints_and_only_them(
    executor: PlanExecutor,
) -> None:
    goal = pin.SE3(np.eye(3), np.array([0.3, 0.0, 0.4]))
    names = [*(f"panda_joint{k}" for k in range(1, 8)), "elbow"]
    detail = refused(executor, request([goal], np.r_[READY, 0.0], names))
    assert (detail.code, detail.field) == (
        ErrorCode.INVALID_REQUEST,
        "start_state.joint_state.name[7]",
    )
    assert detail.allowed is not None and "panda_finger_joint1" in detail.allowed
    detail = refused(executor, request([goal], READY[:6], names[:6]))
    assert detail.field == "start_state.joint_state.name"
    assert "has no panda_joint7" in detail.message
    twice = request([goal], np.r_[READY, 0.0], [*names[:7], "panda_joint1"])
    assert refused(executor, twice).field == "start_state.joint_state.name[7]"
    names = [*names[:7], FINGERS[0]]
    conflict = request([goal], np.r_[READY, 0.03], names, fixed_joints={FINGERS[0]: 0.01})
    assert refused(executor, conflict).field == f"fixed_joints.{FINGERS[0]}"
    outside = READY.copy()
    outside[3] = 0.5
    detail = refused(executor, request([goal], outside))
    assert (detail.code, detail.field) == (
        ErrorCode.OUT_OF_LIMITS,
        "start_state.joint_state.position",
    )


# Over zenoh.


def test_a_request_over_zenoh_is_answered_as_the_executor_answers_it(
    client: PlanClient, executor: PlanExecutor, independent: Any
) -> None:
    goal = moved(hand_pose(independent, READY), (0.0, 0.0, -DROP))
    message = request([goal], id="drop")
    reply = client.cartesian_path(CartesianRequest.model_validate(message))
    assert (reply.status, reply.fraction, reply.error_code.val, reply.id) == (
        "complete",
        1.0,
        SUCCESS,
        "drop",
    )
    assert reply.worker != executor.worker_id
    local = answer(executor, message)
    np.testing.assert_allclose(positions(reply), positions(local), rtol=0.0, atol=1e-12)
    times = [p.time_from_start.seconds for p in reply.solution.joint_trajectory.points]
    assert np.all(np.diff(times) > 0.0)
    with pytest.raises(PlanError) as raised:
        client.cartesian_path({**message, "link_name": "nowhere"})
    assert (raised.value.code, raised.value.field) == (ErrorCode.INVALID_REQUEST, "link_name")
    assert raised.value.allowed is not None and HAND in raised.value.allowed
    schema = client.schema()
    assert schema["cartesian_request"] == cartesian_schemas()["cartesian_request"]
    assert schema["cartesian_caps"]["max_waypoints"] == MAX_WAYPOINTS


def test_a_planning_scene_gives_the_same_path_as_its_world_and_holds_its_objects(
    executor: PlanExecutor, independent: Any
) -> None:
    start = hand_pose(independent, READY)
    x = float(start.translation[0])
    world = box_world(float(start.translation[2]) - DROP / 2, x)
    (slab,) = world["obstacles"]
    scene = {
        "world": {
            "collision_objects": [
                {
                    "id": "slab",
                    "primitives": [{"type": 1, "dimensions": slab["size"]}],
                    "primitive_poses": [{"position": slab["position"]}],
                }
            ]
        }
    }
    down = [moved(start, (0.0, 0.0, -DROP))]
    native = answer(executor, request(down, world=world))
    moveit_scene = answer(executor, request(down, planning_scene=scene))
    assert moveit_scene.fraction == native.fraction and moveit_scene.status == "collision"
    assert np.array_equal(positions(moveit_scene), positions(native))
    assert "slab" in moveit_scene.reason
    held = {
        "link_name": "panda_hand",
        "object": {
            "id": "peg",
            "header": {"frame_id": "panda_hand"},
            "primitives": [{"type": 1, "dimensions": [0.02, 0.02, 0.1]}],
            "primitive_poses": [{"position": [0.0, 0.0, 0.16]}],
        },
        "touch_links": ["panda_leftfinger", "panda_rightfinger"],
    }
    holding = answer(
        executor, request(down, planning_scene={**scene, "robot_state": {
            "attached_collision_objects": [held]}})
    )  # fmt: skip
    assert "peg" in holding.reason
    assert holding.fraction < native.fraction  # the peg below the fingers meets the slab first
    refused_detail = refused(executor, request(down, planning_scene=scene, world=world))
    assert refused_detail.message.endswith("give planning_scene or world, not both")
