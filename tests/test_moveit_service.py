"""The ``moveit/plan`` key and ``armplan plan --scene``: MoveIt's messages in, its response out.

A real service on a loopback router (multicast scouting off). MotionBenchMaker problems go
through the key and the command as they are; each answer is checked independently (its own
Pinocchio and coal models, every pair the scene's matrix does not allow, every 0.005 rad)
and against the native request of the same problem. Every MoveIt error code the key answers
is produced by a real case; a scene diff updates a shared world that the next plan sees; an
allowed pair is left unchecked.
"""

from __future__ import annotations

import copy
import subprocess
from pathlib import Path
from typing import Any, Final

import numpy as np
import pinocchio as pin
import pytest
import test_attached_objects as held_bar
import yaml
from benchmark_modules import load
from zenoh_fixtures import RunningProcess, plan_command

import robots
from armplan import moveit
from armplan.moveit import MoveItErrorCode as Code
from clients import PlanClient, PlanError
from service.protocol import ErrorCode

MBM = load("mbm")
MM = load("moveit_mbm")
JOINTS: Final = tuple(f"panda_joint{i}" for i in range(1, 8))
FINGERS: Final = ("panda_finger_joint1", "panda_finger_joint2")
READY: Final = [0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785]
GOAL: Final = [0.4, -0.5, 0.3, -2.1, 0.2, 1.8, 0.9]
HAND_PARTS: Final = ("hand", "finger")


@pytest.fixture(scope="module")
def panda() -> robots.Robot:
    return robots.load("panda")


@pytest.fixture(scope="module")
def problems() -> tuple[Any, ...]:
    """The first two problems of each shipped scene."""
    return tuple(MBM.read_problems(per_scene=2))


def frame_at(robot: robots.Robot, q: list[float], frame: str) -> pin.SE3:
    data = robot.model.createData()
    pin.framesForwardKinematics(robot.model, data, np.asarray(q, dtype=float))
    return pin.SE3(data.oMf[robot.model.getFrameId(frame)])


def request(goal: list[float] = GOAL, **fields: Any) -> dict[str, Any]:
    out: dict[str, Any] = {
        "group_name": "panda_arm",
        "start_state": {
            "joint_state": {"name": [*JOINTS, *FINGERS], "position": [*READY, 0.04, 0.04]}
        },
        "goal_constraints": [
            {
                "joint_constraints": [
                    {"joint_name": j, "position": v} for j, v in zip(JOINTS, goal, strict=True)
                ]
            }
        ],
        "allowed_planning_time": 5.0,
    }
    out.update(fields)
    return out


def box(name: str, size: list[float], position: list[float], **extra: Any) -> dict[str, Any]:
    return {
        "id": name,
        "primitives": [{"type": 1, "dimensions": size}],
        "primitive_poses": [{"position": position, "orientation": [0, 0, 0, 1]}],
        **extra,
    }


def scene(*objects: dict[str, Any], **fields: Any) -> dict[str, Any]:
    return {"world": {"collision_objects": list(objects)}, **fields}


def answer_code(reply: Any) -> Code:
    return Code(reply.motion_plan_response.error_code.val)


def test_motionbenchmaker_problems_through_the_key_are_checked_answers(
    client: PlanClient, panda: robots.Robot, problems: tuple[Any, ...]
) -> None:
    answers = []
    for item in problems:
        scene_message = moveit.parse_yaml(item.scene_yaml, "planning scene")
        request_message = moveit.parse_yaml(item.request_yaml, "motion plan request")
        problem = moveit.convert(scene_message, request_message, panda)
        reply = client.moveit_plan(scene_message, request_message)
        native = MM.native_trajectory(client, problem, reply)
        check = MM.allowed_checker(problem)
        answers.append(MM.judge(reply, problem, check, native, None, item.scene, item.number))
    assert [a for a in answers if not a.ok] == []
    assert sum(a.code == MM.SUCCESS for a in answers) >= 6  # most of them are valid problems


