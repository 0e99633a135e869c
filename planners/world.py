"""Worlds: spheres, boxes, capsules, cylinders, cones, triangle meshes and planes; coal distances.

World file format (JSON)::

    {"spheres": [{"center": [x, y(, z)], "radius": r, "influence": d, "name": "..."}, ...],
     "obstacles": [{"type": "box", "size": [sx, sy, sz], "position": [x, y, z],
                    "orientation": [qx, qy, qz, qw], "influence": d, "name": "..."},
                   {"type": "capsule" | "cylinder" | "cone", "radius": r, "length": l, ...},
                   {"type": "sphere", "radius": r, "position": [...], "hollow": false, ...},
                   {"type": "mesh", "vertices": [[x, y, z], ...], "triangles": [[i, j, k], ...],
                    "position": [...], "orientation": [...], ...},
                   {"type": "plane", "coefficients": [a, b, c, d], ...}],
     "goals": [...], "starts": [...], "theta_starts": [...]}

Lengths in [m]. ``size`` holds a box's full side lengths; a capsule's, cylinder's or cone's
``length`` is its axis length along the local z axis (a capsule adds hemispheres of ``radius``
at both ends). A cone is centered on the middle of its axis, as coal's, FCL's and MoveIt's
(``shape_msgs/SolidPrimitive``: every primitive's bounding box is centered on its origin): its
base, a disc of ``radius``, lies at ``z = -length / 2`` and its apex at ``z = +length / 2``
(MoveIt's cone ``dimensions`` are ``[height, radius]``: ``length`` is the height). The pose is
``position`` (default the origin) and either ``orientation``, a unit quaternion in (x, y, z, w)
order, or ``rpy``, roll-pitch-yaw angles [rad] about the fixed x, y, z axes
(``R = Rz(yaw) Ry(pitch) Rx(roll)``); the default is no rotation. ``spheres`` alone is the
original format and keeps working; ``"type": "sphere"`` entries join ``spheres``.

A **mesh** is a triangle surface given by its ``vertices`` (in its own frame, [m]) and
``triangles`` (three vertex indices each, from 0), exactly as given: it is not replaced by its
convex hull, so a non-convex mesh (an L, a U, a shelf) keeps its hollows. As MoveIt's (FCL's)
meshes, it is a surface, not a solid: a body near it is at the distance of its nearest
triangle, a body crossing a triangle is at a negative distance (coal's penetration depth into
that flat triangle), and a body wholly inside a closed mesh touches no triangle and is clear. A
mesh holds at most :data:`MAX_MESH_VERTICES` vertices and :data:`MAX_MESH_TRIANGLES` triangles,
a world at most :data:`MAX_WORLD_TRIANGLES` triangles in all; every vertex is finite and every
triangle has three vertices in range that are not collinear.

A **plane** is MoveIt's ``shape_msgs/Plane``: the points ``a x + b y + c z + d = 0`` of its
frame (the world's, unless a pose is given: then ``position`` and ``orientation`` or ``rpy``
place the frame whose plane that is). As FCL's and coal's plane (``coal.Plane``), it is
two-sided and thin: a body's distance to it is the distance of its nearest point to the plane,
``|n·p + d| / |n|`` minus a sphere's radius, and negative only while the body crosses it; a
body on either side is clear. It is kept as a :class:`Solid` whose frame has the plane as its
``z = 0`` plane: ``position`` is the foot of the world origin on the plane, the rotation's z axis
the unit normal ``(a, b, c) / |(a, b, c)|``; written back, its coefficients are that unit normal
and ``d / |(a, b, c)|``.

Every obstacle may have a ``name``, 1 to :data:`MAX_NAME_LENGTH` printable characters, unique
within its world: it names the obstacle in messages and rows (:meth:`World.label`) instead of
``sphere 1`` or ``box 0``. ``influence``, the distance below which an obstacle repels [m], is
:data:`DEFAULT_INFLUENCE` when omitted.

Whole-body rows (:mod:`planners.protection`) take an obstacle's :meth:`Solid.pieces`: its one
coal shape, or, for a mesh, its flat convex pieces (one per triangle, or one per convex polygon
that coplanar triangles tile, :meth:`Solid.piece_corners`), one row per body and piece, all
named as the mesh. A mesh is not one row: the compiled sampling checks
(``include/armplan/sampling.hpp``) read a row's distance from coal's collision query with a
security margin, whose lower bound on a triangle mesh (``coal.BVHModelOBBRSS``) is the distance
of the first triangle it finds within the margin, not of the nearest one, and would certify a
motion past a nearer triangle. The tool point's distances (:class:`DistanceField`) take the
mesh whole, as a ``coal.BVHModelOBBRSS`` (coal's distance query visits every triangle it needs).
"""

from __future__ import annotations

import json
import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from functools import cached_property
from importlib import resources
from pathlib import Path
from typing import Any, Final

import coal
import numpy as np
import pinocchio as pin
from numpy.typing import ArrayLike, NDArray

from planners.exceptions import UnknownWorldError, WorldFormatError
from planners.world_caps import DEFAULT_INFLUENCE as DEFAULT_INFLUENCE
from planners.world_caps import MAX_MESH_TRIANGLES as MAX_MESH_TRIANGLES
from planners.world_caps import MAX_MESH_VERTICES as MAX_MESH_VERTICES
from planners.world_caps import MAX_NAME_LENGTH as MAX_NAME_LENGTH
from planners.world_caps import MAX_WORLD_TRIANGLES as MAX_WORLD_TRIANGLES
from planners.world_caps import shipped_worlds as shipped_worlds

