"""Cones, triangle meshes and planes in the world format, obstacle names and the default influence.

Distances are compared with closed forms (a point's or a ball's distance to a cone, to a plane,
to the walls of a U), with coal queries built here from the same JSON (a mesh as one
``coal.BVHModelOBBRSS``, a cone as ``coal.Cone``, a plane as ``coal.Plane``), and whole paths
with the independent check of ``benchmarks/clearance.py`` fed those same coal objects. Real
Panda models of example-robot-data, real coal, the service's executor without a network.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from functools import cache
from pathlib import Path
from typing import Any, Final

import coal
import numpy as np
import pinocchio as pin
import pydantic
import pytest
import umsgpack
from benchmark_modules import load
from browser_fixtures import scene_commands
from numpy.typing import NDArray

import planners
import robots
from armplan import moveit
from armplan.goals import Goal
from armplan.rrt.collision import CollisionChecker
from armplan.viewer.scene import PLANE_EXTENT, PLANE_THICKNESS, export_html
from planners import DEFAULT_INFLUENCE, GradientPlanner, Problem, World, WorldFormatError
from planners.classic import POINT_GRADIENT
from planners.compiled import CompiledLoop
from planners.safety_filter import SafetyFilter
from planners.world import (
    MAX_MESH_TRIANGLES,
    MAX_MESH_VERTICES,
    MAX_NAME_LENGTH,
    MAX_WORLD_TRIANGLES,
)
from service.errors import error_detail
from service.planning import PlanExecutor, parse_request
from service.protocol import ErrorCode, PlanRequest, WorldSpec, schemas

FloatArray = NDArray[np.float64]
CL = load("clearance")
READY: Final = np.array([0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785])
"""The Panda's ready configuration: inside its limits and clear of itself."""
RESOLUTION: Final = 1e-6
"""The sampling checker's resolution [m]."""


@cache
def panda(model: str = "meshes") -> robots.Robot:
    """The Panda of a collision model, fingers closed (as the independent check holds them)."""
    return robots.load("panda", collision_model=model)


def uniform(robot: robots.Robot, count: int, seed: int) -> FloatArray:
    rng = np.random.default_rng(seed)
    lower, upper = robot.lower_limits, robot.upper_limits
    return lower + rng.random((count, robot.nq)) * (upper - lower)


def mesh(vertices: Any, triangles: Any, **extra: Any) -> dict[str, Any]:
    """A mesh obstacle of the world format."""
    return {
        "type": "mesh",
        "vertices": np.asarray(vertices, dtype=float).tolist(),
        "triangles": np.asarray(triangles).tolist(),
        **extra,
    }


def box_mesh(sx: float, sy: float, sz: float) -> tuple[FloatArray, NDArray[np.int64]]:
    """A box of full sides (sx, sy, sz) centered at the origin as 12 outward triangles."""
    vertices = np.array(
        [[x * sx / 2, y * sy / 2, z * sz / 2] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)]
    )

    def at(ix: int, iy: int, iz: int) -> int:
        return 4 * ix + 2 * iy + iz

    quads = [
        (at(1, 0, 0), at(1, 1, 0), at(1, 1, 1), at(1, 0, 1)),
        (at(0, 0, 0), at(0, 0, 1), at(0, 1, 1), at(0, 1, 0)),
        (at(0, 1, 0), at(0, 1, 1), at(1, 1, 1), at(1, 1, 0)),
        (at(0, 0, 0), at(1, 0, 0), at(1, 0, 1), at(0, 0, 1)),
        (at(0, 0, 1), at(1, 0, 1), at(1, 1, 1), at(0, 1, 1)),
        (at(0, 0, 0), at(0, 1, 0), at(1, 1, 0), at(1, 0, 0)),
    ]
    triangles = [t for a, b, c, d in quads for t in ((a, b, c), (a, c, d))]
    return vertices, np.array(triangles, dtype=np.int64)


U_PROFILE: Final = [
    (-0.3, 0.0), (0.3, 0.0), (0.3, 0.4), (0.2, 0.4),
    (0.2, 0.1), (-0.2, 0.1), (-0.2, 0.4), (-0.3, 0.4),
]  # fmt: skip
"""A U in the x-z plane [m]: a base 0.1 thick, two arms 0.1 wide, a notch 0.4 wide and 0.3
deep."""
U_CAP: Final = [(0, 1, 4), (0, 4, 5), (1, 2, 3), (1, 3, 4), (0, 5, 6), (0, 6, 7)]
"""The U's triangles."""


def u_mesh(depth: float = 0.4) -> tuple[FloatArray, NDArray[np.int64]]:
    """The U extruded along y over ``depth`` [m], centred: a closed surface of 28 triangles."""
    n = len(U_PROFILE)
    front = [(x, -depth / 2, z) for x, z in U_PROFILE]
    back = [(x, depth / 2, z) for x, z in U_PROFILE]
    triangles = [t for a, b, c in U_CAP for t in ((a, c, b), (n + a, n + b, n + c))]
    for k in range(n):
        a, b = k, (k + 1) % n
        triangles += [(a, b, n + b), (a, n + b, n + a)]
    return np.array(front + back, dtype=float), np.array(triangles, dtype=np.int64)


