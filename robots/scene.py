"""Whole-body distances: every collision body of a robot against every obstacle and itself.

Filled obstacles are added to a copy of the robot's collision model (fixed to the universe), one
collision pair per (body, obstacle), then one collision pair per self pair (two bodies of the
robot, e.g. :attr:`robots.Robot.self_pairs`), and ``pin.computeDistances`` gives signed
distances, witness points and normals through coal. Meshes are replaced by their convex hulls so
that coal returns negative distances in penetration.

Rows are ordered:

1. filled obstacle rows, obstacle by obstacle and body by body within an obstacle: row
   ``j · n_bodies + i`` is body ``i`` against filled obstacle ``j``;
2. self rows, in the order the self pairs were given: body ``a`` against body ``b``;
3. enclosure rows, enclosure by enclosure and body by body.

A row of a body and an obstacle that the robot's collision rules allow
(:meth:`robots.Robot.allowed_bodies`) keeps its place but is left out of the checks: it is not
given to coal, and it reads :data:`UNCHECKED_DISTANCE` with zero points, normal and gradient
(:attr:`BodyScene.unchecked_rows` lists them), so that every row keeps its index.

coal has no shape for the inside of a sphere, so a hollow sphere (an enclosure the robot lives
in) is handled here in closed form: its clearance to a body is ``R − max_{x ∈ body} ||x − c||``.
The farthest point is exact for spheres and capsules (sphere-swept points), boxes and convex
meshes (vertices); a cylinder is taken as the capsule of the same radius over its axis, and any
other shape as the bounding sphere of its local AABB — both enclose the shape, so the clearance
is never over-estimated.

The gradient of a pair's distance with respect to the configuration is
``−nᵀ v₁(p₁) + nᵀ v₂(p₂)`` with ``v_k(p) = J_v − [p − o_k]× J_ω`` the velocity Jacobian of a
point ``p`` that moves with joint ``k``: ``n`` the unit normal from the first object (the body)
to the second (the obstacle, or the second body of a self pair), ``p₁``, ``p₂`` the witness
points on them and ``J`` the joint's Jacobian in ``LOCAL_WORLD_ALIGNED``. An obstacle and a body
fixed to the universe do not move (zero term).

Each step's rows (placements, coal distances, the results read into arrays, the enclosure rows
and the gradients) run in compiled code (``include/armplan/body_rows.hpp``, through
``robots/_scene.cpp``) on these same Pinocchio and coal objects; the compiled whole-body loops
of :mod:`planners.compiled` run the same code on the same objects.
"""

from __future__ import annotations

import math
import weakref
from collections.abc import Sequence
from dataclasses import dataclass
from importlib import import_module
from typing import Any

import coal
import numpy as np
import pinocchio as pin
from numpy.typing import NDArray

from robots.exceptions import ConfigurationError
from robots.robot import KinematicState, Robot

_scene: Any = import_module("robots._scene")
"""The compiled extension (loaded after coal and Pinocchio, whose libraries it links)."""

FloatArray = NDArray[np.float64]

GJK_TOLERANCE = 1e-9
"""GJK and EPA tolerance of every pair [m]: witness points precise enough for gradients."""
UNCHECKED_DISTANCE = 1e6
"""The distance a row left out of the checks reads [m] (an allowed collision): finite, so that
every loop takes it as a row, and beyond any influence, so that no barrier enforces it."""


@dataclass(frozen=True)
class ObstacleGeometry:
    """A filled obstacle as coal sees it.

    Attributes:
        name: Unique name of the obstacle.
        geometry: coal shape in its own frame.
        placement: Pose of the shape's frame in the world.
    """

    name: str
    geometry: coal.CollisionGeometry
    placement: pin.SE3


@dataclass(frozen=True)
class Enclosure:
    """A hollow sphere: free space inside, obstacle outside.

    Attributes:
        name: Unique name of the enclosure.
        center: Center in the world, shape (3,) [m].
        radius: Radius of the free space [m], > 0.
    """

    name: str
    center: FloatArray
    radius: float