FloatArray = NDArray[np.float64]
IndexArray = NDArray[np.int64]

COLLINEAR_TOLERANCE: Final = 1e-12
"""A triangle is degenerate when twice its area is at most this times its longest edge
squared (its vertices collinear, or two of them the same point)."""
COPLANAR_TOLERANCE: Final = 1e-9
"""How far [m] a mesh's vertex may be from a plane, or from a polygon's side, for the triangles
to make one flat piece of the whole-body rows (:meth:`Solid.piece_corners`)."""


def _point3(values: ArrayLike, name: str) -> FloatArray:
    arr = np.asarray(values, dtype=float).reshape(-1)
    if arr.size not in (2, 3):
        raise WorldFormatError(f"{name} must have 2 or 3 values, got {arr.size}", name)
    if not np.all(np.isfinite(arr)):
        raise WorldFormatError(f"{name} must be finite numbers, got {arr.tolist()}", name)
    out = np.zeros(3)
    out[: arr.size] = arr
    return out


def _check_name(name: object) -> None:
    """Refuse a name that is not 1 to :data:`MAX_NAME_LENGTH` printable characters."""
    if name is None:
        return
    if not (isinstance(name, str) and 1 <= len(name) <= MAX_NAME_LENGTH and name.isprintable()):
        raise WorldFormatError(
            f"name = {name!r} is not allowed; name must be a string of 1 to {MAX_NAME_LENGTH} "
            "printable characters",
            "name",
        )


@dataclass(frozen=True)
class Sphere:
    """A spherical obstacle.

    Attributes:
        center: Center, shape (3,) [m].
        radius: Radius [m]; negative for a hollow sphere whose inside is free space.
        influence: Distance below which the sphere repels [m].
        name: Its name in messages (:meth:`World.label`), or ``None``.
    """

    center: FloatArray
    radius: float
    influence: float = DEFAULT_INFLUENCE
    name: str | None = None

    def __post_init__(self) -> None:
        if not (math.isfinite(self.radius) and self.radius != 0.0):
            raise WorldFormatError(
                f"radius = {self.radius!r} is not allowed; radius must be a finite non-zero "
                "number (negative for a hollow sphere)",
                "radius",
            )
        if not (math.isfinite(self.influence) and self.influence > 0.0):
            raise WorldFormatError(
                f"influence = {self.influence!r} is not allowed; influence must be a finite "
                "number > 0",
                "influence",
            )
        _check_name(self.name)
        self.center.setflags(write=False)

    @property
    def hollow(self) -> bool:
        """Whether the robot lives inside this sphere."""
        return self.radius < 0.0

    def shape(self) -> coal.Sphere:
        """The coal sphere of radius ``|radius|``."""
        return coal.Sphere(abs(self.radius))

    def placement(self) -> pin.SE3:
        """Pose of the sphere's frame in the world (no rotation)."""
        return pin.SE3(np.eye(3), np.array(self.center))

    def to_dict(self, dim: int = 2) -> dict[str, Any]:
        """The sphere in the world file format, with ``dim`` center coordinates."""
        out: dict[str, Any] = {
            "center": self.center[:dim].tolist(),
            "radius": self.radius,
            "influence": self.influence,
        }
        if self.name is not None:
            out["name"] = self.name
        return out


SOLID_KINDS = ("box", "capsule", "cylinder", "cone", "mesh", "plane")
"""Shapes of :class:`Solid`."""
_AXIAL_KINDS = ("capsule", "cylinder", "cone")
"""The solids of a radius and an axis length."""


def _finite_positive(value: float, name: str) -> None:
    if not (math.isfinite(value) and value > 0.0):
        raise WorldFormatError(
            f"{name} = {value!r} is not allowed; {name} must be a finite number > 0", name
        )


