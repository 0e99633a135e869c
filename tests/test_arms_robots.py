"""Spatial arms from example-robot-data: loading, listing, whole-body distance gradients."""

from __future__ import annotations

from importlib import import_module
from typing import Any

import coal
import numpy as np
import pinocchio as pin
import pytest

import robots
from robots import BodyScene, Enclosure, ObstacleGeometry, erd

PANDA = robots.load("panda")
UR5 = robots.load("ur5")


def scene_for(robot: robots.Robot) -> BodyScene:
    rot = pin.rpy.rpyToMatrix(0.3, -0.2, 0.5)
    return BodyScene(
        robot,
        [
            ObstacleGeometry(
                "box", coal.Box(0.3, 0.2, 0.4), pin.SE3(rot, np.array([0.4, 0.1, 0.5]))
            ),
            ObstacleGeometry(
                "capsule", coal.Capsule(0.06, 0.5), pin.SE3(rot.T, np.array([0.2, -0.3, 0.3]))
            ),
            ObstacleGeometry(
                "cylinder", coal.Cylinder(0.1, 0.4), pin.SE3(rot, np.array([-0.3, 0.3, 0.4]))
            ),
            ObstacleGeometry(
                "sphere", coal.Sphere(0.15), pin.SE3(np.eye(3), np.array([0.0, 0.4, 0.8]))
            ),
        ],
        [Enclosure("room", np.array([0.0, 0.0, 0.3]), 1.0)],
    )


def configurations(robot: robots.Robot, seed: int, count: int) -> np.ndarray:
    """``count`` random configurations within the limits (and within ±2.5)."""
    lo, up = np.maximum(robot.lower_limits, -2.5), np.minimum(robot.upper_limits, 2.5)
    return np.random.default_rng(seed).uniform(lo, up, size=(count, robot.nq))


def finite_difference(scene: BodyScene, q: np.ndarray, h: float = 1e-5) -> np.ndarray:
    fd = np.empty((scene.n_pairs, q.size))
    for j in range(q.size):  # a deep, garbage EPA result only ever lands in a rejected row
        dq = np.zeros(q.size)
        dq[j] = h
        with np.errstate(over="ignore", invalid="ignore"):
            fd[:, j] = (scene.at(q + dq).distance - scene.at(q - dq).distance) / (2 * h)
    return fd


def test_registry_lists_the_spatial_arms() -> None:
    assert {"panda", "ur5"} <= set(robots.names())
    assert erd.share_dir().joinpath("example-robot-data", "robots").is_dir()


def test_panda_is_the_reduced_seven_joint_arm() -> None:
    info = PANDA.info()
    assert (PANDA.nq, PANDA.nv, info.task_dim) == (7, 7, 3)
    assert info.joint_names == tuple(f"panda_joint{i}" for i in range(1, 8))
    assert info.tool_frame == "panda_hand_tcp"
    assert info.upper_limits[3] == pytest.approx(-0.0698)
    assert info.default_protect == "body"
    # The default collision model: the hulls of links 0-7 and the hand, four boxes per finger.
    assert len(info.collision_bodies) == 17
    assert info.collision_model == "meshes"
    assert all(g.parentJoint <= 7 for g in PANDA.collision_model.geometryObjects)
    # Fingers fixed: the tool sits 0.1034 m past the flange (the zero pose has the tool at z).
    np.testing.assert_allclose(PANDA.tool_position(np.zeros(7)), [0.088, 0.0, 0.8226], atol=1e-9)


def test_ur5_lists_six_joints_and_convex_bodies() -> None:
    info = UR5.info()
    assert (UR5.nq, info.tool_frame, len(info.joint_names)) == (6, "tool0", 6)
    assert all(isinstance(g, coal.ConvexBase | coal.ShapeBase) for g in UR5.convex_geometries())


def test_load_urdf_takes_any_file_and_names_a_bad_frame() -> None:
    path = erd.urdf_path("ur_description", "ur5_robot.urdf")
    arm = robots.load_urdf(path, "wrist_3_link", name="my_ur5")
    assert (arm.name, arm.nq, arm.task_dim) == ("my_ur5", 6, 3)
    with pytest.raises(robots.UnknownFrameError, match="tool_frame = 'hand' is not in the model"):
        robots.load_urdf(path, "hand")
    with pytest.raises(robots.RobotDataError, match="no such file"):
        robots.load_urdf(path.with_name("missing.urdf"), "tool0")


@pytest.mark.parametrize("robot", [PANDA, UR5], ids=["panda", "ur5"])
def test_pair_gradients_match_finite_differences(robot: robots.Robot) -> None:
    scene = scene_for(robot)
    penetrating = 0
    for q in configurations(robot, 7, 6):
        res = scene.at(q)
        fd = finite_difference(scene, q)
        # Where the nearest feature switches (a max over vertices, flat faces) the distance has
        # a kink; everywhere else the Jacobian-based gradient is the derivative.
        smooth = np.abs(finite_difference(scene, q, 2e-5) - fd).max(axis=1) < 1e-4
        assert smooth.mean() > 0.9
        np.testing.assert_allclose(res.gradient[smooth], fd[smooth], atol=1e-4)
        penetrating += int(np.sum(res.distance[smooth] < 0.0))
    assert penetrating > 0  # the check covered pairs in penetration too


