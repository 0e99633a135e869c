"""MoveIt's planning scenes and motion plan requests as armplan's worlds and plan requests.

Poses are checked against an independent composition (Rodrigues' formula in numpy), shapes
against coal's distances in the converted world, and every shipped MotionBenchMaker problem
is converted and built as a :class:`planners.World`.
"""

from __future__ import annotations

import math
import re
import tarfile
from pathlib import Path
from typing import Any

import numpy as np
import pytest

import planners
import robots
from armplan import moveit

ARCHIVE = Path(__file__).resolve().parent.parent / "benchmarks" / "mbm" / "problems.tar.bz2"
JOINTS = [f"panda_joint{i}" for i in range(1, 8)]
FINGERS = ["panda_finger_joint1", "panda_finger_joint2"]
FINGER_LIMITS = {f: (0.0, 0.04) for f in FINGERS}
LINKS = (*(f"panda_link{i}" for i in range(9)), "panda_hand", "panda_leftfinger",
         "panda_rightfinger", "panda_hand_tcp")  # fmt: skip
FACTS = moveit.RobotFacts(
    joints=tuple(JOINTS),
    lockable=tuple(FINGERS),
    limits=FINGER_LIMITS,
    links=LINKS,
    frames=("", "world", "panda_link0"),
)


def rotation(axis: tuple[float, float, float], angle: float) -> np.ndarray:
    """Rodrigues' formula: the rotation of ``angle`` [rad] about ``axis``."""
    k = np.asarray(axis, dtype=float) / np.linalg.norm(axis)
    cross = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    out: np.ndarray = np.eye(3) + math.sin(angle) * cross + (1 - math.cos(angle)) * cross @ cross
    return out


def quaternion(axis: tuple[float, float, float], angle: float) -> list[float]:
    """The same rotation as a quaternion, x, y, z, w."""
    k = np.asarray(axis, dtype=float) / np.linalg.norm(axis)
    return [*(math.sin(angle / 2) * k).tolist(), math.cos(angle / 2)]


def box_object(name: str, dims: list[float], **poses: Any) -> dict[str, Any]:
    primitive_pose = poses.pop(
        "primitive_pose", {"position": [0, 0, 0], "orientation": [0, 0, 0, 1]}
    )
    return {
        "id": name,
        "primitives": [{"type": "box", "dimensions": dims}],
        "primitive_poses": [primitive_pose],
        **poses,
    }


def scene(*objects: dict[str, Any]) -> dict[str, Any]:
    return {"name": "", "world": {"collision_objects": list(objects)}}


def mbm_request(**changes: Any) -> dict[str, Any]:
    """A request as MotionBenchMaker writes them: joints in another order, fingers at 0.065."""
    names = [*JOINTS[::-1], *FINGERS]
    positions = [0.1 * (7 - i) for i in range(7)] + [0.065, 0.065]
    request: dict[str, Any] = {
        "group_name": "panda_arm",
        "allowed_planning_time": 60,
        "start_state": {"joint_state": {"name": names, "position": positions}},
        "goal_constraints": [
            {
                "joint_constraints": [
                    {"joint_name": j, "position": -0.2 * (i + 1)}
                    for i, j in reversed(list(enumerate(JOINTS)))
                ]
            }
        ],
    }
    request.update(changes)
    return request