def _check_mesh(vertices: FloatArray | None, triangles: IndexArray | None) -> None:
    """Refuse mesh arrays of the wrong shape, above the caps, or with a bad vertex or triangle.

    Raises:
        WorldFormatError: Naming ``vertices``, ``vertices[i]``, ``triangles`` or
            ``triangles[k]``.
    """
    if vertices is None or vertices.ndim != 2 or vertices.shape[1] != 3 or len(vertices) < 3:
        raise WorldFormatError(
            "vertices must be a list of at least 3 points [x, y, z] [m]", "vertices"
        )
    if len(vertices) > MAX_MESH_VERTICES:
        raise WorldFormatError(
            f"vertices holds {len(vertices)} vertices, above the cap of {MAX_MESH_VERTICES} "
            "vertices per mesh",
            "vertices",
        )
    bad = np.flatnonzero(~np.all(np.isfinite(vertices), axis=1))
    if bad.size:
        i = int(bad[0])
        raise WorldFormatError(
            f"vertices[{i}] must be finite numbers, got {vertices[i].tolist()}", f"vertices[{i}]"
        )
    if (
        triangles is None
        or triangles.ndim != 2
        or triangles.shape[1] != 3
        or len(triangles) < 1
        or triangles.dtype.kind not in "iu"
    ):
        raise WorldFormatError(
            "triangles must be a list of at least one triangle [i, j, k] of vertex indices "
            "(integers)",
            "triangles",
        )
    if len(triangles) > MAX_MESH_TRIANGLES:
        raise WorldFormatError(
            f"triangles holds {len(triangles)} triangles, above the cap of "
            f"{MAX_MESH_TRIANGLES} triangles per mesh",
            "triangles",
        )
    bad = np.flatnonzero(np.any((triangles < 0) | (triangles >= len(vertices)), axis=1))
    if bad.size:
        k = int(bad[0])
        raise WorldFormatError(
            f"triangles[{k}] = {triangles[k].tolist()} is not allowed; vertex indices must be "
            f"in 0 … {len(vertices) - 1}",
            f"triangles[{k}]",
        )
    a, b, c = (vertices[triangles[:, j]] for j in range(3))
    twice_area = np.linalg.norm(np.cross(b - a, c - a), axis=1)
    longest = np.max(
        [np.sum((b - a) ** 2, axis=1), np.sum((c - a) ** 2, axis=1), np.sum((c - b) ** 2, axis=1)],
        axis=0,
    )
    bad = np.flatnonzero(~(twice_area > COLLINEAR_TOLERANCE * longest) | (longest == 0.0))
    if bad.size:
        k = int(bad[0])
        raise WorldFormatError(
            f"triangles[{k}] = {triangles[k].tolist()} is not allowed; it is degenerate: a "
            "triangle needs three distinct vertices that are not collinear",
            f"triangles[{k}]",
        )


def _flat_convex(corners: FloatArray) -> coal.Convex:
    """A flat convex polygon as a two-faced ``coal.Convex`` of its corners (k, 3) [m], in order.

    coal answers no distance query between a ``coal.TriangleP`` and a shape (a sphere, a convex
    mesh: the robot's bodies); a flat convex polytope of the same points gives the same
    distances, signed ones included, as its triangles inside a ``coal.BVHModelOBBRSS``.
    """
    points = coal.StdVec_Vec3s()
    for corner in corners:
        points.append(np.array(corner, dtype=np.float64))
    faces = coal.StdVec_Triangle()
    for i in range(1, len(corners) - 1):
        faces.append(coal.Triangle(0, i, i + 1))
        faces.append(coal.Triangle(0, i + 1, i))
    return coal.Convex(points, faces)


def _hull_2d(points: FloatArray) -> list[int]:
    """Indices of the convex hull's corners of 2-D points (n, 2), counter-clockwise."""
    order = sorted(range(len(points)), key=lambda i: (points[i, 0], points[i, 1]))

    def turn(o: int, a: int, b: int) -> float:
        (ox, oy), (ax, ay), (bx, by) = points[o], points[a], points[b]
        return float((ax - ox) * (by - oy) - (ay - oy) * (bx - ox))

    lower: list[int] = []
    upper: list[int] = []
    for chain, sequence in ((lower, order), (upper, order[::-1])):
        for i in sequence:
            while len(chain) >= 2 and turn(chain[-2], chain[-1], i) <= 0.0:
                chain.pop()
            chain.append(i)
    return lower[:-1] + upper[:-1]


def _covers_hull(flat: FloatArray, triangles: list[tuple[int, int, int]]) -> list[int] | None:
    """The hull's corners (counter-clockwise) if coplanar triangles tile their convex hull.

    The triangles, oriented counter-clockwise in the plane, tile the hull exactly once when
    the edges that do not cancel (an edge and its reverse cancel) each lie once on the hull's
    boundary, counter-clockwise, and add up to its perimeter: the sum of the triangles'
    boundaries is then the hull's boundary, so every point inside the hull is covered by
    exactly one triangle (its winding number).

    Args:
        flat: The vertices' coordinates in the plane, (m, 2) [m].
        triangles: Vertex indices of the triangles.

    Returns:
        Indices of the hull's corners, or ``None`` when the test fails.
    """
    net: dict[tuple[int, int], int] = {}
    for tri in triangles:
        a, b, c = tri
        (ax, ay), (bx, by), (cx, cy) = flat[a], flat[b], flat[c]
        if (bx - ax) * (cy - ay) - (by - ay) * (cx - ax) < 0.0:
            b, c = c, b
        for i, j in ((a, b), (b, c), (c, a)):
            key, step = ((i, j), 1) if i < j else ((j, i), -1)
            net[key] = net.get(key, 0) + step
    used = sorted({v for tri in triangles for v in tri})
    corners = [used[k] for k in _hull_2d(flat[used])]
    ring = [(flat[corners[k]], flat[corners[(k + 1) % len(corners)]]) for k in range(len(corners))]
    perimeter = sum(float(np.linalg.norm(b - a)) for a, b in ring)
    length = 0.0
    for (i, j), count in net.items():
        if count == 0:
            continue
        if abs(count) > 1:
            return None
        start, end = (flat[i], flat[j]) if count > 0 else (flat[j], flat[i])
        if not any(_on_side(start, end, a, b) for a, b in ring):
            return None
        length += float(np.linalg.norm(end - start))
    if abs(length - perimeter) > COPLANAR_TOLERANCE * max(1.0, len(net)):
        return None
    return corners