def python_rows(
    scene: BodyScene, state: robots.KinematicState, got: robots.BodyDistances
) -> robots.BodyDistances:
    """``got``'s rows read from coal's results one by one, and the gradient by numpy.

    The filled rows come from the results of the computation that gave ``got`` (a new one may
    differ within GJK's tolerance: coal starts from the previous results); the enclosure rows
    are ``got``'s own.
    """
    robot = scene.robot
    filled = scene.geometry_data.distanceResults
    rows = len(filled)

    def stack(values: list[np.ndarray], rest: np.ndarray) -> np.ndarray:
        return np.concatenate([np.reshape(values, (rows, -1)), rest[rows:].reshape(-1, 3)])

    dist = np.concatenate([[r.min_distance for r in filled], got.distance[rows:]])
    p1 = stack([r.getNearestPoint1() for r in filled], got.body_point)
    p2 = stack([r.getNearestPoint2() for r in filled], got.obstacle_point)
    normal = stack([r.normal for r in filled], got.normal)
    origins, jacs = robot.joint_jacobians(state)
    bodies = [int(g.parentJoint) for g in robot.collision_model.geometryObjects]
    joints = np.tile(bodies, scene.n_pairs // len(bodies))
    lever = p1 - origins[joints]
    gradient = -np.einsum("ni,nij->nj", normal, jacs[joints, :3]) + np.einsum(
        "ni,nij->nj", np.cross(normal, lever), jacs[joints, 3:]
    )
    return robots.BodyDistances(dist, gradient, p1, p2, normal)


@pytest.mark.parametrize("robot", [PANDA, UR5], ids=["panda", "ur5"])
def test_compiled_rows_equal_the_rows_read_one_by_one(robot: robots.Robot) -> None:
    scene = scene_for(robot)
    fixed = 0
    for q in configurations(robot, 11, 8):
        state = robot.kinematics(q)
        got = scene.distances(state)
        want = python_rows(scene, state, got)
        for name in ("distance", "body_point", "obstacle_point", "normal", "gradient"):
            np.testing.assert_allclose(
                getattr(got, name), getattr(want, name), rtol=0, atol=1e-12, err_msg=name
            )
        fixed += int(np.sum(np.all(got.gradient == 0.0, axis=1)))
    assert got.distance.size == scene.n_pairs == 5 * scene.n_bodies
    if robot is PANDA:
        assert fixed > 0  # the Panda's base link is fixed to the universe: zero rows covered


def test_compiled_rows_name_a_wrong_array() -> None:
    _scene: Any = import_module("robots._scene")

    scene = scene_for(PANDA)
    PANDA.kinematics(np.zeros(PANDA.nq))
    n, nv = scene.n_pairs, PANDA.nv
    rows = _scene.BodyRows(scene)
    assert rows.n_rows == n

    def compute(dist: np.ndarray, p1: np.ndarray, gradient: np.ndarray) -> None:
        rows.compute(dist, p1, np.empty_like(p1), np.empty_like(p1), gradient)

    good = (np.empty(n), np.empty((n, 3)), np.empty((n, nv)))
    compute(*good)
    with pytest.raises(TypeError, match=r"^dist must be a C-contiguous float64 array$"):
        compute(np.empty(n, dtype=np.float32), *good[1:])
    with pytest.raises(ValueError, match=rf"^dist must have {n} values, got 5$"):
        compute(np.empty(5), *good[1:])
    with pytest.raises(ValueError, match=rf"^p1 must have {3 * n} values, got {3 * n - 3}$"):
        compute(good[0], np.empty((n - 1, 3)), good[2])
    with pytest.raises(ValueError, match=rf"^p1 must have shape \(n, 3\), got \(3, {n}\)$"):
        compute(good[0], np.empty((3, n)), good[2])
    with pytest.raises(
        ValueError, match=rf"^gradient must have shape \(n, {nv}\), got \({nv}, {n}\)$"
    ):
        compute(*good[:2], np.empty((nv, n)))


def test_a_scene_refuses_a_stale_state_and_a_robot_model_of_the_wrong_type() -> None:
    scene = scene_for(PANDA)
    old = PANDA.kinematics(np.zeros(PANDA.nq))
    PANDA.kinematics(np.full(PANDA.nq, 0.1))
    with pytest.raises(robots.StaleStateError, match=r"update \d+\) is no longer"):
        scene.distances(old)
    with pytest.raises(robots.StaleStateError):
        PANDA.joint_jacobians(old)

    class Fake:
        robot = scene.robot
        geometry_model = scene.geometry_model
        geometry_data = PANDA.data  # not a GeometryData
        rows = scene.rows
        n_bodies = scene.n_bodies

    _scene: Any = import_module("robots._scene")

    with pytest.raises(TypeError, match=r"^scene.geometry_data has the wrong type$"):
        _scene.BodyRows(Fake())
