"""Self-collision rows of the whole-body scene: SRDF pairs, distances, gradients, names."""

from __future__ import annotations

import coal
import numpy as np
import pinocchio as pin
import pytest

import robots
from robots import BodyScene, Enclosure, ObstacleGeometry, erd
from robots.scene import GJK_TOLERANCE

PANDA = robots.load("panda")
UR5 = robots.load("ur5")


def obstacles() -> list[ObstacleGeometry]:
    rot = pin.rpy.rpyToMatrix(0.3, -0.2, 0.5)
    return [
        ObstacleGeometry("box", coal.Box(0.3, 0.2, 0.4), pin.SE3(rot, np.array([0.4, 0.1, 0.5]))),
        ObstacleGeometry(
            "capsule", coal.Capsule(0.06, 0.5), pin.SE3(rot.T, np.array([0.2, -0.3, 0.3]))
        ),
        ObstacleGeometry(
            "sphere", coal.Sphere(0.15), pin.SE3(np.eye(3), np.array([0.0, 0.4, 0.8]))
        ),
    ]


def enclosures() -> list[Enclosure]:
    return [Enclosure("room", np.array([0.0, 0.0, 0.3]), 1.0)]


def full_scene(robot: robots.Robot) -> BodyScene:
    return BodyScene(robot, obstacles(), enclosures(), self_pairs=robot.self_pairs)


def configurations(robot: robots.Robot, seed: int, count: int) -> np.ndarray:
    """``count`` random configurations within the limits (and within ±2.5)."""
    lo, up = np.maximum(robot.lower_limits, -2.5), np.minimum(robot.upper_limits, 2.5)
    return np.random.default_rng(seed).uniform(lo, up, size=(count, robot.nq))


def finite_difference(scene: BodyScene, q: np.ndarray, h: float = 1e-5) -> np.ndarray:
    fd = np.empty((scene.n_pairs, q.size))
    for j in range(q.size):
        dq = np.zeros(q.size)
        dq[j] = h
        with np.errstate(over="ignore", invalid="ignore"):
            fd[:, j] = (scene.at(q + dq).distance - scene.at(q - dq).distance) / (2 * h)
    return fd


def srdf_path(robot: robots.Robot) -> str:
    assert robot.srdf is not None
    return str(robot.srdf)


def independent_pairs(robot: robots.Robot) -> set[tuple[int, int]]:
    """The self pairs recomputed from a fresh copy of the collision model."""
    geometry = robot.collision_model.copy()
    geometry.addAllCollisionPairs()
    pin.removeCollisionPairs(robot.model, geometry, srdf_path(robot))
    joints = [g.parentJoint for g in robot.collision_model.geometryObjects]
    parents = list(robot.model.parents)
    out = set()
    for pair in geometry.collisionPairs:
        a, b = joints[pair.first], joints[pair.second]
        if a != b and parents[a] != b and parents[b] != a:
            out.add((min(pair.first, pair.second), max(pair.first, pair.second)))
    return out


def test_panda_self_pairs_leave_out_the_srdf_and_adjacent_pairs() -> None:
    pairs = PANDA.self_pairs
    assert PANDA.srdf is not None and PANDA.srdf.name == "panda.srdf"
    assert PANDA.self_pairs is pairs  # computed once
    assert len(pairs) == len(set(pairs)) == 44  # of the 17 bodies of the mesh model
    assert set(pairs) == independent_pairs(PANDA)
    assert all(i < j for i, j in pairs)
    assert list(pairs) == sorted(pairs)
    everything = PANDA.collision_model.copy()
    everything.addAllCollisionPairs()
    joints = [g.parentJoint for g in PANDA.collision_model.geometryObjects]
    on_two_joints = sum(a != b for i, a in enumerate(joints) for b in joints[i + 1 :])
    assert len(everything.collisionPairs) == on_two_joints  # pairs of different joints
    kept = everything.copy()
    pin.removeCollisionPairs(PANDA.model, kept, srdf_path(PANDA))
    kept_set = {(p.first, p.second) for p in kept.collisionPairs}
    disabled = {(p.first, p.second) for p in everything.collisionPairs} - kept_set
    assert disabled and not disabled & set(pairs)
    geoms = PANDA.collision_model.geometryObjects
    parents = list(PANDA.model.parents)
    for i, j in pairs:
        a, b = geoms[i].parentJoint, geoms[j].parentJoint
        assert a != b and parents[a] != b and parents[b] != a
    assert len(UR5.self_pairs) == len(independent_pairs(UR5)) > 0