def _on_side(start: FloatArray, end: FloatArray, a: FloatArray, b: FloatArray) -> bool:
    """Whether the segment start → end lies on the segment a → b, in its direction (2-D)."""
    side = b - a
    span = float(side @ side)
    if not (end - start) @ side > 0.0:
        return False
    for point in (start, end):
        t = float((point - a) @ side) / span
        if not -1e-12 <= t <= 1.0 + 1e-12:
            return False
        if float(np.linalg.norm(point - a - t * side)) > COPLANAR_TOLERANCE:
            return False
    return True


def _mesh_pieces(vertices: FloatArray, triangles: IndexArray) -> tuple[FloatArray, ...]:
    """The corners of a mesh's flat convex pieces, each (k, 3) [m] in the mesh's frame.

    Triangles that share edges and lie in one plane (every vertex within
    :data:`COPLANAR_TOLERANCE` of the first one's plane) and tile their convex hull exactly
    (:func:`_covers_hull`) make one piece, that hull (a box's face of two triangles, a wall of
    many); every other triangle is a piece of its own. The pieces cover the same points as the
    triangles.
    """
    tris = [(int(a), int(b), int(c)) for a, b, c in triangles.tolist()]
    edges: dict[tuple[int, int], list[int]] = {}
    for k, (a, b, c) in enumerate(tris):
        for i, j in ((a, b), (b, c), (c, a)):
            edges.setdefault((min(i, j), max(i, j)), []).append(k)
    corners = vertices[triangles]
    normals = np.cross(corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0])
    normals /= np.linalg.norm(normals, axis=1)[:, None]
    seen = np.zeros(len(tris), dtype=bool)
    pieces: list[FloatArray] = []
    for seed in range(len(tris)):
        if seen[seed]:
            continue
        seen[seed] = True
        normal, origin = normals[seed], corners[seed, 0]
        group, queue = [seed], [seed]
        while queue:
            k = queue.pop()
            a, b, c = tris[k]
            for i, j in ((a, b), (b, c), (c, a)):
                for other in edges[(min(i, j), max(i, j))]:
                    if seen[other]:
                        continue
                    if np.all(np.abs((corners[other] - origin) @ normal) <= COPLANAR_TOLERANCE):
                        seen[other] = True
                        group.append(other)
                        queue.append(other)
        if len(group) > 1:
            u = corners[seed, 1] - corners[seed, 0]
            u /= np.linalg.norm(u)
            v = np.cross(normal, u)
            flat = (vertices - origin) @ np.stack([u, v], axis=1)
            hull = _covers_hull(flat, [tris[k] for k in group])
            if hull is not None:
                pieces.append(vertices[hull])
                continue
        pieces.extend(corners[k] for k in group)
    return tuple(pieces)


def _z_to(normal: FloatArray) -> FloatArray:
    """A rotation whose z axis is the unit vector ``normal`` (the shortest turn from z)."""
    quat = pin.Quaternion.FromTwoVectors(np.array([0.0, 0.0, 1.0]), normal)
    rotation = np.array(quat.toRotationMatrix(), dtype=float)
    rotation[:, 2] = normal  # the same to the last bit, so that the coefficients read back
    return rotation