@dataclass(frozen=True)
class BodyDistances:
    """Signed distances of every row of a :class:`BodyScene` at one configuration.

    Rows are ordered as the scene orders them: filled obstacle rows (obstacle by obstacle, body
    by body), then the self rows (two bodies of the robot), then the enclosure rows (enclosure
    by enclosure, body by body).

    Attributes:
        distance: Signed distance per pair, (n,) [m]; negative in penetration.
        gradient: d distance / d q per pair, (n, nv) [m/rad] or [m/m].
        body_point: Witness point on the body (the first body of a self pair), (n, 3) [m].
        obstacle_point: Witness point on the obstacle (the second body of a self pair),
            (n, 3) [m].
        normal: Unit normal from the body toward the obstacle (or the second body), (n, 3).
    """

    distance: FloatArray
    gradient: FloatArray
    body_point: FloatArray
    obstacle_point: FloatArray
    normal: FloatArray

    @property
    def minimum(self) -> float:
        """Smallest signed distance [m] (``inf`` without pairs)."""
        return float(self.distance.min()) if self.distance.size else math.inf


def _farthest_core(geometry: object) -> tuple[FloatArray, float]:
    """Points and swept radius whose swept hull encloses a shape, in the shape's frame."""
    if isinstance(geometry, coal.Sphere):
        return np.zeros((1, 3)), float(geometry.radius)
    if isinstance(geometry, coal.Capsule | coal.Cylinder):
        h = float(geometry.halfLength)
        return np.array([[0.0, 0.0, -h], [0.0, 0.0, h]]), float(geometry.radius)
    if isinstance(geometry, coal.Box):
        half = np.asarray(geometry.halfSide, dtype=float)
        signs = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)])
        return signs * half, 0.0
    if isinstance(geometry, coal.ConvexBase):
        return np.asarray(geometry.points(), dtype=float).reshape(-1, 3), 0.0
    shape: coal.CollisionGeometry = geometry
    shape.computeLocalAABB()
    return np.asarray(shape.aabb_center, dtype=float).reshape(1, 3), float(shape.aabb_radius)


def _checked_pairs(pairs: Sequence[tuple[int, int]], n_bodies: int) -> tuple[tuple[int, int], ...]:
    """``pairs`` as a tuple of int pairs, each of two bodies and none given twice.

    Raises:
        ConfigurationError: A pair names a body out of range, the same body twice, or a pair
            given before (in either order).
    """
    out: list[tuple[int, int]] = []
    seen: set[tuple[int, int]] = set()
    for pair in pairs:
        a, b = (int(k) for k in pair)
        if not (0 <= a < n_bodies and 0 <= b < n_bodies) or a == b:
            raise ConfigurationError(
                f"self pair {(a, b)!r}: it must name two different bodies of 0 … {n_bodies - 1}",
                "self_pairs",
            )
        key = (min(a, b), max(a, b))
        if key in seen:
            raise ConfigurationError(f"self pair {(a, b)!r} is given twice", "self_pairs")
        seen.add(key)
        out.append((a, b))
    return tuple(out)


@dataclass(frozen=True)
class SceneRows:
    """What the compiled rows read of a scene besides its Pinocchio objects.

    Attributes:
        row_joint: The joint of every row's (first) body, (n,) int64 (0: fixed to the
            universe).
        row_joint2: The joint of every self row's second body, (n,) int64; 0 for obstacle and
            enclosure rows (obstacles do not move).
        enclosure_center: Enclosure centers, (e, 3) [m].
        enclosure_radius: Enclosure radii, (e,) [m].
        core_points: Per body, the points whose swept hull encloses it, in its joint's frame,
            (k, 3) [m].
        core_radius: Per body, the swept radius of those points, (nb,) [m].
        unchecked: The rows left out of the checks (allowed collisions), sorted, (u,) int64.
    """

    row_joint: NDArray[np.int64]
    row_joint2: NDArray[np.int64]
    enclosure_center: FloatArray
    enclosure_radius: FloatArray
    core_points: tuple[FloatArray, ...]
    core_radius: FloatArray
    unchecked: NDArray[np.int64]