def test_a_box_pose_is_the_object_pose_composed_with_the_primitive_pose() -> None:
    r_object, t_object = rotation((1, 2, 3), 0.7), np.array([0.3, -0.2, 0.5])
    r_local, t_local = rotation((0, 0, 1), 0.4), np.array([0.1, 0.05, -0.02])
    size = np.array([0.2, 0.1, 0.05])
    obj = box_object(
        "Shelf",
        size.tolist(),
        pose={"position": t_object.tolist(), "orientation": quaternion((1, 2, 3), 0.7)},
        primitive_pose={"position": t_local.tolist(), "orientation": quaternion((0, 0, 1), 0.4)},
    )
    converted = moveit.scene_to_world(scene(obj))
    assert converted.ids == ("Shelf",)
    world = planners.World.from_dict(converted.world)
    signs = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)])
    r, t = r_object @ r_local, t_object + r_object @ t_local
    expected = t + (signs * size / 2) @ r.T
    box = world.distance_field.query.shapes[0]
    placement = world.distance_field.query.transforms[0]
    corners = placement.getTranslation() + (signs * box.halfSide) @ placement.getRotation().T
    np.testing.assert_allclose(corners, expected, atol=1e-12)
    outside = t + r @ np.array([size[0] / 2 + 0.1, 0.0, 0.0])
    assert world.clearance(outside).distance[0] == pytest.approx(0.1, abs=1e-9)


def test_a_cylinder_is_height_then_radius_along_its_local_z() -> None:
    obj = {
        "id": "Can",
        "primitives": [{"type": "cylinder", "dimensions": [0.3, 0.05]}],
        "primitive_poses": [{"position": [1.0, 0.0, 0.0], "orientation": [0, 0, 0, 1]}],
    }
    converted = moveit.scene_to_world(scene(obj), influence=0.2)
    (obstacle,) = converted.world["obstacles"]
    assert obstacle["radius"] == 0.05 and obstacle["length"] == 0.3
    assert obstacle["influence"] == 0.2
    world = planners.World.from_dict(converted.world)
    assert world.clearance(np.array([1.0, 0.15, 0.0])).distance[0] == pytest.approx(0.1, abs=1e-9)
    assert world.clearance(np.array([1.0, 0.0, 0.25])).distance[0] == pytest.approx(0.1, abs=1e-9)


def test_quaternions_are_read_and_written_x_y_z_w() -> None:
    quarter_turn_about_z = [0.0, 0.0, math.sin(math.pi / 4), math.cos(math.pi / 4)]
    obj = box_object(
        "Bar",
        [1.0, 0.1, 0.1],
        primitive_pose={"position": [0, 0, 0], "orientation": quarter_turn_about_z},
    )
    converted = moveit.scene_to_world(scene(obj))
    np.testing.assert_allclose(converted.world["obstacles"][0]["orientation"], quarter_turn_about_z)
    world = planners.World.from_dict(converted.world)
    assert world.clearance(np.array([0.0, 0.6, 0.0])).distance[0] == pytest.approx(0.1, abs=1e-9)
    assert world.clearance(np.array([0.6, 0.0, 0.0])).distance[0] == pytest.approx(0.55, abs=1e-9)


def test_a_sphere_is_its_radius_at_the_composed_position() -> None:
    obj = {
        "id": "Ball",
        "pose": {"position": [0.0, 0.0, 1.0], "orientation": quaternion((1, 0, 0), math.pi / 2)},
        "primitives": [{"type": "sphere", "dimensions": [0.1]}],
        "primitive_poses": [{"position": [0.0, 0.5, 0.0], "orientation": [0, 0, 0, 1]}],
    }
    converted = moveit.scene_to_world(scene(obj))
    (obstacle,) = converted.world["obstacles"]
    assert obstacle["type"] == "sphere" and obstacle["radius"] == 0.1
    np.testing.assert_allclose(obstacle["position"], [0.0, 0.0, 1.5], atol=1e-12)


def test_the_start_fixes_the_fingers_clipped_into_their_limits_with_a_warning() -> None:
    plan = moveit.request_to_plan(mbm_request(), FACTS)
    assert plan.fixed_joints == {"panda_finger_joint1": 0.04, "panda_finger_joint2": 0.04}
    assert plan.warnings == (
        "start_state.joint_state: panda_finger_joint1 = 0.065 is above its upper limit 0.04; "
        "clipped to 0.04",
        "start_state.joint_state: panda_finger_joint2 = 0.065 is above its upper limit 0.04; "
        "clipped to 0.04",
        "allowed_planning_time = 60 s is above armplan's cap; 30 s is used",
    )
    assert plan.start == pytest.approx([0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7])
    assert plan.goal == pytest.approx([-0.2, -0.4, -0.6, -0.8, -1.0, -1.2, -1.4])
    assert plan.group_name == "panda_arm" and plan.allowed_planning_time == 60.0
    assert plan.time_limit == 30.0 and plan.attempts == 1 and plan.planner is None