@dataclass(frozen=True)
class Solid:
    """A filled box, capsule, cylinder or cone, a triangle mesh, or a plane, with a pose.

    Attributes:
        kind: One of :data:`SOLID_KINDS`.
        size: Box: full side lengths (x, y, z) [m]; capsule, cylinder and cone: (radius,
            length) [m], the length along the local z axis; mesh and plane: empty.
        position: Origin of its frame in the world, shape (3,) [m]; a plane's is the foot of
            the world origin on it.
        rotation: Orientation in the world, a rotation matrix (3, 3); a plane's z axis is its
            unit normal.
        influence: Distance below which the solid repels [m].
        name: Its name in messages (:meth:`World.label`), or ``None``.
        vertices: A mesh's vertices in its frame, (m, 3) [m] (``None`` for other kinds).
        triangles: A mesh's triangles, three vertex indices each, (t, 3) (``None`` for other
            kinds).
    """

    kind: str
    size: tuple[float, ...]
    position: FloatArray
    rotation: FloatArray
    influence: float = DEFAULT_INFLUENCE
    name: str | None = None
    vertices: FloatArray | None = None
    triangles: IndexArray | None = None

    def __post_init__(self) -> None:
        if self.kind not in SOLID_KINDS:
            raise WorldFormatError(
                f"type = {self.kind!r} is not allowed; choose one of: sphere, "
                + ", ".join(SOLID_KINDS),
                "type",
            )
        want = {"box": 3, "mesh": 0, "plane": 0}.get(self.kind, 2)
        if len(self.size) != want:
            raise WorldFormatError(f"size must have {want} values, got {len(self.size)}", "size")
        names = ("size",) * 3 if self.kind == "box" else ("radius", "length")
        for value, name in zip(self.size, names, strict=False):
            _finite_positive(value, name)
        _finite_positive(self.influence, "influence")
        _check_name(self.name)
        rot = self.rotation
        if rot.shape != (3, 3) or not np.allclose(rot.T @ rot, np.eye(3), atol=1e-6):
            raise WorldFormatError("orientation must be a rotation", "orientation")
        if self.kind == "mesh":
            _check_mesh(self.vertices, self.triangles)
        elif self.vertices is not None or self.triangles is not None:
            raise WorldFormatError(
                f"vertices and triangles are only allowed for a mesh, not a {self.kind}",
                "vertices",
            )
        for array in (self.position, self.rotation, self.vertices, self.triangles):
            if array is not None:
                array.setflags(write=False)

    @classmethod
    def plane(
        cls,
        coefficients: ArrayLike,
        influence: float = DEFAULT_INFLUENCE,
        name: str | None = None,
    ) -> Solid:
        """The plane ``a x + b y + c z + d = 0`` of the world.

        Args:
            coefficients: ``[a, b, c, d]``, with ``(a, b, c)`` not zero ([m] for ``d`` over
                ``|(a, b, c)|``).
            influence: Distance below which it repels [m].
            name: Its name, or ``None``.

        Raises:
            WorldFormatError: Not 4 finite numbers, or a zero normal (field ``coefficients``).
        """
        values = np.asarray(coefficients, dtype=float).reshape(-1)
        if values.size != 4 or not np.all(np.isfinite(values)):
            raise WorldFormatError(
                f"coefficients must be 4 finite numbers [a, b, c, d], got {values.tolist()}",
                "coefficients",
            )
        norm = float(np.linalg.norm(values[:3]))
        if not norm > 0.0:
            raise WorldFormatError(
                f"coefficients = {values.tolist()} is not allowed; the normal (a, b, c) must "
                "not be zero",
                "coefficients",
            )
        normal = values[:3] / norm
        offset = float(values[3]) / norm
        return cls("plane", (), -offset * normal, _z_to(normal), influence, name)

    @property
    def coefficients(self) -> tuple[float, float, float, float]:
        """A plane's ``(a, b, c, d)``: its unit normal and ``d`` [m].

        Raises:
            WorldFormatError: The solid is not a plane.
        """
        if self.kind != "plane":
            raise WorldFormatError(f"a {self.kind} has no plane coefficients", "coefficients")
        normal = self.rotation[:, 2]
        a, b, c = (float(v) for v in normal)
        return a, b, c, -float(normal @ self.position)

    def shape(self) -> coal.CollisionGeometry:
        """The coal geometry in the solid's own frame (a mesh whole, as a BVH of triangles)."""
        if self.kind == "box":
            return coal.Box(*self.size)
        if self.kind == "capsule":
            return coal.Capsule(*self.size)
        if self.kind == "cylinder":
            return coal.Cylinder(*self.size)
        if self.kind == "cone":
            return coal.Cone(*self.size)
        if self.kind == "plane":
            return coal.Plane(np.array([0.0, 0.0, 1.0]), 0.0)
        assert self.vertices is not None and self.triangles is not None
        model = coal.BVHModelOBBRSS()
        model.beginModel(len(self.triangles), len(self.vertices))
        model.addVertices(np.array(self.vertices, dtype=np.float64))
        model.addTriangles(np.array(self.triangles, dtype=np.int64))
        model.endModel()
        return model

    def pieces(self) -> tuple[coal.CollisionGeometry, ...]:
        """The convex coal shapes whose rows stand for the solid, in its own frame.

        The solid's one :meth:`shape`, or, for a mesh, its flat convex pieces as two-faced
        ``coal.Convex`` polygons (:meth:`piece_corners`; see the module documentation for
        why a mesh is not one row).
        """
        if self.kind != "mesh":
            return (self.shape(),)
        return tuple(_flat_convex(corners) for corners in self.piece_corners)

    @cached_property
    def piece_corners(self) -> tuple[FloatArray, ...]:
        """A mesh's flat convex pieces, the corners of each in order, (k, 3) [m] in its frame.

        Coplanar triangles that tile a convex polygon exactly (a box's face of two triangles)
        make one piece, every other triangle is one: together they cover exactly the mesh's
        triangles (within :data:`COPLANAR_TOLERANCE`). Empty for other kinds.
        """
        if self.vertices is None or self.triangles is None:
            return ()
        return _mesh_pieces(self.vertices, self.triangles)

    def placement(self) -> pin.SE3:
        """Pose of the solid's frame in the world."""
        return pin.SE3(np.array(self.rotation), np.array(self.position))

    def to_dict(self) -> dict[str, Any]:
        """The solid in the world file format (orientation as a quaternion x, y, z, w)."""
        out: dict[str, Any] = {"type": self.kind}
        if self.kind == "plane":
            out.update(coefficients=list(self.coefficients), influence=self.influence)
        else:
            if self.kind == "box":
                out["size"] = list(self.size)
            elif self.kind == "mesh":
                assert self.vertices is not None and self.triangles is not None
                out.update(vertices=self.vertices.tolist(), triangles=self.triangles.tolist())
            else:
                out["radius"], out["length"] = self.size
            quat = pin.Quaternion(np.array(self.rotation)).coeffs()
            out.update(
                position=self.position.tolist(),
                orientation=[float(v) for v in quat],
                influence=self.influence,
            )
        if self.name is not None:
            out["name"] = self.name
        return out