def test_the_command_reads_the_yaml_files_and_writes_the_response_the_key_gives(
    router: RunningProcess, service: RunningProcess, client: PlanClient,
    problems: tuple[Any, ...], tmp_path: Path,
) -> None:  # fmt: skip
    item = problems[0]
    scene_file, request_file = tmp_path / "scene.yaml", tmp_path / "request.yaml"
    scene_file.write_text(item.scene_yaml)
    request_file.write_text(item.request_yaml)
    out = tmp_path / "response.yaml"
    done = subprocess.run(
        plan_command("--connect", router.listening, "--scene", str(scene_file),
                     "--request", str(request_file), "--out", str(out)),
        capture_output=True, text=True, timeout=120, check=False,
    )  # fmt: skip
    assert done.returncode == 0, done.stderr
    assert done.stdout.startswith("SUCCESS (error_code 1): group panda_arm, ")
    written = yaml.safe_load(out.read_text())
    reply = client.moveit_plan(
        moveit.parse_yaml(item.scene_yaml, "s"), moveit.parse_yaml(item.request_yaml, "r")
    )
    expected = reply.motion_plan_response.model_dump(mode="json")
    written["planning_time"] = expected["planning_time"]
    assert written == expected
    assert "  - positions: [" in out.read_text()  # lists of numbers on one line, as robowflex


def test_a_start_in_collision_and_a_goal_in_collision_have_their_codes(
    client: PlanClient, panda: robots.Robot
) -> None:
    hand = frame_at(panda, READY, "panda_hand").translation.tolist()
    reply = client.moveit_plan(scene(box("block", [0.1, 0.1, 0.1], hand)), request())
    assert answer_code(reply) is Code.START_STATE_IN_COLLISION
    assert reply.armplan.reason.startswith("start is in collision: panda_hand")
    assert reply.motion_plan_response.trajectory.joint_trajectory.points == []
    at_goal = frame_at(panda, GOAL, "panda_hand").translation.tolist()
    reply = client.moveit_plan(scene(box("block", [0.1, 0.1, 0.1], at_goal)), request())
    assert answer_code(reply) is Code.GOAL_IN_COLLISION
    assert reply.armplan.error_name == "GOAL_IN_COLLISION"


def test_a_plan_out_of_time_is_timed_out(client: PlanClient) -> None:
    wall = box("wall", [0.05, 1.0, 0.6], [0.45, 0.0, 0.5])
    reply = client.moveit_plan(scene(wall), request(allowed_planning_time=1e-3))
    assert answer_code(reply) is Code.TIMED_OUT
    assert reply.armplan.status == "timed_out"
    assert reply.motion_plan_response.trajectory.joint_trajectory.points == []


def test_a_pose_goal_out_of_reach_has_no_ik_solution(client: PlanClient) -> None:
    far = {
        "position_constraints": [
            {
                "link_name": "panda_hand_tcp",
                "constraint_region": {
                    "primitives": [{"type": 2, "dimensions": [0.01]}],
                    "primitive_poses": [{"position": [2.5, 0.0, 0.5]}],
                },
            }
        ]
    }
    reply = client.moveit_plan(scene(), request(goal_constraints=[far], allowed_planning_time=3.0))
    assert answer_code(reply) is Code.NO_IK_SOLUTION
    assert reply.armplan.status == "unreachable"


def test_a_reachable_goal_region_is_planned_into_and_held(
    client: PlanClient, panda: robots.Robot
) -> None:
    target = frame_at(panda, GOAL, "panda_hand_tcp")
    goal: dict[str, Any] = {
        "position_constraints": [
            {
                "link_name": "panda_hand_tcp",
                "constraint_region": {
                    "primitives": [{"type": 2, "dimensions": [0.02]}],
                    "primitive_poses": [{"position": target.translation.tolist()}],
                },
            }
        ]
    }
    unreachable = copy.deepcopy(goal)
    region = unreachable["position_constraints"][0]["constraint_region"]
    region["primitive_poses"][0]["position"] = [2.5, 0.0, 0.5]
    reply = client.moveit_plan(scene(), request(goal_constraints=[unreachable, goal]))
    assert answer_code(reply) is Code.SUCCESS
    assert reply.armplan.goal_index == 1 and reply.armplan.goal_constraints == "goal_constraints[1]"
    last = reply.motion_plan_response.trajectory.joint_trajectory.points[-1].positions
    reached = frame_at(panda, last, "panda_hand_tcp").translation
    assert float(np.linalg.norm(reached - target.translation)) <= 0.02


