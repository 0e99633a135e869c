"""An independent clearance check of a joint path: Pinocchio kinematics and coal distances.

Importable from any environment that has numpy, pinocchio and coal: it imports nothing of the
project, so that every planner's path, the project's and the peers', is judged by the same
code. The path is sampled so that no joint moves more than :data:`MAX_JOINT_STEP` between
samples; at every sample the signed distances of every collision body to every obstacle
(spheres, or the boxes, cylinders, capsules and spheres of a world in armplan's world file
format, read here by :func:`world_obstacles`), and of every self-collision pair the SRDF leaves
enabled (pairs on one joint and on adjacent joints left out), are computed by coal. Locked
joints (the Panda's fingers) are held at the values :class:`RobotFiles` gives.
"""

from __future__ import annotations

import enum
import functools
import importlib.metadata
import itertools
import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import coal
import numpy as np
import pinocchio as pin
from numpy.typing import ArrayLike, NDArray

MAX_JOINT_STEP = 0.002
"""Largest motion of any joint between two samples of a checked path [rad]."""
LIMIT_TOLERANCE = 1e-9
"""A sample this far past a joint limit still counts as inside [rad]."""
ERD_DISTRIBUTION = "example-robot-data"
"""Installed distribution that ships the Panda's URDF and SRDF."""
PANDA_FINGERS = ("panda_finger_joint1", "panda_finger_joint2")
"""The Panda's finger joints, locked (at 0 unless told)."""
PANDA_URDFS = {"meshes": "panda.urdf", "capsules": "panda_collision.urdf"}
"""example-robot-data's Panda URDF of each of armplan's collision models: its collision meshes
(checked as their convex hulls), or capsules and spheres."""
DENSE_JOINT_STEP = 0.005
"""Largest motion of any joint between two samples of :meth:`ClearanceChecker.inspect` [rad]."""


@dataclass(frozen=True)
class RobotFiles:
    """Where a robot's description comes from.

    Attributes:
        urdf: URDF file.
        package_dirs: Folders holding the packages of ``package://`` paths.
        srdf: SRDF file whose ``disable_collisions`` pairs are left out, or None.
        locked_joints: Joints fixed (e.g. a gripper's fingers).
        locked_values: The value of each locked joint [rad] or [m]; all 0 if empty.
    """

    urdf: Path
    package_dirs: tuple[Path, ...]
    srdf: Path | None
    locked_joints: tuple[str, ...] = ()
    locked_values: tuple[float, ...] = ()


@dataclass(frozen=True)
class Sphere:
    """A filled sphere obstacle.

    Attributes:
        center: Center (x, y, z) [m].
        radius: Radius [m].
    """

    center: tuple[float, float, float]
    radius: float


@dataclass(frozen=True)
class Obstacle:
    """A filled obstacle with a pose.

    Attributes:
        name: How a result names it.
        kind: ``box``, ``cylinder``, ``capsule`` or ``sphere``.
        size: Box: full side lengths (x, y, z) [m]; cylinder and capsule: (radius, length)
            [m], the length along the local z axis; sphere: (radius,) [m].
        position: Center (x, y, z) [m].
        rotation: Orientation, a rotation matrix (3, 3), row by row.
    """

    name: str
    kind: str
    size: tuple[float, ...]
    position: tuple[float, float, float]
    rotation: tuple[tuple[float, float, float], ...] = ((1, 0, 0), (0, 1, 0), (0, 0, 1))

    def shape(self) -> coal.ShapeBase:
        """The coal shape, in the obstacle's own frame."""
        if self.kind == "box":
            return coal.Box(*self.size)
        if self.kind == "cylinder":
            return coal.Cylinder(*self.size)
        if self.kind == "capsule":
            return coal.Capsule(*self.size)
        return coal.Sphere(self.size[0])

    def placement(self) -> pin.SE3:
        """Pose of the obstacle's frame in the world."""
        return pin.SE3(np.array(self.rotation, dtype=float), np.array(self.position, dtype=float))


