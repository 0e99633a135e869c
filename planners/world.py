"""Sphere worlds: filled and hollow spheres whose signed distances come from coal."""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any

import coal
import numpy as np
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

    def to_dict(self, dim: int = 2) -> dict[str, Any]:
        """The sphere in the world file format, with ``dim`` center coordinates."""
        return {
            "center": self.center[:dim].tolist(),
            "radius": self.radius,
            "influence": self.influence,
        }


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


class DistanceField:
    """Signed distances from a point to a set of spheres, through coal.

    The coal shapes, transforms and request/result objects are built once and reused.
    """

    def __init__(self, spheres: tuple[Sphere, ...]) -> None:
        self._spheres = spheres
        self._point = coal.Sphere(0.0)
        self._point_tf = coal.Transform3s()
        self._shapes = [coal.Sphere(abs(s.radius)) for s in spheres]
        self._tfs = [coal.Transform3s(np.eye(3), s.center) for s in spheres]
        self._sign = np.array([-1.0 if s.hollow else 1.0 for s in spheres])
        self._request = coal.DistanceRequest()
        self._request.enable_signed_distance = True
        self._result = coal.DistanceResult()

    def clearance(self, point: FloatArray) -> Clearance:
        """Signed distance and gradient of ``point`` to every sphere.

        A filled sphere's distance is coal's signed distance between a zero-radius sphere at
        the point and the sphere; a hollow sphere's is its negation. The gradient is minus
        coal's normal (which points from the point toward the sphere), times the same sign,
        and the zero vector at a sphere's center.

        Args:
            point: Position, shape (3,) [m].
        """
        n = len(self._spheres)
        dist = np.empty(n)
        grad = np.empty((n, 3))
        self._point_tf.setTranslation(point)
        res = self._result
        for i, (shape, tf) in enumerate(zip(self._shapes, self._tfs, strict=True)):
            res.clear()
            dist[i] = coal.distance(self._point, self._point_tf, shape, tf, self._request, res)
            if np.array_equal(point, self._spheres[i].center):
                grad[i] = 0.0
            else:
                grad[i] = -res.normal
        dist *= self._sign
        grad *= self._sign[:, None]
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
    """

    spheres: tuple[Sphere, ...]
    goals: FloatArray = field(default_factory=lambda: np.zeros((0, 3)))
    starts: FloatArray = field(default_factory=lambda: np.zeros((0, 3)))
    theta_starts: FloatArray = field(default_factory=lambda: np.zeros((0, 2)))
    name: str = "custom"

    def __post_init__(self) -> None:
        object.__setattr__(self, "_field", DistanceField(self.spheres))

    def clearance(self, point: FloatArray) -> Clearance:
        """Signed distances of ``point`` [m] to every sphere, with their gradients."""
        field_: DistanceField = self.__dict__["_field"]
        return field_.clearance(point)

    @classmethod
    def from_dict(cls, data: dict[str, Any], name: str = "custom") -> World:
        """A world from the world file format.

        The format has ``spheres`` and, optionally, ``goals``, ``starts`` and ``theta_starts``.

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
        )

    @classmethod
    def from_json(cls, path: Path) -> World:
        """A world from a JSON file in the world file format."""
        return cls.from_dict(json.loads(Path(path).read_text()), name=Path(path).stem)

    def to_dict(self, dim: int = 2) -> dict[str, Any]:
        """The world in the world file format, with ``dim`` coordinates per point."""
        return {
            "spheres": [s.to_dict(dim) for s in self.spheres],
            "goals": self.goals[:, :dim].tolist(),
            "starts": self.starts[:, :dim].tolist(),
            "theta_starts": self.theta_starts.tolist(),
        }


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