@dataclass(frozen=True)
class _BodyParts:
    """What every scene of a robot shares: its bodies, as geometry objects and as cores.

    Attributes:
        names: The collision bodies' names.
        objects: One Pinocchio geometry object per body, its mesh replaced by its convex hull.
        body_joint: Each body's joint, (nb,) int64.
        core_points: Per body, the points whose swept hull encloses it, in its joint's frame.
        core_radius: Per body, the swept radius of those points, (nb,) [m].
        pairs: The robot's own self pairs, checked.
    """

    names: tuple[str, ...]
    objects: tuple[pin.GeometryObject, ...]
    body_joint: NDArray[np.int64]
    core_points: tuple[FloatArray, ...]
    core_radius: FloatArray
    pairs: tuple[tuple[int, int], ...]

    @classmethod
    def of(cls, robot: Robot) -> _BodyParts:
        """The parts of ``robot``, built once per robot."""
        parts = _PARTS.get(robot)
        if parts is None:
            parts = _PARTS[robot] = cls._build(robot)
        return parts

    @classmethod
    def _build(cls, robot: Robot) -> _BodyParts:
        bodies = list(robot.collision_model.geometryObjects)
        shapes = robot.convex_geometries()
        cores = [_farthest_core(s) for s in shapes]
        core_points = tuple(
            np.ascontiguousarray(
                (np.asarray(b.placement.rotation) @ pts.T).T + np.asarray(b.placement.translation)
            )
            for b, (pts, _) in zip(bodies, cores, strict=True)
        )
        for points in core_points:
            points.setflags(write=False)
        return cls(
            names=tuple(str(g.name) for g in bodies),
            objects=tuple(
                pin.GeometryObject(b.name, b.parentJoint, b.placement, shape)
                for b, shape in zip(bodies, shapes, strict=True)
            ),
            body_joint=np.array([int(b.parentJoint) for b in bodies], dtype=np.int64),
            core_points=core_points,
            core_radius=np.array([r for _, r in cores], dtype=float),
            pairs=_checked_pairs(robot.self_pairs, len(bodies)),
        )


_PARTS: weakref.WeakKeyDictionary[Robot, _BodyParts] = weakref.WeakKeyDictionary()
"""The parts of the robots in use (a robot's bodies never change)."""