def test_a_finger_below_its_limit_is_clipped_up_and_one_within_is_kept() -> None:
    request = mbm_request()
    request["start_state"]["joint_state"]["position"][-2:] = [-0.01, 0.02]
    plan = moveit.request_to_plan(request, FACTS)
    assert plan.fixed_joints == {"panda_finger_joint1": 0.0, "panda_finger_joint2": 0.02}
    assert plan.warnings[0] == (
        "start_state.joint_state: panda_finger_joint1 = -0.01 is below its lower limit 0; "
        "clipped to 0"
    )
    assert not any("panda_finger_joint2" in w for w in plan.warnings)


def test_a_start_without_a_joint_of_the_robot_names_the_field_and_the_joints() -> None:
    request = mbm_request()
    state = request["start_state"]["joint_state"]
    at = state["name"].index("panda_joint3")
    del state["name"][at], state["position"][at]
    with pytest.raises(moveit.MissingJointError) as caught:
        moveit.request_to_plan(request, FACTS)
    assert str(caught.value) == (
        "start_state.joint_state.name has no panda_joint3; it must name every joint of the "
        "group: panda_joint1, panda_joint2, panda_joint3, panda_joint4, panda_joint5, "
        "panda_joint6, panda_joint7"
    )
    assert caught.value.field == "start_state.joint_state.name"
    assert caught.value.code is moveit.MoveItErrorCode.INVALID_ROBOT_STATE


def shipped_problems() -> list[tuple[str, str, str]]:
    """(scene folder, scene YAML, request YAML) of every problem of the archive."""
    member = re.compile(r"problems/(\w+)/(scene|request)(\d+)\.yaml")
    texts: dict[tuple[str, str, str], str] = {}
    with tarfile.open(ARCHIVE, "r:bz2") as tar:
        for info in tar.getmembers():
            match = member.fullmatch(info.name)
            handle = tar.extractfile(info) if match else None
            if match and handle is not None:
                texts[(match[1], match[2], match[3])] = handle.read().decode()
    return [
        (folder, text, texts[(folder, "request", number)])
        for (folder, kind, number), text in sorted(texts.items())
        if kind == "scene"
    ]


def test_every_shipped_problem_converts_into_a_world_and_a_plan_request() -> None:
    problems = shipped_problems()
    folders = sorted({p[0] for p in problems})
    assert folders == ["bookshelf_small_panda", "box_panda", "cage_panda", "table_pick_panda"]
    assert len(problems) == 400
    panda = robots.load("panda")
    for folder, scene_text, request_text in problems:
        loaded = moveit.load_problem(scene_text, request_text, panda, planner="rrtconnect")
        request = loaded.request
        assert set(request) == {
            "robot", "planner", "world", "start", "goal", "fixed_joints", "collision_model",
            "margin", "trajectory",
        }, folder  # fmt: skip
        assert request["robot"] == "panda" and request["planner"] == "rrtconnect"
        assert request["fixed_joints"] == {"panda_finger_joint1": 0.04, "panda_finger_joint2": 0.04}
        assert request["margin"] == 0.0 and request["trajectory"] is False
        assert len(request["start"]) == 7 and len(request["goal"]["configuration"]) == 7
        assert loaded.plan.group_name == "panda_arm"
        world = planners.World.from_dict(request["world"])
        assert len(world.solids) + len(world.spheres) == len(loaded.world.ids) > 0
