"""Locked joints fixed at given values, and the Panda's two collision models.

Real Pinocchio models of example-robot-data, real coal distances, and the service's executor
without a network (errors go through :func:`service.errors.error_detail`, as on the wire).
"""

from __future__ import annotations

import argparse
import json
from collections.abc import Callable
from pathlib import Path
from typing import Any, Final
from xml.etree import ElementTree

import coal
import numpy as np
import pinocchio as pin
import pytest
from numpy.typing import NDArray

import robots
from armplan.cli.main import build_parser
from armplan.cli.plan import fixed_joint, robot_options
from armplan.cli.plan_view import local_robot
from robots import erd
from service.errors import error_detail
from service.filtering import FilterEngine
from service.planning import VARIANT_CACHE_SIZE, PlanExecutor, parse_request
from service.protocol import ErrorCode, ErrorDetail, PlanRequest
from service.urdf_robots import UrdfAccess
from service.worlds import WorldStore

FloatArray = NDArray[np.float64]
Panda = Callable[..., robots.Robot]
"""The Panda of a collision model with its fingers at given values."""

FINGERS: Final = ("panda_finger_joint1", "panda_finger_joint2")
OPEN: Final = {FINGERS[0]: 0.04, FINGERS[1]: 0.04}
"""The Panda's fingers fully open (their upper limit) [m]."""
UNEVEN: Final = {FINGERS[0]: 0.04, FINGERS[1]: 0.015}
"""The Panda's fingers at different values, so that a joint given for the other shows [m]."""
READY: Final = np.array([0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785])
"""The Panda's ready configuration: inside its limits and clear of itself."""
CAN_RADIUS, CAN_LENGTH = 0.03, 0.02
"""A can between the fingers: a coal cylinder along the hand's approach axis [m]."""
MODELS: Final = ("capsules", "meshes")
PANDA_URDF: Final = {
    "capsules": erd.urdf_path("panda_description", "panda_collision.urdf"),
    "meshes": erd.urdf_path("panda_description", "panda.urdf"),
}
SLIDER_URDF: Final = """<robot name="slider">
  <link name="base"/>
  <joint name="turn" type="revolute">
    <parent link="base"/><child link="arm"/><axis xyz="0 0 1"/>
    <limit lower="-3" upper="3" effort="1" velocity="1"/>
  </joint>
  <link name="arm">
    <collision><origin xyz="0.5 0 0"/><geometry><box size="1 0.1 0.1"/></geometry></collision>
  </link>
  <joint name="slide" type="prismatic">
    <parent link="arm"/><child link="finger"/><origin xyz="1 0 0"/><axis xyz="0 1 0"/>
    <limit lower="0" upper="0.5" effort="1" velocity="1"/>
  </joint>
  <link name="finger">
    <collision><geometry><sphere radius="0.05"/></geometry></collision>
  </link>
  <joint name="tool_joint" type="fixed">
    <parent link="arm"/><child link="tool"/><origin xyz="1 0 0"/>
  </joint>
  <link name="tool"/>
</robot>
"""
"""A one-joint arm whose finger slides along y on a prismatic joint of limits [0, 0.5] m."""