def _world_rotation(item: Mapping[str, Any]) -> NDArray[np.float64]:
    """The rotation of an obstacle of the world file format: quaternion x, y, z, w or rpy."""
    if "orientation" in item:
        x, y, z, w = (float(v) for v in item["orientation"])
        norm = math.sqrt(x * x + y * y + z * z + w * w)
        if abs(norm - 1.0) > 1e-6:
            raise ValueError(f"orientation {[x, y, z, w]} is not a unit quaternion x, y, z, w")
        return np.asarray(pin.Quaternion(w, x, y, z).toRotationMatrix(), dtype=float)
    if "rpy" in item:
        roll, pitch, yaw = (float(v) for v in item["rpy"])
        return np.asarray(pin.rpy.rpyToMatrix(roll, pitch, yaw), dtype=float)
    return np.eye(3)


def world_obstacles(world: Mapping[str, Any], names: Sequence[str] = ()) -> tuple[Obstacle, ...]:
    """The obstacles of a world in armplan's world file format, read here on their own.

    ``spheres`` (``center``, ``radius``) come first, then ``obstacles`` in order: ``box``
    (``size``), ``cylinder`` and ``capsule`` (``radius``, ``length``) and ``sphere``
    (``radius``), each at ``position`` with ``orientation`` (x, y, z, w) or ``rpy``.

    Args:
        world: The world.
        names: A name per obstacle, in that order; ``<type> <index>`` if empty.

    Raises:
        ValueError: An obstacle of another type, a hollow sphere, or names of another count.
    """
    items = [
        {"type": "sphere", "radius": s["radius"], "position": s["center"]}
        for s in world.get("spheres", [])
    ] + list(world.get("obstacles", []))
    if names and len(names) != len(items):
        raise ValueError(f"{len(names)} names for {len(items)} obstacles")
    out = []
    for i, item in enumerate(items):
        kind = str(item["type"])
        if kind == "box":
            size = tuple(float(v) for v in item["size"])
        elif kind in ("cylinder", "capsule"):
            size = (float(item["radius"]), float(item["length"]))
        elif kind == "sphere" and not item.get("hollow", False) and float(item["radius"]) > 0:
            size = (float(item["radius"]),)
        else:
            raise ValueError(
                f"obstacle {i}: type {kind!r} is not checked; choose one of: box, cylinder, "
                "capsule, sphere (filled, radius > 0)"
            )
        where = [float(v) for v in item.get("position", (0.0, 0.0, 0.0))]
        x, y, z = [*where, 0.0][:3]
        rotation = _world_rotation(item)
        out.append(
            Obstacle(
                names[i] if names else f"{kind} {i}",
                kind,
                size,
                (x, y, z),
                tuple((float(a), float(b), float(c)) for a, b, c in rotation),
            )
        )
    return tuple(out)


@dataclass(frozen=True)
class Clearance:
    """Worst clearances of a sampled path.

    Attributes:
        obstacle: Smallest signed distance of any collision body to any sphere [m]
            (inf without spheres); negative inside.
        obstacle_body: Collision body of that distance ("" without spheres).
        self_clearance: Smallest signed distance of an enabled self-collision pair [m].
        self_pair: The two collision bodies of that distance.
        within_limits: Whether every sample is inside the joint limits.
        samples: Number of configurations checked.
    """

    obstacle: float
    obstacle_body: str
    self_clearance: float
    self_pair: tuple[str, str]
    within_limits: bool
    samples: int

    def collision_free(self) -> bool:
        """Whether both clearances are > 0."""
        return self.obstacle > 0.0 and self.self_clearance > 0.0


def robot_files(
    description: str, urdf: str, srdf: str, locked_joints: tuple[str, ...] = ()
) -> RobotFiles:
    """example-robot-data's ``<description>/urdf/<urdf>`` and ``<description>/srdf/<srdf>``.

    Raises:
        FileNotFoundError: example-robot-data is not installed or has no such robot.
    """
    try:
        dist = importlib.metadata.distribution(ERD_DISTRIBUTION)
    except importlib.metadata.PackageNotFoundError:
        raise FileNotFoundError(f"{ERD_DISTRIBUTION!r} is not installed") from None
    for file in dist.files or ():
        if file.name == urdf and description in file.parts:
            path = Path(str(dist.locate_file(file))).resolve()
            root = path.parent.parent
            share = root.parent.parent.parent
            return RobotFiles(path, (share,), root / "srdf" / srdf, locked_joints)
    raise FileNotFoundError(f"{ERD_DISTRIBUTION!r} ships no {description}/urdf/{urdf}")