def test_a_robot_without_srdf_keeps_every_non_adjacent_pair() -> None:
    path = erd.urdf_path("ur_description", "ur5_robot.urdf")
    plain = robots.load_urdf(path, "tool0")
    assert plain.srdf is None
    assert set(UR5.self_pairs) < set(plain.self_pairs)
    with_srdf = robots.load_urdf(path, "tool0", srdf=srdf_path(UR5))
    assert with_srdf.self_pairs == UR5.self_pairs
    with pytest.raises(robots.RobotDataError, match="no such file"):
        robots.load_urdf(path, "tool0", srdf=path.with_name("missing.srdf"))


@pytest.mark.parametrize("robot", [PANDA, UR5], ids=["panda", "ur5"])
def test_self_rows_equal_an_independent_coal_computation(robot: robots.Robot) -> None:
    scene = full_scene(robot)
    geometry = pin.GeometryModel()
    for body, shape in zip(
        robot.collision_model.geometryObjects, robot.convex_geometries(), strict=True
    ):
        geometry.addGeometryObject(
            pin.GeometryObject(body.name, body.parentJoint, body.placement, shape)
        )
    for i, j in robot.self_pairs:
        geometry.addCollisionPair(pin.CollisionPair(i, j))
    data = pin.GeometryData(geometry)
    for request in data.distanceRequests:
        request.enable_signed_distance = True
        request.gjk_tolerance = GJK_TOLERANCE
        request.epa_tolerance = GJK_TOLERANCE
    model = robot.model.copy()
    kin = model.createData()
    for q in configurations(robot, 21, 6):
        got = scene.at(q)
        pin.updateGeometryPlacements(model, kin, geometry, data, q)
        pin.computeDistances(geometry, data)
        want = np.array([r.min_distance for r in data.distanceResults])
        np.testing.assert_allclose(got.distance[scene.self_rows], want, rtol=0, atol=1e-9)


def python_self_gradient(
    scene: BodyScene, state: robots.KinematicState, got: robots.BodyDistances
) -> np.ndarray:
    """The self rows' gradient by numpy from the rows' witness points and normals."""
    origins, jacs = scene.robot.joint_jacobians(state)
    rows = scene.self_rows
    j1, j2 = scene.rows.row_joint[rows], scene.rows.row_joint2[rows]
    n, p1, p2 = got.normal[rows], got.body_point[rows], got.obstacle_point[rows]

    def velocity(joint: np.ndarray, p: np.ndarray) -> np.ndarray:
        linear = np.einsum("ni,nij->nj", n, jacs[joint, :3])
        turn = np.einsum("ni,nij->nj", np.cross(n, p - origins[joint]), jacs[joint, 3:])
        return np.asarray(linear - turn)

    return np.asarray(velocity(j2, p2) - velocity(j1, p1))


@pytest.mark.parametrize("robot", [PANDA, UR5], ids=["panda", "ur5"])
def test_self_row_gradients_match_finite_differences(robot: robots.Robot) -> None:
    scene = BodyScene(robot, self_pairs=robot.self_pairs)
    assert scene.self_rows == slice(0, scene.n_pairs)
    checked = 0
    for q in configurations(robot, 5, 5):
        state = robot.kinematics(q)
        res = scene.distances(state)
        np.testing.assert_allclose(
            res.gradient, python_self_gradient(scene, state, res), rtol=0, atol=1e-12
        )
        # A step of 1e-4 keeps the GJK noise of the distances (~1e-9 m) out of the quotient.
        fd = finite_difference(scene, q, 1e-4)
        # Where the nearest feature switches the distance has a kink; skip those rows.
        smooth = np.abs(finite_difference(scene, q, 2e-4) - fd).max(axis=1) < 1e-4
        assert smooth.mean() > 0.9
        np.testing.assert_allclose(res.gradient[smooth], fd[smooth], rtol=1e-4, atol=3e-5)
        checked += int(smooth.sum())
    assert checked > 0
    moving = scene.rows.row_joint2[scene.self_rows] > 0
    assert moving.all()  # a self pair's second body is never on the universe