@pytest.fixture(scope="module")
def slider(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The file of :data:`SLIDER_URDF`, in a folder of its own."""
    urdf = tmp_path_factory.mktemp("slider") / "slider.urdf"
    urdf.write_text(SLIDER_URDF)
    return urdf


@pytest.fixture(scope="module")
def executor(slider: Path) -> PlanExecutor:
    """An executor that allows URDF robots from the folder of :func:`slider`."""
    return PlanExecutor("test-fixed-joints", urdf=UrdfAccess.create([slider.parent]))


@pytest.fixture(scope="module")
def panda(executor: PlanExecutor) -> Panda:
    """The executor's Panda of a collision model with its fingers at given values."""

    def robot(model: str = "capsules", fixed: dict[str, float] | None = None) -> robots.Robot:
        return executor.robot("panda", model, fixed)

    return robot


def payload(**fields: Any) -> bytes:
    return json.dumps(fields).encode()


def panda_plan(**extra: Any) -> dict[str, Any]:
    """A short Panda CLF-CBF request in a world of one ball ahead of the arm."""
    return {
        "robot": "panda",
        "planner": "clfcbf",
        "start": [0.0, 0.0, 0.0, -1.5, 0.0, 1.5, 0.8],
        "goal": [0.4, 0.0, 0.5],
        "nb_steps": 40,
        "world": {
            "obstacles": [
                {"type": "sphere", "radius": 0.05, "position": [0.4, 0.3, 0.5], "influence": 0.1}
            ]
        },
        **extra,
    }


def refused(call: Any, *args: Any) -> ErrorDetail:
    """The error detail of what ``call(*args)`` raises."""
    with pytest.raises(Exception) as caught:
        call(*args)
    return error_detail(caught.value)


def urdf_joint(path: Path, name: str) -> tuple[FloatArray, FloatArray]:
    """A URDF joint's origin xyz and axis, read from the file."""
    joint = ElementTree.parse(path).getroot().find(f"joint[@name='{name}']")
    assert joint is not None
    origin, axis = joint.find("origin"), joint.find("axis")
    assert origin is not None and axis is not None
    return (
        np.array([float(v) for v in origin.get("xyz", "0 0 0").split()]),
        np.array([float(v) for v in axis.get("xyz", "0 0 0").split()]),
    )


def finger_bodies(robot: robots.Robot) -> dict[str, pin.SE3]:
    """The placements of the finger collision bodies in their (last arm) joint's frame."""
    return {
        str(g.name): g.placement
        for g in robot.collision_model.geometryObjects
        if "finger" in str(g.name)
    }


def can_scene(robot: robots.Robot, q: FloatArray) -> tuple[robots.BodyScene, robots.BodyDistances]:
    """A can centred on the tool point at ``q``, its axis along the hand's approach axis."""
    state = robot.kinematics(q)
    tcp = robot.data.oMf[robot.tool_frame_id]
    can = robots.ObstacleGeometry("can", coal.Cylinder(CAN_RADIUS, CAN_LENGTH), tcp.copy())
    scene = robots.BodyScene(robot, [can])
    return scene, scene.distances(state)


def can_world(robot: robots.Robot) -> dict[str, Any]:
    """The can of :func:`can_scene` at :data:`READY`, as a request's world."""
    robot.kinematics(READY)
    tcp = robot.data.oMf[robot.tool_frame_id]
    can = {
        "type": "cylinder",
        "radius": CAN_RADIUS,
        "length": CAN_LENGTH,
        "position": tcp.translation.tolist(),
        "orientation": pin.Quaternion(tcp.rotation).coeffs().tolist(),
        "influence": 0.05,
    }
    return {"obstacles": [can]}


@pytest.mark.parametrize("model", MODELS)
def test_fixed_fingers_move_their_bodies_along_the_urdf_axes(panda: Panda, model: str) -> None:
    closed, moved = panda(model), panda(model, UNEVEN)
    hand = moved.model.frames[moved.model.getFrameId("panda_hand")]
    assert hand.parentJoint == 7
    before, after = finger_bodies(closed), finger_bodies(moved)
    assert sorted(after) == sorted(before) and len(after) == (6 if model == "capsules" else 8)
    for joint, link in zip(FINGERS, ("panda_leftfinger", "panda_rightfinger"), strict=True):
        origin, axis = urdf_joint(PANDA_URDF[model], joint)
        # The finger link's frame sits at the joint's origin plus axis × value, in the hand.
        finger = moved.model.frames[moved.model.getFrameId(link)]
        relative = hand.placement.inverse() * finger.placement
        np.testing.assert_allclose(relative.translation, origin + axis * UNEVEN[joint], atol=1e-12)
        np.testing.assert_allclose(relative.rotation, np.eye(3), atol=1e-12)
        shift = hand.placement.rotation @ axis * UNEVEN[joint]
        for name in (n for n in after if n.startswith(link)):
            np.testing.assert_allclose(
                after[name].translation, before[name].translation + shift, atol=1e-12
            )
            np.testing.assert_allclose(after[name].rotation, before[name].rotation, atol=1e-12)
    # The fingers do not carry the tool point: the arm's kinematics are unchanged.
    np.testing.assert_allclose(moved.tool_position(READY), closed.tool_position(READY), atol=1e-12)
    assert dict(moved.fixed_joints) == UNEVEN
    assert moved.variant == robots.RobotVariant(model, tuple(UNEVEN.items()))


OPEN_CLEARANCE = {
    # capsules: finger cylinders of radius 0.015 centred 0.015 m beyond the joint;
    "capsules": 0.04 - CAN_RADIUS,
    # meshes: rubber-tip boxes centred 7.58 mm beyond it, 15.2 mm thick.
    "meshes": 0.04 + 7.58e-3 - 7.6e-3 - CAN_RADIUS,
}
"""The can's clearance from fingers open at 0.04 m, per collision model [m]."""


@pytest.mark.parametrize(
    ("model", "open_clearance"), [(m, OPEN_CLEARANCE[m]) for m in MODELS], ids=MODELS
)
def test_a_can_between_open_fingers_is_clear_and_closed_fingers_cut_it(
    panda: Panda, model: str, open_clearance: float
) -> None:
    for fixed, clear in ((OPEN, True), (None, False)):
        robot = panda(model, fixed)
        scene, distances = can_scene(robot, READY)
        nearest = int(np.argmin(distances.distance))
        assert "finger" in scene.pair_name(nearest)
        if clear:
            assert distances.minimum == pytest.approx(open_clearance, abs=1e-6)
            assert distances.minimum > 0.0
        else:
            assert distances.minimum < 0.0


def test_the_defaults_are_unchanged(executor: PlanExecutor) -> None:
    share = erd.share_dir()
    full, collision, visual = pin.buildModelsFromUrdf(
        str(PANDA_URDF["meshes"]), package_dirs=[str(share)]
    )
    ids = [full.getJointId(j) for j in FINGERS]
    _, (reduced, _) = pin.buildReducedModel(full, [collision, visual], ids, pin.neutral(full))
    default = executor.robot("panda")
    assert [g.name for g in default.collision_model.geometryObjects] == [
        g.name for g in reduced.geometryObjects
    ]
    for mine, theirs in zip(
        default.collision_model.geometryObjects, reduced.geometryObjects, strict=True
    ):
        np.testing.assert_array_equal(mine.placement.homogeneous, theirs.placement.homogeneous)
    assert default.collision_model_name == "meshes"
    assert default.description == (
        "Franka Panda, 7 arm joints (fingers fixed), convex hulls of its collision meshes, "
        "box fingers"
    )
    assert robots.REGISTRY["panda"].collision_model == "meshes"
    assert executor.robot("panda", "meshes", {}) is default
    assert executor.robot("panda", None, {FINGERS[0]: 0.0, FINGERS[1]: 0.0}) is default
    request = parse_request(payload(**panda_plan()))
    assert executor.robot_of(request) is default
    assert executor.problem(request).robot is default


def test_variants_are_kept_in_a_small_lru_cache(executor: PlanExecutor) -> None:
    opened = executor.robot("panda", fixed_joints=OPEN)
    assert opened is not executor.robot("panda")
    assert executor.robot("panda", "meshes", dict(OPEN)) is opened
    request = parse_request(payload(**panda_plan(fixed_joints=OPEN)))
    assert executor.problem(request).robot is opened
    # One more variant than the cache keeps, each used once: the first is dropped.
    variants = [("meshes", OPEN), ("meshes", UNEVEN), ("capsules", {}), ("capsules", UNEVEN)]
    variants.append(("capsules", OPEN))
    assert len(variants) == VARIANT_CACHE_SIZE + 1
    used = [executor.robot("panda", model, fixed) for model, fixed in variants]
    assert len({id(r) for r in used}) == len(variants)
    assert all(
        executor.robot("panda", m, f) is r for (m, f), r in zip(variants[1:], used[1:], strict=True)
    )
    reloaded = executor.robot("panda", fixed_joints=OPEN)
    assert reloaded is not used[0] and reloaded.variant == used[0].variant


def test_the_robot_lists_its_lockable_joints_and_collision_models(
    executor: PlanExecutor, panda: Panda
) -> None:
    robot = panda("capsules", {FINGERS[1]: 0.015})
    assert robot.lockable_joints == FINGERS
    assert dict(robot.fixed_joints) == {FINGERS[0]: 0.0, FINGERS[1]: 0.015}
    with pytest.raises(TypeError):
        robot.fixed_joints[FINGERS[0]] = 0.01  # type: ignore[index]
    info = robot.info()
    assert (info.collision_model, info.collision_models) == ("capsules", ("capsules", "meshes"))
    assert info.lockable_joints == (
        robots.LockedJoint(FINGERS[0], 0.0, 0.04, 0.0, 0.0),
        robots.LockedJoint(FINGERS[1], 0.0, 0.04, 0.0, 0.015),
    )
    listed = {r.name: r for r in executor.robots_reply.robots}
    assert listed["panda"].collision_models == ["capsules", "meshes"]
    assert [(j.name, j.lower, j.upper, j.value) for j in listed["panda"].lockable_joints] == [
        (FINGERS[0], 0.0, 0.04, 0.0),
        (FINGERS[1], 0.0, 0.04, 0.0),
    ]
    assert (listed["ur5"].collision_model, listed["ur5"].lockable_joints) == ("meshes", [])
    meshes = panda("meshes", UNEVEN)
    assert meshes.description.endswith("convex hulls of its collision meshes, box fingers")
    assert meshes.collision_model_name == "meshes" and meshes.urdf == PANDA_URDF["meshes"]
    assert meshes.info().lockable_joints[1].value == 0.015


@pytest.mark.parametrize(
    ("options", "error", "message"),
    [
        (
            {"fixed_joints": {FINGERS[0]: 0.05}},
            robots.FixedJointLimitError,
            "fixed_joints: joint 'panda_finger_joint1' = 0.05 is outside its limits [0, 0.04]",
        ),
        (
            {"fixed_joints": {FINGERS[1]: -0.01}},
            robots.FixedJointLimitError,
            "fixed_joints: joint 'panda_finger_joint2' = -0.01 is outside its limits [0, 0.04]",
        ),
        (
            {"fixed_joints": {"panda_joint1": 0.0}},
            robots.UnknownFixedJointError,
            "fixed_joints: 'panda_joint1' is not a locked joint of robot 'panda'; the lockable "
            "joints are: panda_finger_joint1, panda_finger_joint2",
        ),
        (
            {"collision_model": "mesh"},
            robots.UnknownCollisionModelError,
            "collision_model = 'mesh' is not a collision model of robot 'panda'; choose one "
            "of: capsules, meshes",
        ),
    ],
)
def test_bad_options_name_the_field_and_what_is_allowed(
    executor: PlanExecutor, options: dict[str, Any], error: type[Exception], message: str
) -> None:
    with pytest.raises(error) as caught:
        robots.load("panda", **options)
    assert str(caught.value) == message
    detail = refused(executor.plan, payload(**panda_plan(**options)))
    assert (detail.code, detail.message) == (ErrorCode.INVALID_REQUEST, message)
    field = next(iter(options))
    assert detail.field == field
    if error is robots.UnknownFixedJointError:
        assert detail.allowed == list(FINGERS)
    elif error is robots.UnknownCollisionModelError:
        assert detail.allowed == list(MODELS)
    else:
        assert detail.allowed is None


def test_options_of_robots_with_one_model_and_no_locked_joints(executor: PlanExecutor) -> None:
    detail = refused(executor.plan, payload(**panda_plan(robot="ur5", collision_model="capsules")))
    assert detail.message == (
        "collision_model = 'capsules' is not a collision model of robot 'ur5'; choose one of: "
        "meshes"
    )
    assert (detail.field, detail.allowed) == ("collision_model", ["meshes"])
    point = {"robot": "point", "planner": "potential", "start": [-7.5, 1.5], "goal": [8.25, 0.0]}
    detail = refused(executor.plan, payload(**point, fixed_joints={"joint_x": 0.0}))
    assert detail.message == (
        "fixed_joints: 'joint_x' is not a locked joint of robot 'point'; robot 'point' has no "
        "lockable joints"
    )
    assert (detail.code, detail.field, detail.allowed) == (
        ErrorCode.INVALID_REQUEST,
        "fixed_joints",
        None,
    )
    plain = executor.plan(payload(**point))
    same = executor.plan(payload(**point, collision_model="point", fixed_joints={}))
    assert same.path == plain.path and same.status == plain.status
    detail = refused(executor.plan, payload(**panda_plan(fixed_joints={FINGERS[0]: "open"})))
    assert (detail.code, detail.field) == (ErrorCode.INVALID_REQUEST, "fixed_joints." + FINGERS[0])
    nan = panda_plan()
    text = json.dumps(nan)[:-1] + ', "fixed_joints": {"panda_finger_joint1": NaN}}'
    detail = refused(executor.plan, text.encode())
    assert (detail.code, detail.field) == (ErrorCode.NON_FINITE, "fixed_joints." + FINGERS[0])


def test_the_meshes_model_plans_a_short_clfcbf_request(executor: PlanExecutor) -> None:
    request = panda_plan(collision_model="meshes")
    reply = executor.plan(payload(**request))
    assert reply.goal_reached, reply.reason
    robot = executor.robot("panda", "meshes")
    problem = executor.problem(parse_request(payload(**request)))
    assert problem.robot is robot
    hulls = robot.convex_geometries()
    assert sum(isinstance(g, coal.ConvexBase) for g in hulls) == 9  # links 0-7 and the hand
    assert sum(isinstance(g, coal.Box) for g in hulls) == 8  # four boxes per finger
    clearance = [
        problem.protection.barrier(robot.kinematics(q)).minimum for q in reply.array("path")
    ]
    assert reply.min_clearance == pytest.approx(min(clearance), abs=1e-9)
    capsules = executor.plan(payload(**panda_plan(collision_model="capsules")))
    assert capsules.min_clearance != pytest.approx(reply.min_clearance, abs=1e-4)


def test_an_ik_request_with_open_fingers_clears_a_can_closed_ones_cut(
    executor: PlanExecutor,
) -> None:
    robot = executor.robot("panda", fixed_joints=OPEN)
    world = can_world(robot)
    ik: dict[str, Any] = {
        "robot": "panda",
        "goal": {"configuration": READY.tolist()},
        "world": world,
        "margin": 0.0,
        "self_collision": False,
        "attempts": 1,
    }
    found = executor.ik(payload(**ik, fixed_joints=OPEN))
    assert found.found and found.status == "solved", found.reason
    assert found.min_clearance == pytest.approx(OPEN_CLEARANCE["meshes"], abs=1e-6)
    closed = executor.ik(payload(**ik))
    assert not closed.found
    detail = refused(executor.ik, payload(**ik, fixed_joints={FINGERS[0]: 0.5}))
    assert detail.message == (
        "fixed_joints: joint 'panda_finger_joint1' = 0.5 is outside its limits [0, 0.04]"
    )


def test_a_filter_query_keeps_open_fingers_clear_of_a_can(panda: Panda) -> None:
    engine = FilterEngine("test-filter", WorldStore.create())
    robot = panda("capsules", OPEN)
    world = can_world(robot)
    query = {
        "robot": "panda",
        "world": world,
        "q": READY.tolist(),
        "qdot_ref": [0.0] * 7,
        "margin": 0.0,
        "self_collision": False,
    }
    opened = engine.answer(payload(**query, fixed_joints=OPEN))
    assert opened.status == "ok"
    assert opened.h_min == pytest.approx(OPEN_CLEARANCE["meshes"], abs=1e-6)
    closed = engine.answer(payload(**query))
    assert closed.h_min is not None and closed.h_min < 0.0 and "finger" in closed.closest
    detail = refused(engine.answer, payload(**query, collision_model="spheres"))
    assert (detail.field, detail.allowed) == ("collision_model", list(MODELS))


def test_a_sweep_takes_the_options_of_its_planar_robots(executor: PlanExecutor) -> None:
    sweep: dict[str, Any] = {
        "robot": "two_link",
        "repulsive_weight": [0.005],
        "epsilon": [0.5],
        "planner": ["clfcbf"],
        "nb_steps": 20,
        "starts": [0],
        "goals": [0],
    }
    plain = executor.sweep(payload(**sweep))
    same = executor.sweep(payload(**sweep, collision_model="meshes", fixed_joints={}))
    assert [c.model_dump() for c in same.cells] == [c.model_dump() for c in plain.cells]
    detail = refused(executor.sweep, payload(**sweep, fixed_joints={"joint2": 0.0}))
    assert detail.message == (
        "fixed_joints: 'joint2' is not a locked joint of robot 'two_link'; robot 'two_link' "
        "has no lockable joints"
    )
    detail = refused(executor.sweep, payload(**sweep, collision_model="capsules"))
    assert (detail.code, detail.field, detail.allowed) == (
        ErrorCode.INVALID_REQUEST,
        "collision_model",
        ["meshes"],
    )


def test_a_urdf_robot_fixes_its_locked_joints(executor: PlanExecutor, slider: Path) -> None:
    spec = {"urdf": str(slider), "tool_frame": "tool", "locked_joints": ["slide"]}
    request = {
        "robot": spec,
        "planner": "potential",
        "start": [0.0],
        "goal": {"configuration": [0.5]},
        "world": {"spheres": []},
        "nb_steps": 50,
    }
    reply = executor.plan(payload(**request, fixed_joints={"slide": 0.3}))
    assert reply.robot == "urdf:slider" and reply.status.value == "converged", reply.reason
    moved = executor.robot_of(
        PlanRequest.model_validate({**request, "fixed_joints": {"slide": 0.3}})
    )
    neutral = executor.robot_of(PlanRequest.model_validate(request))
    assert moved is not neutral and moved.nq == neutral.nq == 1
    assert dict(moved.fixed_joints) == {"slide": 0.3} and dict(neutral.fixed_joints) == {
        "slide": 0.0
    }
    shift = moved.collision_model.geometryObjects[1].placement.translation - (
        neutral.collision_model.geometryObjects[1].placement.translation
    )
    np.testing.assert_allclose(shift, [0.0, 0.3, 0.0], atol=1e-12)
    detail = refused(executor.plan, payload(**request, fixed_joints={"slide": 2.0}))
    assert detail.message == "fixed_joints: joint 'slide' = 2 is outside its limits [0, 0.5]"
    assert (detail.code, detail.field) == (ErrorCode.INVALID_REQUEST, "fixed_joints")
    detail = refused(executor.plan, payload(**request, fixed_joints={"turn": 0.0}))
    assert detail.message == (
        "fixed_joints: 'turn' is not a locked joint of robot 'urdf:slider'; the lockable joints "
        "are: slide"
    )
    detail = refused(executor.plan, payload(**request, collision_model="meshes"))
    assert (detail.field, detail.allowed) == ("collision_model", [robots.URDF_COLLISION_MODEL])
    unknown = {**request, "robot": {**spec, "locked_joints": ["wrist"]}}
    detail = refused(executor.plan, payload(**unknown))
    assert (detail.code, detail.field) == (ErrorCode.INVALID_REQUEST, "robot.locked_joints")


def test_the_command_line_sets_the_options(slider: Path) -> None:
    args = build_parser().parse_args(
        [
            "plan",
            "--request",
            "r.json",
            "--collision-model",
            "meshes",
            "--fixed-joint",
            "panda_finger_joint1=0.04",
            "--fixed-joint",
            "panda_finger_joint2=0.03",
        ]
    )
    assert robot_options(args) == {
        "collision_model": "meshes",
        "fixed_joints": {FINGERS[0]: 0.04, FINGERS[1]: 0.03},
    }
    assert robot_options(build_parser().parse_args(["sweep", "--request", "r.json"])) == {}
    assert fixed_joint(" slide = 0.3") == ("slide", 0.3)
    for bad in ("slide", "slide=open", "=0.1", "slide=nan"):
        with pytest.raises(argparse.ArgumentTypeError, match="write NAME=VALUE"):
            fixed_joint(bad)
    robot = {"urdf": str(slider), "tool_frame": "tool", "locked_joints": ["slide"]}
    plan = {"robot": robot, "planner": "potential", "start": [0.0], "goal": {"configuration": [1]}}
    shown = local_robot(parse_request(payload(**plan, fixed_joints={"slide": 0.3})))
    assert shown.variant == robots.RobotVariant(robots.URDF_COLLISION_MODEL, (("slide", 0.3),))
    with pytest.raises(robots.UnknownCollisionModelError, match="choose one of: urdf"):
        local_robot(parse_request(payload(**plan, collision_model="meshes")))