@pytest.mark.parametrize(
    ("change", "code"),
    [
        ({"group_name": "arm"}, Code.INVALID_GROUP_NAME),
        ({"goal_constraints": [{"visibility_constraints": [{"target_radius": 0.1}]}]},
         Code.INVALID_GOAL_CONSTRAINTS),
        ({"start_state": {"joint_state": {"name": list(JOINTS[:6]), "position": READY[:6]}}},
         Code.INVALID_ROBOT_STATE),
        ({"goal_constraints": [{"orientation_constraints": [
            {"link_name": "gripper", "orientation": [0, 0, 0, 1],
             "absolute_x_axis_tolerance": 0.1, "absolute_y_axis_tolerance": 0.1,
             "absolute_z_axis_tolerance": 0.1}]}]}, Code.INVALID_LINK_NAME),
    ],
)  # fmt: skip
def test_requests_moveit_refuses_have_its_codes(
    client: PlanClient, change: dict[str, Any], code: Code
) -> None:
    reply = client.moveit_plan(scene(), request(**change))
    assert answer_code(reply) is code
    assert reply.armplan.status == "invalid" and reply.armplan.error_name == code.name


def test_scenes_moveit_refuses_have_its_codes(client: PlanClient) -> None:
    absent = scene({"id": "ghost", "operation": 1})
    reply = client.moveit_plan(absent, request())
    assert answer_code(reply) is Code.INVALID_OBJECT_NAME
    assert reply.armplan.reason == (
        "planning_scene.world.collision_objects[0].id = 'ghost' is not an object of the scene; "
        "it holds: none"
    )
    elsewhere = scene(box("cam", [0.1, 0.1, 0.1], [1, 0, 0], header={"frame_id": "camera"}))
    assert answer_code(client.moveit_plan(elsewhere, request())) is Code.FRAME_TRANSFORM_FAILURE


def test_a_malformed_message_is_an_error_reply_naming_the_field(client: PlanClient) -> None:
    with pytest.raises(PlanError) as caught:
        client.moveit_plan(scene(box("flat", [0.1, 0.1], [1, 0, 0])), request())
    assert caught.value.code is ErrorCode.INVALID_REQUEST
    assert (
        caught.value.field == "planning_scene.world.collision_objects[0].primitives[0].dimensions"
    )
    assert caught.value.detail.message == (
        "planning_scene.world.collision_objects[0].primitives[0].dimensions must have 3 "
        "numbers, got 2"
    )
    with pytest.raises(PlanError) as caught:
        client.moveit_plan(scene(), {**request(), "start_state": "ready"})
    assert caught.value.field == "motion_plan_request.start_state"


def test_an_allowed_pair_is_left_unchecked(client: PlanClient, panda: robots.Robot) -> None:
    hand = frame_at(panda, READY, "panda_hand").translation.tolist()
    block = box("block", [0.1, 0.1, 0.1], hand)
    refused = client.moveit_plan(scene(block), request())
    assert answer_code(refused) is Code.START_STATE_IN_COLLISION
    matrix = {"default_entry_names": ["block"], "default_entry_values": [True]}
    allowed = client.moveit_plan(scene(block, allowed_collision_matrix=matrix), request())
    assert answer_code(allowed) is Code.SUCCESS


def test_a_scene_diff_updates_the_shared_world_the_next_plan_sees(client: PlanClient) -> None:
    name = "moveit-diff"
    added = scene(box("crate", [0.2, 0.2, 0.2], [0.6, 0.4, 0.1]), name=name, is_diff=True)
    first = client.moveit_plan(added, request())
    assert answer_code(first) is Code.SUCCESS
    assert first.armplan.world_version is not None
    version = first.armplan.world_version["version"]
    moved = scene({"id": "crate", "operation": 3, "pose": {"position": [0.0, -0.8, 0.0]}},
                  name=name, is_diff=True)  # fmt: skip
    second = client.moveit_plan(moved, request())
    assert second.armplan.world_version is not None
    assert second.armplan.world_version["version"] == version + 1
    (copy_held,) = [c for c in client.world_copies(name)]
    (crate,) = copy_held.world.obstacles
    assert crate.name == "crate"
    assert crate.position is not None
    # The crate's one shape gave the object its pose, which the MOVE replaced (as MoveIt).
    np.testing.assert_allclose(np.array(crate.position), [0.0, -0.8, 0.0], atol=1e-12)
    native = client.plan(
        {"robot": "panda", "planner": "rrtconnect", "world": name, "start": READY,
         "goal": {"configuration": GOAL}, "margin": 0.0}
    )  # fmt: skip
    assert native.world_version is not None and native.world_version.version == version + 1