def wavy_wall(n: int, seed: int) -> tuple[FloatArray, NDArray[np.int64]]:
    """A thin closed wall 0.6 x 0.01 x 0.6 m whose vertices are moved by up to 0.2 mm: no two
    triangles lie in one plane, so that the rows are one per triangle."""
    vertices: list[FloatArray] = []
    triangles: list[tuple[int, int, int]] = []

    def face(origin: FloatArray, u: FloatArray, v: FloatArray) -> None:
        base = len(vertices)
        vertices.extend(origin + u * i / n + v * j / n for i in range(n + 1) for j in range(n + 1))
        for i in range(n):
            for j in range(n):
                a = base + i * (n + 1) + j
                triangles.extend([(a, a + n + 1, a + n + 2), (a, a + n + 2, a + 1)])

    half = np.array([0.3, 0.005, 0.3])
    ex, ey, ez = np.diag(2 * half)
    face(-half, ey, ez)
    face(-half + ex, ey, ez)
    face(-half, ex, ez)
    face(-half + ey, ex, ez)
    face(-half, ex, ey)
    face(-half + ez, ex, ey)
    points = np.array(vertices)
    points += np.random.default_rng(seed).uniform(-2e-4, 2e-4, points.shape)
    return points, np.array(triangles, dtype=np.int64)


def cone_distance(p: FloatArray, radius: float, length: float) -> float:
    """Signed distance of a point in a cone's frame to the filled cone (closed form).

    The cone is centered on its axis' middle: base disc of ``radius`` at ``z = -length / 2``,
    apex at ``z = +length / 2``; in the half plane (ρ, z) it is the triangle apex, rim, base
    centre, and the nearest point of the surface lies on its side or its base.
    """
    rho, z, h = math.hypot(p[0], p[1]), float(p[2]), length / 2

    def segment(a: tuple[float, float], b: tuple[float, float]) -> float:
        ax, az = a
        dx, dz = b[0] - ax, b[1] - az
        t = min(max(((rho - ax) * dx + (z - az) * dz) / (dx * dx + dz * dz), 0.0), 1.0)
        return math.hypot(rho - ax - t * dx, z - az - t * dz)

    near = min(segment((0.0, h), (radius, -h)), segment((0.0, -h), (radius, -h)))
    inside = z >= -h and rho <= radius * (h - z) / length
    return -near if inside else near


def sphere_bodies(robot: robots.Robot, q: FloatArray) -> list[tuple[int, FloatArray, float]]:
    """Each ball of the robot's collision model at ``q``: body index, world centre [m], radius."""
    pin.forwardKinematics(robot.model, robot.data, q)
    out = []
    for i, body in enumerate(robot.collision_model.geometryObjects):
        if isinstance(body.geometry, coal.Sphere):
            placed = robot.data.oMi[body.parentJoint] * body.placement
            out.append((i, np.array(placed.translation), float(body.geometry.radius)))
    return out


def placement(item: dict[str, Any]) -> pin.SE3:
    """An obstacle's pose of the world format, read here on its own."""
    rotation = np.eye(3)
    if "orientation" in item:
        x, y, z, w = item["orientation"]
        rotation = pin.Quaternion(w, x, y, z).toRotationMatrix()
    elif "rpy" in item:
        rotation = pin.rpy.rpyToMatrix(*item["rpy"])
    return pin.SE3(rotation, np.array(item.get("position", [0.0, 0.0, 0.0]), dtype=float))


def bvh(vertices: Any, triangles: Any) -> coal.BVHModelOBBRSS:
    """The triangles as one coal BVH (coal's distance query visits every triangle it needs)."""
    model = coal.BVHModelOBBRSS()
    model.beginModel(len(triangles), len(vertices))
    model.addVertices(np.asarray(vertices, dtype=np.float64))
    model.addTriangles(np.asarray(triangles, dtype=np.int64))
    model.endModel()
    return model


@dataclass(frozen=True)
class Placed:
    """An obstacle as the independent check takes it: a name, a coal geometry and a pose."""

    name: str
    geometry: coal.CollisionGeometry
    pose: pin.SE3

    def shape(self) -> coal.CollisionGeometry:
        return self.geometry

    def placement(self) -> pin.SE3:
        return self.pose


def independent(item: dict[str, Any], name: str) -> Placed:
    """A cone, mesh or plane of the world format as its own coal object (not the project's)."""
    if item["type"] == "cone":
        return Placed(name, coal.Cone(item["radius"], item["length"]), placement(item))
    if item["type"] == "mesh":
        return Placed(name, bvh(item["vertices"], item["triangles"]), placement(item))
    a, b, c, d = item["coefficients"]
    norm = math.sqrt(a * a + b * b + c * c)
    # coal's plane is n . x = d: a x + b y + c z + d = 0 is n = (a, b, c) / |.|, d = -d / |.|.
    plane = coal.Plane(np.array([a, b, c]) / norm, -d / norm)
    return Placed(name, plane, placement(item))


def signed(a: coal.CollisionGeometry, ta: pin.SE3, b: coal.CollisionGeometry, tb: pin.SE3) -> float:
    """coal's signed distance between two placed geometries [m]."""
    request = coal.DistanceRequest()
    request.enable_signed_distance = True
    request.gjk_tolerance = request.epa_tolerance = 1e-10
    return float(
        coal.distance(
            a,
            coal.Transform3s(ta.rotation, ta.translation),
            b,
            coal.Transform3s(tb.rotation, tb.translation),
            request,
            coal.DistanceResult(),
        )
    )


def scene_of(robot: robots.Robot, world: World) -> robots.BodyScene:
    problem = Problem.create(robot, world, READY, Goal.configuration_goal(robot, READY))
    scene: robots.BodyScene = problem.protection.scene  # type: ignore[attr-defined]
    return scene


# --- cones -----------------------------------------------------------------------------------

CONE: Final = {
    "type": "cone",
    "radius": 0.1,
    "length": 0.3,
    "position": [0.45, -0.2, 0.35],
    "rpy": [0.4, -0.3, 0.2],
    "name": "cone",
}