def panda_files(collision_model: str = "meshes", fingers: float = 0.0) -> RobotFiles:
    """example-robot-data's Panda of ``collision_model`` and ``panda.srdf``, fingers locked.

    Args:
        collision_model: A key of :data:`PANDA_URDFS`: ``capsules`` (``panda_collision.urdf``)
            or ``meshes`` (``panda.urdf``).
        fingers: The value both finger joints are locked at [m].

    Raises:
        FileNotFoundError: example-robot-data is not installed or has no Panda.
        ValueError: ``collision_model`` is not a key of :data:`PANDA_URDFS`.
    """
    if collision_model not in PANDA_URDFS:
        raise ValueError(
            f"collision_model = {collision_model!r}; choose one of: {', '.join(PANDA_URDFS)}"
        )
    files = robot_files(
        "panda_description", PANDA_URDFS[collision_model], "panda.srdf", PANDA_FINGERS
    )
    return RobotFiles(
        files.urdf, files.package_dirs, files.srdf, PANDA_FINGERS, (fingers,) * len(PANDA_FINGERS)
    )


def ur5_files() -> RobotFiles:
    """example-robot-data's ``ur5_robot.urdf`` and ``ur5.srdf``.

    Raises:
        FileNotFoundError: example-robot-data is not installed or has no UR5.
    """
    return robot_files("ur_description", "ur5_robot.urdf", "ur5.srdf")


def load(files: RobotFiles) -> tuple[pin.Model, pin.GeometryModel]:
    """The reduced kinematic model and collision model of ``files``.

    Mesh collision bodies are replaced by their convex hulls. The collision model holds the
    self-collision pairs that are checked: all pairs, minus the SRDF's disabled ones, minus
    pairs on one joint and pairs on a joint and its parent.
    """
    dirs = [str(d) for d in files.package_dirs]
    full = pin.buildModelFromUrdf(str(files.urdf))
    full_geom = pin.buildGeomFromUrdf(
        full, str(files.urdf), pin.GeometryType.COLLISION, package_dirs=dirs
    )
    locked = [full.getJointId(name) for name in files.locked_joints]
    if any(j >= full.njoints for j in locked):
        raise ValueError(f"unknown locked joint among {files.locked_joints}")
    values = files.locked_values or (0.0,) * len(locked)
    if len(values) != len(locked):
        raise ValueError(f"{len(values)} locked values for {len(locked)} locked joints")
    q_ref = np.zeros(full.nq)
    for joint, value in zip(locked, values, strict=True):
        q_ref[full.joints[joint].idx_q] = value
    model, geom = pin.buildReducedModel(full, full_geom, locked, q_ref)
    for obj in geom.geometryObjects:
        shape = obj.geometry
        if isinstance(shape, coal.BVHModelBase):
            shape.buildConvexRepresentation(False)
            obj.geometry = shape.convex
    geom.addAllCollisionPairs()
    if files.srdf is not None:
        pin.removeCollisionPairs(model, geom, str(files.srdf))
    objects = geom.geometryObjects
    for pair in list(geom.collisionPairs):
        j1, j2 = objects[pair.first].parentJoint, objects[pair.second].parentJoint
        if j1 == j2 or model.parents[j1] == j2 or model.parents[j2] == j1:
            geom.removeCollisionPair(pair)
    return model, geom


@functools.cache
def _loaded(files: RobotFiles) -> tuple[pin.Model, pin.GeometryModel]:
    """:func:`load` of ``files``, once: its users copy the collision model before adding to it."""
    return load(files)


def sample_path(path: ArrayLike, max_step: float = MAX_JOINT_STEP) -> NDArray[np.float64]:
    """``path`` (N, nq) linearly interpolated so that no joint moves more than ``max_step``.

    Args:
        path: Joint configurations [rad].
        max_step: Largest motion of a joint between two samples [rad].

    Returns:
        The samples, the path's points among them, first and last included.
    """
    points = np.atleast_2d(np.asarray(path, dtype=float))
    out = [points[:1]]
    for a, b in itertools.pairwise(points):
        n = max(1, math.ceil(float(np.abs(b - a).max()) / max_step))
        s = np.arange(1, n + 1)[:, None] / n
        out.append(a + s * (b - a))
    return np.concatenate(out)