def lowest_hand_height(q: list[float]) -> float:
    """The lowest point of the hand and fingers at ``q`` [m], by the independent check."""
    floor = {"type": "box", "size": [10, 10, 0.1], "position": [0, 0, -1.05]}
    check = MM.clearance.ClearanceChecker(
        MM.clearance.panda_files("meshes", 0.04),
        obstacles=MM.clearance.world_obstacles({"spheres": [], "obstacles": [floor]}, ["floor"]),
    )
    pairs = check.pairs[check.n_self :]
    rows = [
        k
        for k, (a, _) in enumerate(pairs)
        if "hand" in check.names[a] or "finger" in check.names[a]
    ]
    return float(check.distances(np.asarray(q))[check.n_self :][rows].min()) - 1.0


def test_a_failed_local_plan_without_fallback_is_planning_failed(client: PlanClient) -> None:
    sheet = box("sheet", [0.001, 0.3, 0.3], [0.249, 0.12, 0.487])
    sheet["primitive_poses"][0]["orientation"] = [0, 0, 0.7071068, 0.7071068]
    along = [0.9, *READY[1:]]
    reply = client.moveit_plan(
        scene(sheet), request(along, planner_id="clfcbf"), options={"fallback": "none"}
    )
    assert answer_code(reply) is Code.PLANNING_FAILED
    assert reply.armplan.status in ("collision", "stalled")


def test_a_local_plan_not_certified_between_its_points_is_an_invalid_motion_plan(
    client: PlanClient,
) -> None:
    top = lowest_hand_height(READY) - 5e-7  # the start clear by half a micrometre
    ledge = box("ledge", [0.3, 0.3, 0.1], [0.307, 0.0, top - 0.05])
    lifted = [0.0, -0.9, 0.0, -2.2, 0.0, 1.571, 0.785]
    reply = client.moveit_plan(
        scene(ledge), request(lifted, planner_id="clfcbf"), options={"fallback": "none"}
    )
    assert answer_code(reply) is Code.INVALID_MOTION_PLAN
    assert reply.armplan.status == "converged"
    assert "is not certified clear" in reply.armplan.reason


def test_the_schema_key_holds_the_moveit_messages(client: PlanClient) -> None:
    schema = client.schema()
    assert schema["moveit_error_codes"]["INVALID_GOAL_CONSTRAINTS"] == -16
    assert "motion_plan_request" in schema["moveit_plan_request"]["properties"]
    assert "goal_constraints" in schema["motion_plan_request"]["properties"]


def swing_scene(held: bool) -> dict[str, Any]:
    """The post of ``test_attached_objects``, and the bar held below the hand if ``held``."""
    post = box("post", list(held_bar.POST_SIZE), list(held_bar.POST_CENTER))
    out = scene(post)
    if held:
        bar = box("bar", list(held_bar.BAR_SIZE), [0.0, 0.0, held_bar.BAR_OFFSET],
                  header={"frame_id": "panda_hand"})  # fmt: skip
        out["robot_state"] = {
            "attached_collision_objects": [
                {"link_name": "panda_hand", "object": bar, "touch_links": held_bar.FINGERS}
            ]
        }
    return out


def trajectory_of(reply: Any) -> list[list[float]]:
    return [p.positions for p in reply.motion_plan_response.trajectory.joint_trajectory.points]


def test_a_held_object_is_kept_clear_of_the_world_and_the_arm(client: PlanClient) -> None:
    swing = request(held_bar.GOAL, planner_id="RRTConnect")
    swing["start_state"]["joint_state"]["position"][:7] = held_bar.START
    reply = client.moveit_plan(swing_scene(held=True), swing)
    assert answer_code(reply) is Code.SUCCESS, reply.armplan.reason
    clear = held_bar.post_check().along(trajectory_of(reply))
    assert min(clear.values()) >= -held_bar.TOLERANCE, clear
    without = client.moveit_plan(swing_scene(held=False), swing)
    assert answer_code(without) is Code.SUCCESS
    through = held_bar.post_check().along(trajectory_of(without))
    assert through["arm/world"] >= -held_bar.TOLERANCE
    assert through["bar/world"] < -0.01  # the same request would drive the bar into the post