def test_a_cone_is_centered_on_its_axis_with_its_apex_up() -> None:
    world = World.from_dict({"spheres": [], "obstacles": [CONE]})
    pose = placement(CONE)
    radius, length = 0.1, 0.3
    h = length / 2
    rim = np.array([radius, 0.0, -h])
    slant = np.array([2 * h, 0.0, radius]) / math.hypot(2 * h, radius)  # outward normal of the side
    local_points = {
        "above the apex": (np.array([0.0, 0.0, h + 0.07]), 0.07),
        "below the base": (np.array([0.02, 0.03, -h - 0.05]), 0.05),
        "out from the rim": (rim + np.array([0.04, 0.0, 0.0]), 0.04),
        "off the side": (np.array([radius / 2, 0.0, 0.0]) + 0.03 * slant, 0.03),
        "on the axis inside": (np.zeros(3), -radius * h / math.hypot(radius, length)),
    }
    # Inside, the depth is coal's EPA on the cone's support function: within 0.1 mm.
    for what, (local, expected) in local_points.items():
        assert cone_distance(local, radius, length) == pytest.approx(expected, abs=1e-12), what
        clearance = world.clearance(pose.act(local))
        assert clearance.distance[0] == pytest.approx(expected, abs=1e-7 if expected > 0 else 1e-4)
    rng = np.random.default_rng(4)
    for local in rng.uniform(-0.3, 0.3, (200, 3)):
        d = cone_distance(local, radius, length)
        clearance = world.clearance(pose.act(local))
        assert clearance.distance[0] == pytest.approx(d, abs=1e-7 if d > 0 else 1e-4), local
        if d > 0.01:  # the gradient: away from the cone (GJK's witness on its curved side)
            step = 1e-6
            fd = [
                (cone_distance(pose.actInv(pose.act(local) + step * e), radius, length)
                 - cone_distance(pose.actInv(pose.act(local) - step * e), radius, length))
                / (2 * step)
                for e in np.eye(3)
            ]  # fmt: skip
            np.testing.assert_allclose(clearance.gradient[0], fd, atol=1e-4)


def test_the_panda_s_balls_are_the_closed_form_distance_from_a_cone() -> None:
    robot = panda("capsules")
    world = World.from_dict({"spheres": [], "obstacles": [CONE]})
    scene = scene_of(robot, world)
    checker = CollisionChecker(
        Problem.create(robot, world, READY, Goal.configuration_goal(robot, READY))
    )
    pose = placement(CONE)
    checked = 0
    for q in uniform(robot, 200, seed=5):
        rows = scene.at(q).distance
        np.testing.assert_allclose(checker.distances(q), rows, rtol=0, atol=1e-9)
        for body, center, radius in sphere_bodies(robot, q):
            expected = cone_distance(pose.actInv(center), 0.1, 0.3) - radius
            if expected < 0.0:  # penetration depth is EPA's, not this closed form's
                continue
            assert rows[body] == pytest.approx(expected, abs=1e-6), (q.tolist(), body)
            checked += 1
    assert checked > 1000


# --- meshes ----------------------------------------------------------------------------------


def test_a_box_written_as_12_triangles_is_as_far_as_the_box_outside() -> None:
    vertices, triangles = box_mesh(0.3, 0.2, 0.25)
    where = {"position": [0.45, 0.15, 0.3], "rpy": [0.3, 0.1, -0.5]}
    as_mesh = World.from_dict({"spheres": [], "obstacles": [mesh(vertices, triangles, **where)]})
    as_box = World.from_dict(
        {"spheres": [], "obstacles": [{"type": "box", "size": [0.3, 0.2, 0.25], **where}]}
    )
    assert [len(c) for c in as_mesh.solids[0].piece_corners] == [4] * 6  # one row per face
    rng = np.random.default_rng(1)
    for p in rng.uniform([0.0, -0.3, -0.2], [0.9, 0.6, 0.8], (300, 3)):
        filled, surface = as_box.clearance(p), as_mesh.clearance(p)
        if filled.distance[0] > 1e-3:
            assert surface.distance[0] == pytest.approx(filled.distance[0], abs=1e-9)
            np.testing.assert_allclose(surface.gradient[0], filled.gradient[0], atol=1e-6)
    robot = panda("meshes")
    rows_mesh, rows_box = scene_of(robot, as_mesh), scene_of(robot, as_box)
    nb = rows_box.n_bodies
    assert rows_mesh.n_obstacle_pairs == 6 * nb and rows_box.n_obstacle_pairs == nb
    outside = 0
    for q in uniform(robot, 300, seed=2):
        box = rows_box.at(q).distance[:nb]
        faces = rows_mesh.at(q).distance[: 6 * nb].reshape(6, nb).min(axis=0)
        far = box > 1e-4
        np.testing.assert_allclose(faces[far], box[far], rtol=0, atol=1e-6)
        outside += int(far.sum())
    assert outside > 3000


def test_a_mesh_is_a_surface_a_body_inside_a_closed_one_is_clear() -> None:
    vertices, triangles = box_mesh(3.0, 3.0, 3.0)
    room = World.from_dict(
        {"spheres": [], "obstacles": [mesh(vertices, triangles, position=[0, 0, 0.5])]}
    )
    # A point inside is at the distance of the nearest face, not at a negative one.
    assert room.clearance(np.array([0.2, -0.1, 0.4])).distance[0] == pytest.approx(1.3, abs=1e-9)
    robot = panda("meshes")
    scene = scene_of(robot, room)
    rows = scene.at(READY).distance[: scene.n_obstacle_pairs]
    assert rows.min() > 0.5  # every body is inside the closed mesh, and clear of it
    solid = World.from_dict(
        {"spheres": [], "obstacles": [{"type": "box", "size": [3, 3, 3], "position": [0, 0, 0.5]}]}
    )
    assert scene_of(robot, solid).at(READY).distance[: scene.n_bodies].max() < 0.0


