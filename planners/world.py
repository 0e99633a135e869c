"""Worlds: filled and hollow spheres, boxes, capsules and cylinders; signed distances by coal.

World file format (JSON)::

    {"spheres": [{"center": [x, y(, z)], "radius": r, "influence": d}, ...],
     "obstacles": [{"type": "box", "size": [sx, sy, sz], "position": [x, y, z],
                    "orientation": [qx, qy, qz, qw], "influence": d},
                   {"type": "capsule" | "cylinder", "radius": r, "length": l, ...},
                   {"type": "sphere", "radius": r, "position": [...], "hollow": false, ...}],
     "goals": [...], "starts": [...], "theta_starts": [...]}

Lengths in [m]. ``size`` holds a box's full side lengths; a capsule's or cylinder's ``length``
is its axis length along the local z axis (a capsule adds hemispheres of ``radius`` at both
ends). The pose is ``position`` (default the origin) and either ``orientation``, a unit
quaternion in (x, y, z, w) order, or ``rpy``, roll-pitch-yaw angles [rad] about the fixed x, y,
z axes (``R = Rz(yaw) Ry(pitch) Rx(roll)``); the default is no rotation. ``spheres`` alone is
the original format and keeps working; ``"type": "sphere"`` entries join ``spheres``.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any

import coal
import numpy as np
import pinocchio as pin
from numpy.typing import ArrayLike, NDArray

from planners.exceptions import UnknownWorldError, WorldFormatError

FloatArray = NDArray[np.float64]


def _point3(values: ArrayLike, name: str) -> FloatArray:
    arr = np.asarray(values, dtype=float).reshape(-1)
    if arr.size not in (2, 3):
        raise WorldFormatError(f"{name} must have 2 or 3 values, got {arr.size}", name)
    if not np.all(np.isfinite(arr)):
        raise WorldFormatError(f"{name} must be finite numbers, got {arr.tolist()}", name)
    out = np.zeros(3)
    out[: arr.size] = arr
    return out


@dataclass(frozen=True)
class Sphere:
    """A spherical obstacle.

    Attributes:
        center: Center, shape (3,) [m].
        radius: Radius [m]; negative for a hollow sphere whose inside is free space.
        influence: Distance below which the sphere repels [m].
    """

    center: FloatArray
    radius: float
    influence: float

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
        return {
            "center": self.center[:dim].tolist(),
            "radius": self.radius,
            "influence": self.influence,
        }


SOLID_KINDS = ("box", "capsule", "cylinder")
"""Shapes of :class:`Solid`."""


def _finite_positive(value: float, name: str) -> None:
    if not (math.isfinite(value) and value > 0.0):
        raise WorldFormatError(
            f"{name} = {value!r} is not allowed; {name} must be a finite number > 0", name
        )


@dataclass(frozen=True)
class Solid:
    """A filled box, capsule or cylinder with a pose.

    Attributes:
        kind: ``box``, ``capsule`` or ``cylinder``.
        size: Box: full side lengths (x, y, z) [m]; capsule and cylinder: (radius, length)
            [m], the length along the local z axis.
        position: Center in the world, shape (3,) [m].
        rotation: Orientation in the world, a rotation matrix (3, 3).
        influence: Distance below which the solid repels [m].
    """

    kind: str
    size: tuple[float, ...]
    position: FloatArray
    rotation: FloatArray
    influence: float

    def __post_init__(self) -> None:
        if self.kind not in SOLID_KINDS:
            raise WorldFormatError(
                f"type = {self.kind!r} is not allowed; choose one of: sphere, "
                + ", ".join(SOLID_KINDS),
                "type",
            )
        want = 3 if self.kind == "box" else 2
        if len(self.size) != want:
            raise WorldFormatError(f"size must have {want} values, got {len(self.size)}", "size")
        names = ("size",) * 3 if self.kind == "box" else ("radius", "length")
        for value, name in zip(self.size, names, strict=False):
            _finite_positive(value, name)
        _finite_positive(self.influence, "influence")
        rot = self.rotation
        if rot.shape != (3, 3) or not np.allclose(rot.T @ rot, np.eye(3), atol=1e-6):
            raise WorldFormatError("orientation must be a rotation", "orientation")
        self.position.setflags(write=False)
        self.rotation.setflags(write=False)

    def shape(self) -> coal.ShapeBase:
        """The coal shape in the solid's own frame."""
        if self.kind == "box":
            return coal.Box(*self.size)
        if self.kind == "capsule":
            return coal.Capsule(*self.size)
        return coal.Cylinder(*self.size)

    def placement(self) -> pin.SE3:
        """Pose of the solid's frame in the world."""
        return pin.SE3(np.array(self.rotation), np.array(self.position))

    def to_dict(self) -> dict[str, Any]:
        """The solid in the world file format (orientation as a quaternion x, y, z, w)."""
        quat = pin.Quaternion(np.array(self.rotation)).coeffs()
        out: dict[str, Any] = {"type": self.kind}
        if self.kind == "box":
            out["size"] = list(self.size)
        else:
            out["radius"], out["length"] = self.size
        out.update(
            position=self.position.tolist(),
            orientation=[float(v) for v in quat],
            influence=self.influence,
        )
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