class CheckStatus(enum.Enum):
    """How a path fared in :meth:`ClearanceChecker.inspect`."""

    CLEAR = "clear"
    """Every checked distance above the margin, every sample inside the joint limits."""
    COLLISION = "collision"
    """Some sample has a checked pair at or below the margin."""
    OUTSIDE_LIMITS = "outside_limits"
    """Clear, but some sample is outside the joint limits."""


@dataclass(frozen=True)
class PathCheck:
    """Every checked pair's signed distance along a densely sampled path.

    Attributes:
        status: Clear, in collision, or outside the joint limits.
        min_distance: Smallest signed distance of any checked pair at any sample [m] (inf
            without pairs); negative inside.
        worst_pair: The two bodies of that distance (a robot body, then an obstacle or a
            second robot body).
        first_failing: Index of the path point at or before the first failing sample (a pair
            at or below the margin, or outside the limits); None if none fails.
        first_failing_sample: Index of that sample among the samples; None if none fails.
        within_limits: Whether every sample is inside the joint limits.
        samples: Number of configurations checked.
        margin: A distance at or below this fails [m].
    """

    status: CheckStatus
    min_distance: float
    worst_pair: tuple[str, str]
    first_failing: int | None
    first_failing_sample: int | None
    within_limits: bool
    samples: int
    margin: float

    @property
    def clear(self) -> bool:
        """Whether the status is :attr:`CheckStatus.CLEAR`."""
        return self.status is CheckStatus.CLEAR