def test_a_u_shaped_mesh_keeps_its_hollow() -> None:
    vertices, triangles = u_mesh()
    world = World.from_dict({"spheres": [], "obstacles": [mesh(vertices, triangles)]})
    solid = world.solids[0]
    # The U's caps are not convex: their triangles are rows of their own; its sides are quads.
    assert sorted(len(c) for c in solid.piece_corners) == [3] * 12 + [4] * 8
    # A ball of radius 0.1 in the notch: 0.1 from each arm, 0.05 above the base.
    center, radius = np.array([0.0, 0.0, 0.25]), 0.1
    assert world.clearance(center).distance[0] == pytest.approx(0.15, abs=1e-9)
    ball, at = coal.Sphere(radius), pin.SE3(np.eye(3), center)
    pieces = [signed(ball, at, piece, pin.SE3.Identity()) for piece in solid.pieces()]
    assert min(pieces) == pytest.approx(0.05, abs=1e-9)
    assert signed(ball, at, bvh(vertices, triangles), pin.SE3.Identity()) == pytest.approx(
        0.05, abs=1e-9
    )
    points = coal.StdVec_Vec3s()
    for v in vertices:
        points.append(v)
    hull = coal.Convex.convexHull(points, False, None)
    assert signed(ball, at, hull, pin.SE3.Identity()) < -0.1  # the hull would fill the notch


@pytest.mark.parametrize("shape", ["u", "wall"])
def test_the_rows_pieces_are_exactly_the_mesh(shape: str) -> None:
    vertices, triangles = u_mesh() if shape == "u" else wavy_wall(3, seed=1)
    solid = World.from_dict({"spheres": [], "obstacles": [mesh(vertices, triangles)]}).solids[0]
    if shape == "wall":
        assert len(solid.piece_corners) == len(triangles)  # no two triangles are coplanar
    whole = bvh(vertices, triangles)
    pieces = solid.pieces()
    rng = np.random.default_rng(3)
    crossing = 0
    for center in rng.uniform(-0.5, 0.6, (150, 3)):
        for shape_ in (coal.Sphere(0.02), coal.Capsule(0.03, 0.2)):
            at = pin.SE3(pin.rpy.rpyToMatrix(*rng.uniform(-3, 3, 3)), center)
            exact = signed(shape_, at, whole, pin.SE3.Identity())
            nearest = min(signed(shape_, at, piece, pin.SE3.Identity()) for piece in pieces)
            if exact > 0.0:
                assert nearest == pytest.approx(exact, abs=1e-8), center.tolist()
            else:  # crossing: coal's BVH stops at the first triangle crossed, the rows go deeper
                assert nearest <= exact + 1e-8
                crossing += 1
    assert crossing >= 3


def test_a_motion_certified_past_a_mesh_wall_is_clear_by_the_independent_check() -> None:
    robot = panda("meshes")
    vertices, triangles = wavy_wall(2, seed=2)
    wall = mesh(vertices, triangles, position=[0.5, 0.0, 0.3], name="wall")
    world = World.from_dict({"spheres": [], "obstacles": [wall]})
    qa = np.array([-0.9, -0.3, 0.0, -2.0, 0.0, 1.7, 0.8])
    qb = qa.copy()
    qb[0] = 0.9
    problem = Problem.create(robot, world, qa, Goal.configuration_goal(robot, qb))
    checker = CollisionChecker(problem)
    check = CL.ClearanceChecker(CL.panda_files("meshes", 0.0), obstacles=[independent(wall, "w")])
    assert checker.valid(qa) and checker.valid(qb)
    through = checker.motion(qa, qb)
    assert not through.clear and through.row is not None
    assert checker.label(through.row).endswith(" / wall")
    assert not check.inspect(np.array([qa, qb])).clear
    rng = np.random.default_rng(8)
    certified = refused = 0
    for q0 in uniform(robot, 600, seed=9):
        step = rng.normal(size=robot.nq)
        q1 = np.clip(q0 + 0.6 * step / np.linalg.norm(step), robot.lower_limits, robot.upper_limits)
        if not (checker.valid(q0) and checker.valid(q1)):
            continue
        dense = check.inspect(np.array([q0, q1]), max_step=0.005)
        if checker.motion(q0, q1).clear:
            certified += 1
            assert dense.clear and dense.min_distance > 0.0, (q0.tolist(), q1.tolist())
        else:
            refused += 1
    assert certified >= 30 and refused >= 1, (certified, refused)


