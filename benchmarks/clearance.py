"""An independent clearance check of a joint path: Pinocchio kinematics and coal distances.

Importable from any environment that has numpy, pinocchio and coal: it imports nothing of the
project, so that every planner's path, the project's and the peers', is judged by the same
code. The path is sampled so that no joint moves more than :data:`MAX_JOINT_STEP` between
samples; at every sample the signed distances of every collision body to every sphere
obstacle, and of every self-collision pair the SRDF leaves enabled (pairs on one joint and on
adjacent joints left out), are computed by coal.
"""

from __future__ import annotations

import importlib.metadata
import itertools
import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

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
"""The Panda's finger joints, locked at 0."""


@dataclass(frozen=True)
class RobotFiles:
    """Where a robot's description comes from.

    Attributes:
        urdf: URDF file.
        package_dirs: Folders holding the packages of ``package://`` paths.
        srdf: SRDF file whose ``disable_collisions`` pairs are left out, or None.
        locked_joints: Joints fixed at 0 (e.g. a gripper's fingers).
    """

    urdf: Path
    package_dirs: tuple[Path, ...]
    srdf: Path | None
    locked_joints: tuple[str, ...] = ()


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


def panda_files() -> RobotFiles:
    """example-robot-data's ``panda_collision.urdf`` and ``panda.srdf``, fingers locked.

    Raises:
        FileNotFoundError: example-robot-data is not installed or has no Panda.
    """
    return robot_files("panda_description", "panda_collision.urdf", "panda.srdf", PANDA_FINGERS)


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
    q_ref = np.zeros(full.nq)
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


class ClearanceChecker:
    """Checks paths of one robot among sphere obstacles.

    Args:
        files: The robot.
        spheres: Sphere obstacles.
    """

    def __init__(self, files: RobotFiles, spheres: Sequence[Sphere]) -> None:
        self.model, robot_geom = load(files)
        self.data = self.model.createData()
        self.n_self = len(robot_geom.collisionPairs)
        self.names = [obj.name for obj in robot_geom.geometryObjects]
        geom = robot_geom.copy()
        n_bodies = geom.ngeoms
        for k, sphere in enumerate(spheres):
            placement = pin.SE3(np.eye(3), np.asarray(sphere.center, dtype=float))
            obj = pin.GeometryObject(f"sphere_{k}", 0, 0, placement, coal.Sphere(sphere.radius))
            index = geom.addGeometryObject(obj)
            for body in range(n_bodies):
                geom.addCollisionPair(pin.CollisionPair(body, index))
        self.geom = geom
        self.geom_data = pin.GeometryData(geom)
        for request in self.geom_data.distanceRequests:
            request.enable_signed_distance = True
        self.pairs = [(p.first, p.second) for p in geom.collisionPairs]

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

    def check(self, path: ArrayLike, max_step: float = MAX_JOINT_STEP) -> Clearance:
        """Worst clearances and limits of ``path`` (N, nq) [rad], sampled every ``max_step``."""
        samples = sample_path(path, max_step)
        if samples.shape[1] != self.model.nq:
            raise ValueError(f"path has {samples.shape[1]} joints, robot has {self.model.nq}")
        lower, upper = self.model.lowerPositionLimit, self.model.upperPositionLimit
        within = bool(
            np.all(samples >= lower - LIMIT_TOLERANCE)
            and np.all(samples <= upper + LIMIT_TOLERANCE)
        )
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


def check_path(
    files: RobotFiles,
    spheres: Sequence[Sphere],
    path: ArrayLike,
    max_step: float = MAX_JOINT_STEP,
) -> Clearance:
    """Worst clearances of ``path`` (N, nq) [rad] of the robot ``files`` among ``spheres``."""
    return ClearanceChecker(files, spheres).check(path, max_step)