class BodyScene:
    """A robot's collision bodies, a set of obstacles and self pairs, built once, queried per step.

    Rows are ordered: first the filled obstacle rows (:attr:`n_obstacle_pairs`; row
    ``j · n_bodies + i`` is body ``i`` against obstacle ``j``), then the self rows
    (:attr:`n_self_pairs`, at :attr:`self_rows`, in the order of ``self_pairs``), then the
    enclosure rows (row ``n_obstacle_pairs + n_self_pairs + e · n_bodies + i`` is body ``i``
    against enclosure ``e``). The rows of a body and an obstacle (or enclosure) that the
    robot's collision rules allow are :attr:`unchecked_rows`: they read
    :data:`UNCHECKED_DISTANCE`, with zero points, normal and gradient.

    Args:
        robot: The robot; each query reads its data at a :class:`KinematicState` of it.
        obstacles: Filled obstacles.
        enclosures: Hollow spheres.
        self_pairs: Pairs ``(a, b)`` of the robot's collision bodies (indices into
            ``robot.collision_model.geometryObjects``) whose distance is a row, e.g.
            ``robot.self_pairs``; body ``a`` is the row's first object.

    Raises:
        ConfigurationError: An enclosure radius is not a finite number > 0, or a self pair
            names a body that does not exist, the same body twice, or a pair given before.
    """

    def __init__(
        self,
        robot: Robot,
        obstacles: Sequence[ObstacleGeometry] = (),
        enclosures: Sequence[Enclosure] = (),
        *,
        self_pairs: Sequence[tuple[int, int]] = (),
    ) -> None:
        self.robot = robot
        parts = _BodyParts.of(robot)
        self.body_names = parts.names
        self.obstacle_names = tuple(o.name for o in obstacles) + tuple(e.name for e in enclosures)
        nb, nf = len(parts.names), len(obstacles)
        self.n_bodies = nb
        pairs = parts.pairs if self_pairs is robot.self_pairs else _checked_pairs(self_pairs, nb)
        model = pin.GeometryModel()
        for body in parts.objects:
            model.addGeometryObject(body)
        for obs in obstacles:
            model.addGeometryObject(pin.GeometryObject(obs.name, 0, obs.placement, obs.geometry))
        body = np.arange(nb, dtype=np.int64)
        _scene.add_pairs(
            model,
            np.concatenate([np.tile(body, nf), np.array([a for a, _ in pairs], dtype=np.int64)]),
            np.concatenate([np.repeat(nb + np.arange(nf, dtype=np.int64), nb),
                            np.array([b for _, b in pairs], dtype=np.int64)]),
        )  # fmt: skip
        self.n_obstacle_pairs = nf * nb
        self._n_filled = nf
        self.n_self_pairs = len(pairs)
        self.self_pairs = pairs
        self.geometry_model = model
        # The compiled rows (body_rows.hpp) set every distance request: signed distances,
        # GJK_TOLERANCE, and the same initial guess before every call, so that a
        # configuration's distances never depend on the configurations before it.
        self.geometry_data = pin.GeometryData(model)
        for e in enclosures:
            if not (math.isfinite(e.radius) and e.radius > 0.0):
                raise ConfigurationError(
                    f"enclosure {e.name!r}: radius = {e.radius!r}; it must be a finite number > 0",
                    "radius",
                )
        body_joint = parts.body_joint
        first = np.array([a for a, _ in pairs], dtype=np.int64)
        second = np.array([b for _, b in pairs], dtype=np.int64)
        ne = len(enclosures)
        unchecked = [
            j * nb + i
            for j, obs in enumerate(obstacles)
            for i in sorted(robot.allowed_bodies(obs.name))
        ]
        unchecked += [
            nf * nb + len(pairs) + e * nb + i
            for e, enc in enumerate(enclosures)
            for i in sorted(robot.allowed_bodies(enc.name))
        ]
        self.rows = SceneRows(
            row_joint=np.concatenate(
                [np.tile(body_joint, nf), body_joint[first], np.tile(body_joint, ne)]
            ),
            row_joint2=np.concatenate(
                [np.zeros(nf * nb, dtype=np.int64), body_joint[second], np.zeros(ne * nb, np.int64)]
            ),
            enclosure_center=np.array([e.center for e in enclosures], dtype=float).reshape(-1, 3),
            enclosure_radius=np.array([e.radius for e in enclosures], dtype=float),
            core_points=parts.core_points,
            core_radius=parts.core_radius,
            unchecked=np.array(unchecked, dtype=np.int64),
        )
        self._compiled = _scene.BodyRows(self)

    gjk_tolerance = GJK_TOLERANCE
    """GJK and EPA tolerance of every pair's distance [m] (the compiled rows set it)."""
    unchecked_distance = UNCHECKED_DISTANCE
    """What a row left out of the checks reads [m] (the compiled rows write it)."""

    @property
    def unchecked_rows(self) -> NDArray[np.int64]:
        """The rows left out of the checks (allowed collisions), sorted."""
        return self.rows.unchecked

    @property
    def n_pairs(self) -> int:
        """Number of rows: obstacle, self and enclosure rows."""
        return int(self.rows.row_joint.size)

    @property
    def self_rows(self) -> slice:
        """The rows of the self pairs, a slice of the rows."""
        return slice(self.n_obstacle_pairs, self.n_obstacle_pairs + self.n_self_pairs)

    def is_self(self, row: int) -> bool:
        """Whether ``row`` is a self row (two bodies of the robot)."""
        return self.n_obstacle_pairs <= row < self.n_obstacle_pairs + self.n_self_pairs

    def pair_name(self, row: int) -> str:
        """``body / obstacle``, ``bodyA / bodyB`` or ``body / enclosure`` of a row.

        Raises:
            IndexError: ``row`` is not a row of the scene.
        """
        if not 0 <= row < self.n_pairs:
            raise IndexError(f"row {row} is not a row of the scene ({self.n_pairs} rows)")
        nb, nf = self.n_bodies, self.n_obstacle_pairs
        if row < nf:
            j, i = divmod(row, nb)
            return f"{self.body_names[i]} / {self.obstacle_names[j]}"
        if row < nf + self.n_self_pairs:
            a, b = self.self_pairs[row - nf]
            return f"{self.body_names[a]} / {self.body_names[b]}"
        e, i = divmod(row - nf - self.n_self_pairs, nb)
        return f"{self.body_names[i]} / {self.obstacle_names[self._n_filled + e]}"

    def distances(self, state: KinematicState) -> BodyDistances:
        """Every pair's distance at ``state``.

        Raises:
            robots.StaleStateError: The robot's data was updated after ``state``.
        """
        self.robot.require_current(state)
        n = self.n_pairs
        dist = np.empty(n)
        p1 = np.empty((n, 3))
        p2 = np.empty((n, 3))
        normal = np.empty((n, 3))
        gradient = np.empty((n, self.robot.nv))
        self._compiled.compute(dist, p1, p2, normal, gradient)
        return BodyDistances(dist, gradient, p1, p2, normal)

    def at(self, q: FloatArray) -> BodyDistances:
        """Every pair's distance at configuration ``q``."""
        return self.distances(self.robot.kinematics(q))