@pytest.mark.parametrize(
    ("obstacle", "field", "message"),
    [
        (
            mesh([[0, 0, 0], [1, 0, 0], [0, 1, 0]], [[0, 1, 3]]),
            "obstacles[0].triangles[0]",
            "obstacles[0].triangles[0] = [0, 1, 3] is not allowed; vertex indices must be in 0 … 2",
        ),
        (
            mesh([[0, 0, 0], [1, 0, 0], [0, 1, 0], [2, 0, 0]], [[0, 1, 2], [0, 1, 3]]),
            "obstacles[0].triangles[1]",
            "obstacles[0].triangles[1] = [0, 1, 3] is not allowed; it is degenerate: a triangle "
            "needs three distinct vertices that are not collinear",
        ),
        (
            mesh([[0, 0, 0], [1, 0, 0], [0, 1, 0]], [[0, 1, 1]]),
            "obstacles[0].triangles[0]",
            "obstacles[0].triangles[0] = [0, 1, 1] is not allowed; it is degenerate",
        ),
        (
            {
                "type": "mesh",
                "vertices": [[0, 0, 0], [1, 0, 0], [0, 1, math.inf]],
                "triangles": [[0, 1, 2]],
            },
            "obstacles[0].vertices[2]",
            "obstacles[0].vertices[2] must be finite numbers, got [0.0, 1.0, inf]",
        ),
        (
            {"type": "mesh", "vertices": [[0, 0, 0], [1, 0], [0, 1, 0]], "triangles": [[0, 1, 2]]},
            "obstacles[0].vertices",
            "obstacles[0].vertices must be a list of at least 3 points [x, y, z] [m]",
        ),
        (
            mesh([[0, 0, 0], [1, 0, 0], [0, 1, 0]], [[0.0, 1.5, 2.0]]),
            "obstacles[0].triangles",
            "obstacles[0].triangles must be a list of at least one triangle [i, j, k] of vertex "
            "indices (integers)",
        ),
        (
            mesh(np.zeros((MAX_MESH_VERTICES + 1, 3)), [[0, 1, 2]]),
            "obstacles[0].vertices",
            f"obstacles[0].vertices holds {MAX_MESH_VERTICES + 1} vertices, above the cap of "
            f"{MAX_MESH_VERTICES} vertices per mesh",
        ),
        (
            {"type": "plane", "coefficients": [0, 0, 0, 1]},
            "obstacles[0].coefficients",
            "obstacles[0].coefficients = [0.0, 0.0, 0.0, 1.0] is not allowed; the normal (a, b, "
            "c) must not be zero",
        ),
        (
            {"type": "plane", "coefficients": [0, 0, 1]},
            "obstacles[0].coefficients",
            "obstacles[0].coefficients must be 4 finite numbers [a, b, c, d], got [0.0, 0.0, 1.0]",
        ),
        (
            {**CONE, "length": 0},
            "obstacles[0].length",
            "obstacles[0].length = 0.0 is not allowed; length must be a finite number > 0",
        ),
        (
            {**CONE, "name": ""},
            "obstacles[0].name",
            f"obstacles[0].name = '' is not allowed; name must be a string of 1 to "
            f"{MAX_NAME_LENGTH} printable characters",
        ),
    ],
)
def test_bad_shapes_name_the_field(obstacle: dict[str, Any], field: str, message: str) -> None:
    with pytest.raises(WorldFormatError) as info:
        World.from_dict({"spheres": [], "obstacles": [obstacle]})
    assert info.value.field == field
    assert str(info.value).startswith(message)


def strip(count: int) -> tuple[FloatArray, NDArray[np.int64]]:
    """``count`` triangles along the x axis, two per metre."""
    columns = count // 2 + 1
    vertices = np.array([[i, j, 0.0] for i in range(columns + 1) for j in (0, 1)], dtype=float)
    triangles = []
    for i in range(columns):
        a = 2 * i
        triangles += [(a, a + 2, a + 3), (a, a + 3, a + 1)]
    return vertices, np.array(triangles[:count], dtype=np.int64)