class ClearanceChecker:
    """Checks paths of one robot among obstacles.

    Args:
        files: The robot.
        spheres: Sphere obstacles (named ``sphere_<k>``).
        obstacles: Further obstacles (e.g. :func:`world_obstacles`), after the spheres.
    """

    def __init__(
        self,
        files: RobotFiles,
        spheres: Sequence[Sphere] = (),
        obstacles: Sequence[Obstacle] = (),
    ) -> None:
        self.model, robot_geom = _loaded(files)
        self.data = self.model.createData()
        self.n_self = len(robot_geom.collisionPairs)
        geom = robot_geom.copy()
        n_bodies = geom.ngeoms
        placed = [
            Obstacle(f"sphere_{k}", "sphere", (s.radius,), s.center) for k, s in enumerate(spheres)
        ]
        for obstacle in [*placed, *obstacles]:
            obj = pin.GeometryObject(obstacle.name, 0, 0, obstacle.placement(), obstacle.shape())
            index = geom.addGeometryObject(obj)
            for body in range(n_bodies):
                geom.addCollisionPair(pin.CollisionPair(body, index))
        self.names = [obj.name for obj in geom.geometryObjects]
        self.n_bodies = n_bodies
        self.geom = geom
        self._pairs_changed()

    def _pairs_changed(self) -> None:
        """Build the distance data of the geometry's pairs."""
        self.geom_data = pin.GeometryData(self.geom)
        for request in self.geom_data.distanceRequests:
            request.enable_signed_distance = True
        self.pairs = [(p.first, p.second) for p in self.geom.collisionPairs]

    def leave_out(self, skip: Callable[[int, int], bool]) -> None:
        """Check no more the pairs ``(a, b)`` (geometry indices) for which ``skip`` is true."""
        n_self = 0
        for index, (a, b) in enumerate(list(self.pairs)):
            if skip(a, b):
                self.geom.removeCollisionPair(pin.CollisionPair(a, b))
            elif index < self.n_self:
                n_self += 1
        self.n_self = n_self
        self._pairs_changed()

    def frame_position(self, q: NDArray[np.float64], frame: str) -> NDArray[np.float64]:
        """Position of ``frame`` at ``q`` [m]."""
        frame_id = self.model.getFrameId(frame)
        if frame_id >= self.model.nframes:
            raise ValueError(f"unknown frame {frame!r}")
        pin.framesForwardKinematics(self.model, self.data, q)
        return np.array(self.data.oMf[frame_id].translation)

    def distances(self, q: NDArray[np.float64]) -> NDArray[np.float64]:
        """Signed distances of every checked pair at ``q`` [m]: self pairs first."""
        pin.forwardKinematics(self.model, self.data, q)
        pin.updateGeometryPlacements(self.model, self.data, self.geom, self.geom_data)
        pin.computeDistances(self.geom, self.geom_data)
        return np.array([r.min_distance for r in self.geom_data.distanceResults])

    def _samples(self, path: ArrayLike, max_step: float) -> tuple[NDArray[np.float64], bool]:
        """The samples of ``path`` and whether they are all inside the joint limits."""
        samples = sample_path(path, max_step)
        if samples.shape[1] != self.model.nq:
            raise ValueError(f"path has {samples.shape[1]} joints, robot has {self.model.nq}")
        return samples, bool(np.all(self._inside(samples)))

    def _inside(self, samples: NDArray[np.float64]) -> NDArray[np.bool_]:
        """Per sample, whether it is inside the joint limits (with :data:`LIMIT_TOLERANCE`)."""
        lower, upper = self.model.lowerPositionLimit, self.model.upperPositionLimit
        inside: NDArray[np.bool_] = np.all(
            (samples >= lower - LIMIT_TOLERANCE) & (samples <= upper + LIMIT_TOLERANCE), axis=1
        )
        return inside

    def check(self, path: ArrayLike, max_step: float = MAX_JOINT_STEP) -> Clearance:
        """Worst clearances and limits of ``path`` (N, nq) [rad], sampled every ``max_step``."""
        samples, within = self._samples(path, max_step)
        worst = np.full(len(self.pairs), np.inf)
        for q in samples:
            np.minimum(worst, self.distances(q), out=worst)
        self_part, obstacle_part = worst[: self.n_self], worst[self.n_self :]
        if len(obstacle_part):
            k = int(np.argmin(obstacle_part))
            obstacle = float(obstacle_part[k])
            body = self.names[self.pairs[self.n_self + k][0]]
        else:
            obstacle, body = math.inf, ""
        if len(self_part):
            k = int(np.argmin(self_part))
            self_clear = float(self_part[k])
            first, second = self.pairs[k]
            pair = (self.names[first], self.names[second])
        else:
            self_clear, pair = math.inf, ("", "")
        return Clearance(obstacle, body, self_clear, pair, within, len(samples))

    def inspect(
        self, path: ArrayLike, max_step: float = DENSE_JOINT_STEP, margin: float = 0.0
    ) -> PathCheck:
        """Every checked pair's signed distance along ``path`` (N, nq) [rad].

        Args:
            path: The path; one configuration checks that configuration alone.
            max_step: Largest motion of any joint between two samples [rad].
            margin: A distance at or below this fails [m].
        """
        points = np.atleast_2d(np.asarray(path, dtype=float))
        samples, within = self._samples(points, max_step)
        # The path point at or before each sample: sample_path gives a segment's n samples
        # after its first point, the last of them its second point.
        point_of = [0]
        for i, (a, b) in enumerate(itertools.pairwise(points)):
            n = max(1, math.ceil(float(np.abs(b - a).max()) / max_step))
            point_of += [i] * (n - 1) + [i + 1]
        inside = self._inside(samples)
        worst, worst_at, first_bad = math.inf, -1, -1
        for i, q in enumerate(samples):
            distances = self.distances(q)
            if len(distances):
                k = int(np.argmin(distances))
                if distances[k] < worst:
                    worst, worst_at = float(distances[k]), k
                if first_bad < 0 and distances[k] <= margin:
                    first_bad = i
            if first_bad < 0 and not inside[i]:
                first_bad = i
        pair = ("", "")
        if worst_at >= 0:
            first, second = self.pairs[worst_at]
            pair = (self.names[first], self.names[second])
        if worst <= margin:
            status = CheckStatus.COLLISION
        elif not within:
            status = CheckStatus.OUTSIDE_LIMITS
        else:
            status = CheckStatus.CLEAR
        failing = None if first_bad < 0 else first_bad
        return PathCheck(
            status=status,
            min_distance=worst,
            worst_pair=pair,
            first_failing=None if failing is None else point_of[failing],
            first_failing_sample=failing,
            within_limits=within,
            samples=len(samples),
            margin=margin,
        )


def check_path(
    files: RobotFiles,
    spheres: Sequence[Sphere],
    path: ArrayLike,
    max_step: float = MAX_JOINT_STEP,
) -> Clearance:
    """Worst clearances of ``path`` (N, nq) [rad] of the robot ``files`` among ``spheres``."""
    return ClearanceChecker(files, spheres).check(path, max_step)