def _rotation(data: dict[str, Any]) -> FloatArray:
    if "orientation" in data and "rpy" in data:
        raise WorldFormatError("give orientation or rpy, not both", "orientation")
    if "orientation" in data:
        quat = np.asarray(data["orientation"], dtype=float).reshape(-1)
        norm = float(np.linalg.norm(quat)) if quat.size == 4 else 0.0
        if not (np.all(np.isfinite(quat)) and abs(norm - 1.0) < 1e-6):
            raise WorldFormatError(
                f"orientation must be a unit quaternion [x, y, z, w], got {quat.tolist()}",
                "orientation",
            )
        x, y, z, w = quat
        return np.asarray(pin.Quaternion(w, x, y, z).toRotationMatrix(), dtype=float)
    if "rpy" in data:
        rpy = np.asarray(data["rpy"], dtype=float).reshape(-1)
        if rpy.size != 3 or not np.all(np.isfinite(rpy)):
            raise WorldFormatError(f"rpy must be 3 finite angles, got {rpy.tolist()}", "rpy")
        return np.asarray(pin.rpy.rpyToMatrix(*rpy), dtype=float)
    return np.eye(3)


def _vertices(raw: object) -> FloatArray:
    try:
        vertices = np.asarray(raw, dtype=float)
    except (TypeError, ValueError) as exc:
        raise WorldFormatError(
            "vertices must be a list of at least 3 points [x, y, z] [m]", "vertices"
        ) from exc
    return vertices


def _triangles(raw: object) -> IndexArray:
    try:
        triangles = np.asarray(raw)
    except (TypeError, ValueError) as exc:
        raise WorldFormatError(
            "triangles must be a list of at least one triangle [i, j, k] of vertex indices "
            "(integers)",
            "triangles",
        ) from exc
    if triangles.dtype.kind in "iu" and triangles.size:
        return triangles.astype(np.int64)
    return triangles


def _parse_obstacle(data: object) -> Sphere | Solid:
    if not isinstance(data, dict) or "type" not in data:
        raise WorldFormatError("must be an object with a type", "type")
    kind = data["type"]
    influence = float(data.get("influence", DEFAULT_INFLUENCE))
    name = data.get("name")
    where = data.get("position", data.get("center"))
    position = _point3(where if where is not None else (0.0, 0.0, 0.0), "position")
    if kind == "sphere":
        radius = float(data["radius"])
        _finite_positive(radius, "radius")
        hollow = data.get("hollow", False)
        return Sphere(position, -radius if hollow else radius, influence, name)
    rotation = _rotation(data)
    if kind == "plane":
        local = Solid.plane(data["coefficients"], influence, name)
        normal = rotation @ local.rotation[:, 2]
        offset = local.coefficients[3] - float(normal @ position)
        return Solid.plane([*normal, offset], influence, name)
    if kind == "mesh":
        vertices, triangles = _vertices(data["vertices"]), _triangles(data["triangles"])
        return Solid("mesh", (), position, rotation, influence, name, vertices, triangles)
    if kind == "box":
        size: tuple[float, ...] = tuple(float(v) for v in data["size"])
    elif kind in _AXIAL_KINDS:
        size = (float(data["radius"]), float(data["length"]))
    else:
        size = ()
    return Solid(str(kind), size, position, rotation, influence, name)


def _check_labels(entries: Sequence[tuple[str, str | None, str]]) -> None:
    """Refuse a name that is another obstacle's name or label.

    Args:
        entries: Per obstacle, its label when unnamed (e.g. ``box 0``), its name (or
            ``None``) and the path of its entry (e.g. ``obstacles[2]``).

    Raises:
        WorldFormatError: Naming ``<path>.name``.
    """
    taken = {label: (path, "label") for label, name, path in entries if name is None}
    for _, name, path in entries:
        if name is None:
            continue
        if name in taken:
            other, what = taken[name]
            raise WorldFormatError(
                f"{path}.name = {name!r} is not allowed; it is already the {what} of {other} "
                "(names must be unique within a world)",
                f"{path}.name",
            )
        taken[name] = (path, "name")


def _check_triangles(solids: Sequence[Solid]) -> None:
    """Refuse a world whose meshes hold more than :data:`MAX_WORLD_TRIANGLES` triangles."""
    count = sum(len(s.triangles) for s in solids if s.triangles is not None)
    if count > MAX_WORLD_TRIANGLES:
        raise WorldFormatError(
            f"obstacles hold {count} mesh triangles in all, above the cap of "
            f"{MAX_WORLD_TRIANGLES} triangles per world",
            "obstacles",
        )


@dataclass(frozen=True)
class Clearance:
    """Signed distances of one point to every sphere.

    Attributes:
        distance: Signed distance per sphere, shape (n,) [m]; negative in collision.
        gradient: Gradient of each distance w.r.t. the point, shape (n, 3).
    """

    distance: FloatArray
    gradient: FloatArray

    @property
    def minimum(self) -> float:
        """Smallest signed distance [m] (``inf`` in an empty world)."""
        return float(self.distance.min()) if self.distance.size else math.inf


@dataclass(frozen=True)
class CoalQuery:
    """The coal objects of a :class:`DistanceField`, for a compiled loop to use as they are.

    Attributes:
        point: The zero-radius sphere standing for the query point.
        shapes: One coal geometry per obstacle, spheres then solids (a mesh whole, as a BVH).
        transforms: The pose of each shape.
        sign: ``-1`` for a hollow sphere, else ``1``, (n,).
        centers: Centers of the spheres (the first obstacles), (m, 3) [m].
        request: The distance request (signed distances, GJK/EPA tolerances).
        result: The distance result every query writes into.
    """

    point: coal.Sphere
    shapes: tuple[coal.CollisionGeometry, ...]
    transforms: tuple[coal.Transform3s, ...]
    sign: FloatArray
    centers: FloatArray
    request: coal.DistanceRequest
    result: coal.DistanceResult