def test_meshes_above_their_caps_are_refused_too_large() -> None:
    big = mesh(*strip(MAX_MESH_TRIANGLES + 1))
    with pytest.raises(WorldFormatError) as info:
        World.from_dict({"spheres": [], "obstacles": [big]})
    assert info.value.field == "obstacles[0].triangles"
    assert str(info.value) == (
        f"obstacles[0].triangles holds {MAX_MESH_TRIANGLES + 1} triangles, above the cap of "
        f"{MAX_MESH_TRIANGLES} triangles per mesh"
    )
    half = mesh(*strip(MAX_WORLD_TRIANGLES // 2 + 1))
    with pytest.raises(WorldFormatError) as info:
        World.from_dict({"spheres": [], "obstacles": [half, half]})
    assert info.value.field == "obstacles"
    assert str(info.value) == (
        f"obstacles hold {2 * (MAX_WORLD_TRIANGLES // 2 + 1)} mesh triangles in all, above the "
        f"cap of {MAX_WORLD_TRIANGLES} triangles per world"
    )
    # The service answers too_large, naming the field, before building anything (a payload
    # this large is refused first by its size over the wire: the cap holds for any request).
    for world, field, text in (
        ({"obstacles": [big]}, "world.obstacles[0].triangles",
         f"{MAX_MESH_TRIANGLES + 1} triangles are above the cap of {MAX_MESH_TRIANGLES} "
         "triangles per mesh"),
        ({"obstacles": [half, half]}, "world",
         f"{2 * (MAX_WORLD_TRIANGLES // 2 + 1)} mesh triangles are above the cap of "
         f"{MAX_WORLD_TRIANGLES} triangles per world"),
    ):  # fmt: skip
        request = {"robot": "panda", "planner": "clfcbf", "start": READY.tolist(),
                   "goal": [0.4, 0.0, 0.5]}  # fmt: skip
        with pytest.raises(pydantic.ValidationError) as caught:
            PlanRequest.model_validate({**request, "world": world})
        detail = error_detail(caught.value)
        assert (detail.code, detail.field) == (ErrorCode.TOO_LARGE, field)
        assert detail.message == f"{field}: {text}"


def test_a_point_s_distance_does_not_depend_on_the_queries_before_it() -> None:
    vertices, triangles = u_mesh()
    world = World.from_dict(
        {"spheres": [], "obstacles": [mesh(vertices, triangles), {**CONE, "position": [2, 0, 0]}]}
    )
    far, near = np.array([0.25, 0.0, 2.0]), np.array([0.0, 0.0, 0.25])
    inside_cone = np.array([2.0, 0.0, 0.0])
    first = world.clearance(far).distance
    world.clearance(near)
    world.clearance(inside_cone)
    np.testing.assert_array_equal(world.clearance(far).distance, first)
    assert first[0] == pytest.approx(1.6, abs=1e-9)
    # The compiled tool rows reuse one coal result: a world with a cone or a mesh plans its
    # tool rows in Python, and the safety filter refuses them.
    point = robots.load("point")
    problem = Problem.create(point, world, [-1.0, 1.0], [1.0, 1.0])
    assert world.distance_field.needs_fresh_result
    assert not CompiledLoop.applies(problem)
    plain = World.from_dict({"spheres": [], "obstacles": [{"type": "box", "size": [1, 1, 1]}]})
    assert CompiledLoop.applies(Problem.create(point, plain, [-1.0, 1.0], [1.0, 1.0]))
    with pytest.raises(planners.InvalidParameterError) as info:
        SafetyFilter(point, world, protect=planners.Protect.TOOL)
    assert info.value.field == "protect"


def test_a_point_robot_plans_around_a_cone_and_a_mesh_in_python() -> None:
    vertices, triangles = box_mesh(1.0, 1.0, 0.4)
    obstacles = [
        {"type": "cone", "radius": 1.0, "length": 2.0, "position": [0.0, 2.0, 0.0], "influence": 1},
        mesh(vertices, triangles, position=[0.0, -1.0, 0.0], rpy=[0, 0, 0.5], influence=1.0),
    ]
    world = World.from_dict({"spheres": [{"center": [0, 0], "radius": -8, "influence": 1}],
                             "obstacles": obstacles})  # fmt: skip
    point = robots.load("point")
    problem = Problem.create(point, world, [-3.0, 0.2], [3.0, 0.4], POINT_GRADIENT[0])
    result = GradientPlanner(POINT_GRADIENT[1]).plan(problem)
    assert result.status is planners.Status.CONVERGED, result.reason
    cone, box = (independent(o, str(k)) for k, o in enumerate(obstacles))
    dot = coal.Sphere(0.0)
    for p, reported in zip(result.path, result.clearance, strict=True):
        at = pin.SE3(np.eye(3), np.array([*p, 0.0]))
        own = [8.0 - float(np.linalg.norm(p))]
        own += [signed(dot, at, o.geometry, o.pose) for o in (cone, box)]
        assert reported == pytest.approx(min(own), abs=1e-7)
        assert min(own) > 0.0


# --- planes ----------------------------------------------------------------------------------


def test_a_plane_is_thin_and_two_sided() -> None:
    a, b, c, d = 0.3, -0.2, 1.0, 0.25
    tilted = {"type": "plane", "coefficients": [a, b, c, d]}
    framed = {"type": "plane", "coefficients": [0, 0, 2, -1], "position": [0, 0, 0.3],
              "rpy": [0.4, 0.0, 0.0]}  # fmt: skip
    world = World.from_dict({"spheres": [], "obstacles": [tilted, framed]})
    frame = placement(framed)
    rng = np.random.default_rng(6)
    for p in rng.uniform(-2, 2, (300, 3)):
        distances = world.clearance(p).distance
        expected = abs(a * p[0] + b * p[1] + c * p[2] + d) / math.sqrt(a * a + b * b + c * c)
        assert distances[0] == pytest.approx(expected, abs=1e-9)
        assert distances[1] == pytest.approx(abs(frame.actInv(p)[2] - 0.5), abs=1e-9)
        side = math.copysign(1.0, a * p[0] + b * p[1] + c * p[2] + d)  # away from the plane
        np.testing.assert_allclose(
            world.clearance(p).gradient[0], side * np.array([a, b, c]) / math.hypot(a, b, c),
            atol=1e-9,
        )  # fmt: skip
    # Kept as its unit normal and offset; the foot of the origin is its frame's position.
    n = np.array([a, b, c]) / math.sqrt(a * a + b * b + c * c)
    plane = world.solids[0]
    np.testing.assert_allclose(
        np.array(plane.coefficients), [*n, d / math.sqrt(a * a + b * b + c * c)]
    )
    np.testing.assert_allclose(plane.rotation[:, 2], n, atol=1e-12)
    assert float(n @ plane.position) + plane.coefficients[3] == pytest.approx(0.0, abs=1e-12)


def test_the_panda_s_balls_are_their_centre_s_distance_from_a_plane_less_their_radius() -> None:
    robot = panda("capsules")
    coefficients = [1.0, 0.2, 0.1, -0.45]
    world = World.from_dict(
        {"spheres": [], "obstacles": [{"type": "plane", "coefficients": coefficients}]}
    )
    problem = Problem.create(robot, world, READY, Goal.configuration_goal(robot, READY))
    scene: robots.BodyScene = problem.protection.scene  # type: ignore[attr-defined]
    checker = CollisionChecker(problem)
    normal, offset = np.array(coefficients[:3]), coefficients[3]
    size = float(np.linalg.norm(normal))
    answers = {True: 0, False: 0}
    for q in uniform(robot, 300, seed=7):
        rows = scene.at(q).distance
        np.testing.assert_allclose(checker.distances(q), rows, rtol=0, atol=1e-12)
        for body, center, radius in sphere_bodies(robot, q):
            expected = abs(float(normal @ center) + offset) / size - radius
            assert rows[body] == pytest.approx(expected, abs=1e-9), (q.tolist(), body)
        if abs(rows.min() - RESOLUTION) > 1e-8:
            valid = checker.valid(q)
            assert valid == (rows.min() > RESOLUTION)
            answers[valid] += 1
    assert min(answers.values()) > 30, answers


# --- names, influence, round trip ------------------------------------------------------------


def test_names_label_obstacles_and_unnamed_ones_keep_their_labels() -> None:
    vertices, triangles = box_mesh(0.1, 0.1, 0.1)
    world = World.from_dict(
        {
            "spheres": [{"center": [0.6, 0.0, 0.2], "radius": 0.05}],
            "obstacles": [
                {"type": "box", "size": [0.1, 0.1, 0.1], "position": [0.5, 0.4, 0.3]},
                {**CONE},
                mesh(vertices, triangles, position=[0.4, -0.4, 0.3], name="crate"),
                {"type": "plane", "coefficients": [0, 0, 1, 0.05]},
                {"type": "sphere", "radius": 0.04, "position": [0.3, 0.3, 0.8], "name": "ball"},
            ],
        }
    )
    labels = [world.label(i) for i in range(len(world.influence))]
    assert labels == ["sphere 0", "ball", "box 0", "cone", "crate", "plane 3"]
    scene = scene_of(panda("capsules"), world)
    names = {scene.pair_name(r).split(" / ")[1] for r in range(scene.n_obstacle_pairs)}
    assert names == {"sphere 0", "ball", "box 0", "cone", "crate", "plane 3"}
    again = World.from_dict(world.to_dict(dim=3))
    assert [again.label(i) for i in range(len(again.influence))] == labels


@pytest.mark.parametrize(
    ("obstacles", "field", "message"),
    [
        (
            [{**CONE, "name": "a"}, {"type": "box", "size": [1, 1, 1], "name": "a"}],
            "obstacles[1].name",
            "obstacles[1].name = 'a' is not allowed; it is already the name of obstacles[0] "
            "(names must be unique within a world)",
        ),
        (
            [{"type": "box", "size": [1, 1, 1]}, {**CONE, "name": "box 0"}],
            "obstacles[1].name",
            "obstacles[1].name = 'box 0' is not allowed; it is already the label of obstacles[0] "
            "(names must be unique within a world)",
        ),
        (
            [{**CONE, "name": "x" * (MAX_NAME_LENGTH + 1)}],
            "obstacles[0].name",
            f"obstacles[0].name = '{'x' * (MAX_NAME_LENGTH + 1)}' is not allowed; name must be "
            f"a string of 1 to {MAX_NAME_LENGTH} printable characters",
        ),
    ],
)
def test_names_are_unique_within_a_world(
    obstacles: list[dict[str, Any]], field: str, message: str
) -> None:
    with pytest.raises(WorldFormatError) as info:
        World.from_dict({"spheres": [{"center": [0, 0, 0], "radius": 1, "name": "s"}],
                         "obstacles": obstacles})  # fmt: skip
    assert (info.value.field, str(info.value)) == (field, message)
    with pytest.raises(WorldFormatError) as info:
        World.from_dict({"spheres": [{"center": [0, 0], "radius": 1, "name": "ball"}],
                         "obstacles": [{**CONE, "name": "ball"}]})  # fmt: skip
    assert info.value.field == "obstacles[0].name"
    assert "already the name of spheres[0]" in str(info.value)


def test_an_omitted_influence_is_the_documented_default() -> None:
    assert planners.world.DEFAULT_INFLUENCE == DEFAULT_INFLUENCE == 0.05
    assert moveit.DEFAULT_INFLUENCE is DEFAULT_INFLUENCE
    world = World.from_dict(
        {
            "spheres": [{"center": [0, 0], "radius": -10.0}],
            "obstacles": [{"type": "box", "size": [1, 1, 1]}, {**CONE, "influence": 0.2}],
        }
    )
    np.testing.assert_array_equal(world.influence, [DEFAULT_INFLUENCE, DEFAULT_INFLUENCE, 0.2])
    spec = WorldSpec.model_validate({"spheres": [{"center": [0, 0], "radius": 1.0}]})
    assert spec.spheres[0].influence is None
    built = World.from_dict(spec.model_dump(exclude_none=True))
    assert built.spheres[0].influence == DEFAULT_INFLUENCE
    # The shipped world keeps its own.
    np.testing.assert_array_equal(planners.load_world("sphereworld").influence, [1.0] * 4)


def test_the_new_shapes_round_trip_through_the_world_format() -> None:
    vertices, triangles = u_mesh()
    data = {
        "spheres": [{"center": [0.1, 0.2, 0.3], "radius": 0.05, "name": "s"}],
        "obstacles": [
            CONE,
            mesh(vertices, triangles, position=[0.2, 0.1, 0.0], orientation=[0, 0, 0.6, 0.8]),
            {"type": "plane", "coefficients": [0, 2, 0, 1], "position": [0, 1, 0], "name": "p"},
        ],
    }
    world = World.from_dict(data)
    written = world.to_dict(dim=3)
    again = World.from_dict(json.loads(json.dumps(written)))
    assert again.to_dict(dim=3) == written
    assert written["obstacles"][2] == {
        "type": "plane", "coefficients": [0.0, 1.0, 0.0, -0.5], "influence": DEFAULT_INFLUENCE,
        "name": "p",
    }  # fmt: skip
    assert written["obstacles"][1]["triangles"] == triangles.tolist()
    rng = np.random.default_rng(10)
    for p in rng.uniform(-1, 1, (100, 3)):
        np.testing.assert_allclose(
            again.clearance(p).distance, world.clearance(p).distance, rtol=0, atol=1e-12
        )


# --- viewer and service ----------------------------------------------------------------------


def _unpacked(ext: Any, dtype: type) -> NDArray[Any]:
    assert isinstance(ext, umsgpack.Ext)
    return np.frombuffer(ext.data, dtype=dtype).reshape(-1, 3)


def test_the_viewer_draws_cones_meshes_and_planes(tmp_path: Path) -> None:
    vertices, triangles = u_mesh()
    plane = {"type": "plane", "coefficients": [0.0, 0.6, 0.8, 0.1]}
    world = World.from_dict(
        {
            "spheres": [],
            "obstacles": [CONE, mesh(vertices, triangles, position=[0.4, 0.4, 0.1]), plane],
        }
    )
    robot = panda("capsules")
    page = export_html(tmp_path / "shapes.html", robot, world, [0.4, 0, 0.5], READY[None, :])
    commands = scene_commands(page.read_text())
    objects = {
        c["path"]: c["object"]["geometries"][0]
        for c in commands
        if c["type"] == "set_object" and c["object"].get("geometries")
    }
    transforms = {
        c["path"]: np.asarray(c["matrix"], dtype=float).reshape(4, 4).T
        for c in commands
        if c["type"] == "set_transform"
    }
    base = "/meshcat/armplan/world"
    for i, solid in enumerate(world.solids):
        pose = transforms[f"{base}/solid_{i}"]
        np.testing.assert_allclose(pose[:3, :3], solid.rotation, atol=1e-6)
        np.testing.assert_allclose(pose[:3, 3], solid.position, atol=1e-6)
    cone = objects[f"{base}/solid_0/shaft"]
    assert (cone["type"], cone["radiusTop"], cone["radiusBottom"], cone["height"]) == (
        "CylinderGeometry", 0.0, 0.1, 0.3,
    )  # fmt: skip
    # three.js's cylinder runs along y, its top at +y: the apex is at +z of the cone's frame.
    apex = (transforms[f"{base}/solid_0"] @ transforms[f"{base}/solid_0/shaft"])[:3, 1]
    np.testing.assert_allclose(apex, world.solids[0].rotation[:, 2], atol=1e-6)
    surface = objects[f"{base}/solid_1/shape"]
    assert surface["type"] == "BufferGeometry"
    np.testing.assert_allclose(
        _unpacked(surface["data"]["attributes"]["position"]["array"], np.float32),
        vertices,
        atol=1e-6,
    )
    np.testing.assert_array_equal(
        _unpacked(surface["data"]["index"]["array"], np.uint32), triangles
    )
    sheet = objects[f"{base}/solid_2/shape"]
    assert (sheet["type"], sheet["width"], sheet["height"], sheet["depth"]) == (
        "BoxGeometry", PLANE_EXTENT, PLANE_EXTENT, PLANE_THICKNESS,
    )  # fmt: skip
    np.testing.assert_allclose(world.solids[2].rotation[:, 2], [0.0, 0.6, 0.8], atol=1e-12)


def test_a_planned_path_among_a_cone_a_mesh_and_a_plane_is_clear_independently() -> None:
    definitions = schemas()["request"]["$defs"]
    assert {"ConeSpec", "MeshSpec", "PlaneSpec"} <= set(definitions)
    assert definitions["MeshSpec"]["properties"]["triangles"]["maxItems"] == MAX_MESH_TRIANGLES
    vertices, triangles = u_mesh(depth=0.3)
    obstacles = [
        {"type": "cone", "radius": 0.08, "length": 0.25, "position": [0.45, -0.35, 0.3],
         "name": "cone"},
        mesh(vertices, triangles, position=[0.404, 0.509, 0.104], rpy=[0.0, 0.0, 1.571], name="u"),
        {"type": "plane", "coefficients": [0.0, 0.0, 1.0, 0.05], "name": "floor"},
    ]  # fmt: skip
    goal = [0.9, 0.3, 0.0, -1.6, 0.0, 1.9, 0.8]  # the hand in the U's hollow
    request = {
        "robot": "panda",
        "planner": "rrtconnect",
        "start": READY.tolist(),
        "goal": {"configuration": goal},
        "seed": 3,
        "world": {"obstacles": obstacles},
    }
    executor = PlanExecutor("test-world-shapes")
    reply = executor.plan(json.dumps(request).encode())
    assert reply.goal_reached, reply.reason
    path = reply.array("path")
    np.testing.assert_allclose(path[-1], goal, atol=1e-9)
    check = CL.ClearanceChecker(
        CL.panda_files("meshes", 0.0),
        obstacles=[independent(o, o["name"]) for o in obstacles],
    )
    dense = check.inspect(path, max_step=0.002)
    assert dense.clear and dense.min_distance > 0.0, dense
    # The reply's clearance at each point is the smallest of the independent obstacle rows
    # and the problem's own self rows there.
    problem = executor.problem(parse_request(json.dumps(request).encode()))
    scene: robots.BodyScene = problem.protection.scene  # type: ignore[attr-defined]
    for q, reported in zip(path, reply.array("clearance"), strict=True):
        obstacles_only = float(check.distances(q)[check.n_self :].min())
        own = scene.at(q).distance
        assert float(own[: scene.n_obstacle_pairs].min()) == pytest.approx(obstacles_only, abs=1e-6)
        assert reported == pytest.approx(float(own.min()), abs=1e-9)
    # The CLF-CBF planner's compiled whole-body rows keep the tool 1 cm off the cone's side.
    near_cone = {**request, "planner": "clfcbf", "goal": [0.45, -0.2, 0.2], "nb_steps": 3000}
    reply = executor.plan(json.dumps(near_cone).encode())
    assert reply.goal_reached and reply.planner == "clfcbf", reply.reason
    dense = check.inspect(reply.array("path"), max_step=0.002)
    assert dense.clear and dense.min_distance > 0.0, dense
    assert dense.worst_pair[1] == "cone"