def test_a_folded_panda_penetrates_itself_and_names_both_bodies() -> None:
    scene = full_scene(PANDA)
    folded = PANDA.clamp(np.zeros(PANDA.nq))
    folded[3] = PANDA.lower_limits[3]  # the elbow folded all the way: the hand meets the shoulder
    res = scene.at(folded)
    self_dist = res.distance[scene.self_rows]
    k = int(np.argmin(self_dist))
    assert self_dist[k] < 0.0
    row = scene.self_rows.start + k
    assert scene.is_self(row)
    a, b = PANDA.self_pairs[k]
    names = scene.body_names
    assert scene.pair_name(row) == f"{names[a]} / {names[b]}"
    assert names[a] != names[b]


@pytest.mark.parametrize("robot", [PANDA, UR5], ids=["panda", "ur5"])
def test_obstacle_rows_do_not_change_with_self_pairs(robot: robots.Robot) -> None:
    plain = BodyScene(robot, obstacles(), enclosures())
    full = full_scene(robot)
    nf = full.n_obstacle_pairs
    tail = slice(nf + full.n_self_pairs, full.n_pairs)
    assert plain.n_pairs == full.n_pairs - full.n_self_pairs
    assert np.array_equal(plain.rows.row_joint, np.delete(full.rows.row_joint, full.self_rows))
    for q in configurations(robot, 13, 6):
        state = robot.kinematics(q)
        a, b = plain.distances(state), full.distances(state)
        for name in ("distance", "gradient", "body_point", "obstacle_point", "normal"):
            x, y = getattr(a, name), getattr(b, name)
            assert np.array_equal(x[:nf], y[:nf]), name
            assert np.array_equal(x[nf:], y[tail]), name


def test_pair_names_for_each_kind_of_row() -> None:
    scene = full_scene(UR5)
    nb, nf, ns = scene.n_bodies, scene.n_obstacle_pairs, scene.n_self_pairs
    assert (nf, ns, scene.n_pairs) == (3 * nb, len(UR5.self_pairs), nf + ns + nb)
    names = scene.body_names
    assert scene.pair_name(0) == f"{names[0]} / box"
    assert scene.pair_name(2 * nb + 1) == f"{names[1]} / sphere"
    a, b = UR5.self_pairs[0]
    assert scene.pair_name(nf) == f"{names[a]} / {names[b]}"
    assert scene.pair_name(nf + ns) == f"{names[0]} / room"
    assert scene.pair_name(scene.n_pairs - 1) == f"{names[-1]} / room"
    kinds = [scene.is_self(r) for r in range(scene.n_pairs)]
    assert kinds == [False] * nf + [True] * ns + [False] * nb
    assert np.all(scene.rows.row_joint2[:nf] == 0) and np.all(scene.rows.row_joint2[nf + ns :] == 0)
    with pytest.raises(IndexError, match="is not a row"):
        scene.pair_name(scene.n_pairs)


def test_a_scene_refuses_bad_self_pairs() -> None:
    with pytest.raises(robots.ConfigurationError, match="two different bodies") as err:
        BodyScene(UR5, self_pairs=[(0, 0)])
    assert err.value.field == "self_pairs"
    with pytest.raises(robots.ConfigurationError, match="two different bodies"):
        BodyScene(UR5, self_pairs=[(0, UR5.collision_model.ngeoms)])
    with pytest.raises(robots.ConfigurationError, match="given twice"):
        BodyScene(UR5, self_pairs=[(0, 2), (2, 0)])


@pytest.mark.parametrize("robot", [PANDA, UR5], ids=["panda", "ur5"])
def test_a_configuration_s_rows_do_not_depend_on_the_configurations_before_it(
    robot: robots.Robot,
) -> None:
    # coal writes each GJK's result back into its request as the next start; the rows reset
    # it, so the same configuration gives the same rows bit for bit, whatever came before
    # (a deep penetration included, where a warm-started EPA used to fail and give -1.8e308).
    scene = full_scene(robot)
    qs = configurations(robot, 41, 40)
    first = [scene.at(q) for q in qs]
    again = [scene.at(q) for q in qs[::-1]][::-1]
    for a, b in zip(first, again, strict=True):
        for name in ("distance", "gradient", "body_point", "obstacle_point", "normal"):
            np.testing.assert_array_equal(getattr(a, name), getattr(b, name))
        assert np.all(np.abs(a.distance) < 1e3)