class DistanceField:
    """Signed distances from a point to spheres and solids, through coal.

    The coal shapes, transforms, distance functors (``coal.ComputeDistance``, one per
    obstacle) and request/result objects are built once and reused for every query; the result
    is cleared before each obstacle's query (coal's distance to a cone or a mesh starts from
    the result's last value: a BVH prunes the triangles farther than it, and a non-positive
    one ends the query at once).

    Attributes:
        needs_fresh_result: Whether the world has a cone or a mesh, whose distance a loop
            that reuses one coal result without clearing it (the compiled tool rows) would
            read wrong.
    """

    def __init__(self, spheres: tuple[Sphere, ...], solids: tuple[Solid, ...] = ()) -> None:
        self._point = coal.Sphere(0.0)
        self._point_tf = coal.Transform3s()
        shapes: list[coal.CollisionGeometry] = [coal.Sphere(abs(s.radius)) for s in spheres]
        shapes += [s.shape() for s in solids]
        tfs = [coal.Transform3s(np.eye(3), s.center) for s in spheres]
        tfs += [coal.Transform3s(s.rotation, s.position) for s in solids]
        self._shapes = shapes
        self._pairs = [
            (coal.ComputeDistance(self._point, shape), tf)
            for shape, tf in zip(shapes, tfs, strict=True)
        ]
        self._centers = [tuple(s.center.tolist()) for s in spheres]
        signs = [-1.0 if s.hollow else 1.0 for s in spheres] + [1.0] * len(solids)
        self._sign = np.array(signs)
        self._grad_sign = -self._sign[:, None]
        self._request = coal.DistanceRequest()
        self._request.enable_signed_distance = True
        self._request.gjk_tolerance = 1e-9
        self._request.epa_tolerance = 1e-9
        self._result = coal.DistanceResult()
        self.needs_fresh_result = any(s.kind in ("cone", "mesh") for s in solids)
        self.query = CoalQuery(
            self._point,
            tuple(shapes),
            tuple(tfs),
            self._sign,
            np.array([s.center for s in spheres], dtype=np.float64).reshape(-1, 3),
            self._request,
            self._result,
        )

    def clearance(self, point: FloatArray) -> Clearance:
        """Signed distance and gradient of ``point`` to every sphere, then every solid.

        A solid's distance is coal's signed distance to it (a mesh's: to its nearest
        triangle; a plane's: to the plane, on either side). A filled sphere's distance is
        coal's signed distance between a zero-radius sphere at the point and the sphere; a
        hollow sphere's is its negation. The gradient is minus
        coal's normal (which points from the point toward the sphere), times the same sign,
        and the zero vector at a sphere's center.

        Args:
            point: Position, shape (3,) [m].
        """
        n = len(self._pairs)
        dist = np.empty(n)
        grad = np.empty((n, 3))
        point_tf, request, res = self._point_tf, self._request, self._result
        point_tf.setTranslation(point)
        for i, (compute, tf) in enumerate(self._pairs):
            res.clear()
            dist[i] = compute(point_tf, tf, request, res)
            grad[i] = res.normal
        at = tuple(point.tolist())
        for i, center in enumerate(self._centers):
            if at == center:
                grad[i] = 0.0
        dist *= self._sign
        grad *= self._grad_sign
        return Clearance(dist, grad)