def _parse_obstacle(data: object) -> Sphere | Solid:
    if not isinstance(data, dict) or "type" not in data or "influence" not in data:
        raise WorldFormatError("must be an object with type and influence", "type")
    kind = data["type"]
    where = data.get("position", data.get("center"))
    position = _point3(where if where is not None else (0.0, 0.0, 0.0), "position")
    influence = float(data["influence"])
    if kind == "sphere":
        radius = float(data["radius"])
        _finite_positive(radius, "radius")
        return Sphere(position, -radius if data.get("hollow", False) else radius, influence)
    if kind == "box":
        size: tuple[float, ...] = tuple(float(v) for v in data["size"])
    elif kind in SOLID_KINDS:
        size = (float(data["radius"]), float(data["length"]))
    else:
        size = ()
    return Solid(str(kind), size, position, _rotation(data), influence)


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
        shapes: One coal shape per obstacle, spheres then solids.
        transforms: The pose of each shape.
        sign: ``-1`` for a hollow sphere, else ``1``, (n,).
        centers: Centers of the spheres (the first obstacles), (m, 3) [m].
        request: The distance request (signed distances, GJK/EPA tolerances).
        result: The distance result every query writes into.
    """

    point: coal.Sphere
    shapes: tuple[coal.ShapeBase, ...]
    transforms: tuple[coal.Transform3s, ...]
    sign: FloatArray
    centers: FloatArray
    request: coal.DistanceRequest
    result: coal.DistanceResult


class DistanceField:
    """Signed distances from a point to spheres and solids, through coal.

    The coal shapes, transforms, distance functors (``coal.ComputeDistance``, one per
    obstacle) and request/result objects are built once and reused for every query.
    """

    def __init__(self, spheres: tuple[Sphere, ...], solids: tuple[Solid, ...] = ()) -> None:
        self._point = coal.Sphere(0.0)
        self._point_tf = coal.Transform3s()
        shapes: list[coal.ShapeBase] = [coal.Sphere(abs(s.radius)) for s in spheres]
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

        A solid's distance is coal's signed distance to it. A filled sphere's distance is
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
        solids: Boxes, capsules and cylinders; their distances follow the spheres'.
    """

    spheres: tuple[Sphere, ...]
    goals: FloatArray = field(default_factory=lambda: np.zeros((0, 3)))
    starts: FloatArray = field(default_factory=lambda: np.zeros((0, 3)))
    theta_starts: FloatArray = field(default_factory=lambda: np.zeros((0, 2)))
    name: str = "custom"
    solids: tuple[Solid, ...] = ()

    def __post_init__(self) -> None:
        object.__setattr__(self, "_field", DistanceField(self.spheres, self.solids))

    @property
    def influence(self) -> FloatArray:
        """Influence distance of every obstacle, spheres then solids, (n,) [m]."""
        values = [s.influence for s in self.spheres] + [s.influence for s in self.solids]
        return np.asarray(values, dtype=np.float64)

    def label(self, index: int) -> str:
        """How reasons name obstacle ``index`` (e.g. ``sphere 1``, ``box 0``)."""
        if index < len(self.spheres):
            return f"sphere {index}"
        return f"{self.solids[index - len(self.spheres)].kind} {index - len(self.spheres)}"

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
            WorldFormatError: A key is missing or a value has the wrong shape.
        """
        raw = data.get("spheres")
        if not isinstance(raw, list):
            raise WorldFormatError("spheres must be a list of spheres", "spheres")
        spheres = []
        for i, s in enumerate(raw):
            where = f"spheres[{i}]"
            if not isinstance(s, dict) or not {"center", "radius", "influence"} <= set(s):
                raise WorldFormatError(
                    f"{where} must be an object with center, radius and influence",
                    where,
                )
            try:
                spheres.append(
                    Sphere(
                        _point3(s["center"], "center"),
                        float(s["radius"]),
                        float(s["influence"]),
                    )
                )
            except (TypeError, ValueError) as exc:
                raise WorldFormatError(f"{where}: {exc}", where) from exc
            except WorldFormatError as exc:
                raise WorldFormatError(f"{where}.{exc}", f"{where}.{exc.field}") from exc
        solids = []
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
            else:
                solids.append(parsed)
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


def shipped_worlds() -> list[str]:
    """Names of the worlds that ship with armplan, sorted."""
    folder = resources.files("planners") / "worlds"
    return sorted(p.name[: -len(".json")] for p in folder.iterdir() if p.name.endswith(".json"))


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