@dataclass(frozen=True)
class World:
    """Obstacles, and optionally the goals and starts that come with them.

    Attributes:
        spheres: The obstacles.
        goals: Named goal positions of the world file, shape (k, 3) [m].
        starts: Point-robot starts, shape (k, 3) [m].
        theta_starts: Two-link arm starts, shape (k, 2) [rad].
        name: Name of a shipped world, or ``custom``.
        solids: Boxes, capsules, cylinders, cones, meshes and planes; their distances follow
            the spheres'.

    Raises:
        WorldFormatError: Two obstacles of one name (or a name that is another obstacle's
            label), or meshes of more than :data:`MAX_WORLD_TRIANGLES` triangles in all.
    """

    spheres: tuple[Sphere, ...]
    goals: FloatArray = field(default_factory=lambda: np.zeros((0, 3)))
    starts: FloatArray = field(default_factory=lambda: np.zeros((0, 3)))
    theta_starts: FloatArray = field(default_factory=lambda: np.zeros((0, 2)))
    name: str = "custom"
    solids: tuple[Solid, ...] = ()

    def __post_init__(self) -> None:
        _check_labels(
            [(f"sphere {i}", s.name, f"spheres[{i}]") for i, s in enumerate(self.spheres)]
            + [(f"{s.kind} {k}", s.name, f"obstacles[{k}]") for k, s in enumerate(self.solids)]
        )
        _check_triangles(self.solids)
        object.__setattr__(self, "_field", DistanceField(self.spheres, self.solids))

    @property
    def influence(self) -> FloatArray:
        """Influence distance of every obstacle, spheres then solids, (n,) [m]."""
        values = [s.influence for s in self.spheres] + [s.influence for s in self.solids]
        return np.asarray(values, dtype=np.float64)

    def label(self, index: int) -> str:
        """How reasons name obstacle ``index``: its name, else e.g. ``sphere 1``, ``box 0``.

        Obstacles are indexed spheres first, then solids; a solid's number counts the solids.
        """
        if index < len(self.spheres):
            name = self.spheres[index].name
            return f"sphere {index}" if name is None else name
        solid = self.solids[index - len(self.spheres)]
        return f"{solid.kind} {index - len(self.spheres)}" if solid.name is None else solid.name

    @property
    def distance_field(self) -> DistanceField:
        """The coal distance queries of this world, built once."""
        field_: DistanceField = self.__dict__["_field"]
        return field_

    def clearance(self, point: FloatArray) -> Clearance:
        """Signed distances of ``point`` [m] to every sphere, with their gradients."""
        return self.distance_field.clearance(point)

    @classmethod
    def from_dict(cls, data: dict[str, Any], name: str = "custom") -> World:
        """A world from the world file format.

        The format has ``spheres`` and, optionally, ``obstacles``, ``goals``, ``starts`` and
        ``theta_starts`` (see the module documentation).

        Raises:
            WorldFormatError: A key is missing, a value has the wrong shape, a name is given
                twice, or a mesh is above its caps; the field names the entry (e.g.
                ``obstacles[2].triangles[7]``).
        """
        raw = data.get("spheres")
        if not isinstance(raw, list):
            raise WorldFormatError("spheres must be a list of spheres", "spheres")
        spheres = []
        sphere_paths = []
        for i, s in enumerate(raw):
            where = f"spheres[{i}]"
            if not isinstance(s, dict) or not {"center", "radius"} <= set(s):
                raise WorldFormatError(
                    f"{where} must be an object with center and radius (influence and name "
                    "optional)",
                    where,
                )
            try:
                spheres.append(
                    Sphere(
                        _point3(s["center"], "center"),
                        float(s["radius"]),
                        float(s.get("influence", DEFAULT_INFLUENCE)),
                        s.get("name"),
                    )
                )
                sphere_paths.append(where)
            except (TypeError, ValueError) as exc:
                raise WorldFormatError(f"{where}: {exc}", where) from exc
            except WorldFormatError as exc:
                raise WorldFormatError(f"{where}.{exc}", f"{where}.{exc.field}") from exc
        solids = []
        solid_paths = []
        raw_obstacles = data.get("obstacles", [])
        if not isinstance(raw_obstacles, list):
            raise WorldFormatError("obstacles must be a list of obstacles", "obstacles")
        for i, o in enumerate(raw_obstacles):
            where = f"obstacles[{i}]"
            try:
                parsed = _parse_obstacle(o)
            except (TypeError, ValueError, KeyError) as exc:
                raise WorldFormatError(f"{where}: {exc!r} is missing or wrong", where) from exc
            except WorldFormatError as exc:
                raise WorldFormatError(f"{where}.{exc}", f"{where}.{exc.field}") from exc
            if isinstance(parsed, Sphere):
                spheres.append(parsed)
                sphere_paths.append(where)
            else:
                solids.append(parsed)
                solid_paths.append(where)
        _check_labels(
            [(f"sphere {i}", s.name, sphere_paths[i]) for i, s in enumerate(spheres)]
            + [(f"{s.kind} {k}", s.name, solid_paths[k]) for k, s in enumerate(solids)]
        )
        try:
            goals = [_point3(g, f"goals[{i}]") for i, g in enumerate(data.get("goals", []))]
            starts = [_point3(p, f"starts[{i}]") for i, p in enumerate(data.get("starts", []))]
            thetas = np.asarray(data.get("theta_starts", []), dtype=float).reshape(-1, 2)
        except (TypeError, ValueError) as exc:
            raise WorldFormatError(f"goals, starts or theta_starts: {exc}", "goals") from exc
        return cls(
            spheres=tuple(spheres),
            goals=np.array(goals).reshape(-1, 3),
            starts=np.array(starts).reshape(-1, 3),
            theta_starts=thetas,
            name=name,
            solids=tuple(solids),
        )

    @classmethod
    def from_json(cls, path: Path) -> World:
        """A world from a JSON file in the world file format."""
        return cls.from_dict(json.loads(Path(path).read_text()), name=Path(path).stem)

    def to_dict(self, dim: int = 2) -> dict[str, Any]:
        """The world in the world file format, with ``dim`` coordinates per point."""
        out: dict[str, Any] = {
            "spheres": [s.to_dict(dim) for s in self.spheres],
            "goals": self.goals[:, :dim].tolist(),
            "starts": self.starts[:, :dim].tolist(),
            "theta_starts": self.theta_starts.tolist(),
        }
        if self.solids:
            out["obstacles"] = [s.to_dict() for s in self.solids]
        return out


def load_world(name: str) -> World:
    """Load a shipped world by name (e.g. ``sphereworld``).

    Raises:
        UnknownWorldError: No shipped world has that name.
    """
    known = shipped_worlds()
    if name not in known:
        raise UnknownWorldError(name, known)
    text = (resources.files("planners") / "worlds" / f"{name}.json").read_text()
    return World.from_dict(json.loads(text), name=name)
