"""A robot loaded from URDF: Pinocchio model, data and geometry in one object."""

from __future__ import annotations

import copy
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, replace
from pathlib import Path
from types import MappingProxyType
from typing import Final

import numpy as np
import pinocchio as pin
from numpy.typing import ArrayLike, NDArray

from robots.attachments import CollisionRules, lay_out, link_names
from robots.exceptions import (
    FixedJointLimitError,
    NonFiniteError,
    OutOfLimitsError,
    RobotDataError,
    StaleStateError,
    UnknownCollisionModelError,
    UnknownFixedJointError,
    UnknownFrameError,
    UnknownObjectNameError,
    WrongDimensionError,
)

FloatArray = NDArray[np.float64]

URDF_COLLISION_MODEL: Final = "urdf"
"""Name of the one collision model of a robot loaded from any URDF: the file's own."""


@dataclass(frozen=True)
class KinematicState:
    """A robot's kinematics at one configuration, as :meth:`Robot.kinematics` computed it.

    A read-only value: functions that need the kinematics take it as an argument. What it
    does not copy (joint placements and Jacobians, read by the whole-body distances) stays in
    the robot's Pinocchio data, and :meth:`Robot.require_current` refuses a state whose data
    has since moved to another configuration.

    Attributes:
        q: Configuration, shape (nq,) (read-only).
        position: Tool position in the world frame, shape (3,) [m] (read-only).
        jacobian: d position / d q, shape (3, nv), world-aligned [m/rad] or [m/m] (read-only).
        stamp: Which update of the robot's data this state is.
    """

    q: FloatArray
    position: FloatArray
    jacobian: FloatArray
    stamp: int


@dataclass(frozen=True)
class LockedJoint:
    """A joint the planning model locks (e.g. a gripper's finger), and the value it is fixed at.

    Attributes:
        name: Joint name.
        lower: Lower position limit [rad] or [m].
        upper: Upper position limit [rad] or [m].
        neutral: Value it is fixed at unless told (Pinocchio's neutral) [rad] or [m].
        value: Value it is fixed at in this robot [rad] or [m].
    """

    name: str
    lower: float
    upper: float
    neutral: float
    value: float


@dataclass(frozen=True)
class RobotVariant:
    """Which collision model, fixed joint values and collision rules a robot is loaded with.

    Attributes:
        collision_model: Name of the collision model.
        fixed_joints: ``(joint, value)`` of every lockable joint, in the robot's order
            [rad] or [m].
        collisions: The :attr:`robots.CollisionRules.key` of its attached objects and allowed
            collisions; empty without any.
    """

    collision_model: str
    fixed_joints: tuple[tuple[str, float], ...]
    collisions: str = ""


@dataclass(frozen=True)
class RobotInfo:
    """What a listing shows of a robot.

    Attributes:
        name: Registry name.
        description: One line.
        joint_names: Actuated joints, in configuration order.
        lower_limits: Lower joint position limits, (nq,) [rad] or [m].
        upper_limits: Upper joint position limits, (nq,) [rad] or [m].
        velocity_limits: Joint velocity limits of the URDF, (nv,) [rad/s] or [m/s].
        tool_frame: Frame whose origin is the tool point.
        task_dim: Number of coordinates of a goal.
        collision_bodies: Names of the collision geometries.
        default_protect: ``tool`` or ``body``, what a problem protects unless told.
        collision_model: Name of the collision model loaded.
        collision_models: Names of the collision models the robot can be loaded with.
        lockable_joints: The locked joints that take a fixed value, with their limits and
            the values they are fixed at.
    """

    name: str
    description: str
    joint_names: tuple[str, ...]
    lower_limits: tuple[float, ...]
    upper_limits: tuple[float, ...]
    velocity_limits: tuple[float, ...]
    tool_frame: str
    task_dim: int
    collision_bodies: tuple[str, ...]
    default_protect: str
    collision_model: str
    collision_models: tuple[str, ...]
    lockable_joints: tuple[LockedJoint, ...]


def _frozen(values: object) -> FloatArray:
    """A read-only float copy of a Pinocchio vector."""
    out = np.array(values, dtype=float)
    out.setflags(write=False)
    return out


def frame_jacobian(model: pin.Model, data: pin.Data, frame: int, reference: object) -> FloatArray:
    """A frame's Jacobian from the last joint-Jacobian update, always of shape (6, nv).

    Pinocchio's Python bindings give the 6 × 1 Jacobian of a one-joint model as a vector.

    Args:
        model: The model.
        data: Its data, after ``computeJointJacobians`` and ``updateFramePlacements``.
        frame: The frame's id.
        reference: ``pin.LOCAL``, ``pin.WORLD`` or ``pin.LOCAL_WORLD_ALIGNED``.
    """
    jac = pin.getFrameJacobian(model, data, frame, reference)
    return np.asarray(jac, dtype=float).reshape(6, model.nv)


MAX_MESH_EXTENT: Final = 1e4
"""Farthest a collision mesh's vertex may lie from its link's frame [m]."""
FLAT_TOLERANCE: Final = 1e-9
"""Smallest extent of a mesh across its thinnest direction, relative to its largest."""


def _convex(geometry: object, name: str) -> object:
    """A mesh's convex hull (coal ``Convex``), or the geometry itself if it is not a mesh.

    Raises:
        RobotDataError: The mesh has fewer than 4 vertices, a vertex that is not finite or
            farther than :data:`MAX_MESH_EXTENT` from its frame, or all its vertices on one
            plane (a zero ``scale``): its hull has no volume (and qhull would not survive it).
    """
    build = getattr(geometry, "buildConvexHull", None)
    if build is None:
        return geometry
    vertices = np.array(geometry.vertices(), dtype=np.float64)  # type: ignore[attr-defined]
    if len(vertices) < 4 or not np.all(np.abs(vertices) <= MAX_MESH_EXTENT):
        raise RobotDataError(
            f"urdf: collision mesh {name!r} has {len(vertices)} vertices or one that is not a "
            f"finite number within {MAX_MESH_EXTENT:g} m of its link (check its scale); a mesh "
            "needs 4 such vertices or more"
        )
    extents = np.linalg.svd(vertices - vertices.mean(axis=0), compute_uv=False)
    if not extents[0] > 0.0 or extents[-1] <= FLAT_TOLERANCE * extents[0]:
        raise RobotDataError(
            f"urdf: collision mesh {name!r} is flat: its vertices lie on a plane, a line or "
            "a point (check its scale); a collision mesh must enclose a volume"
        )
    build(True, "Qt")
    return geometry.convex  # type: ignore[attr-defined]


def _self_pairs(
    model: pin.Model, collision: pin.GeometryModel, srdf: Path | None
) -> tuple[tuple[int, int], ...]:
    """Pairs of collision geometries that can collide with each other, sorted.

    Every pair of geometries on different joints that are not adjacent (neither joint is the
    other's parent), minus the pairs that ``srdf`` disables.
    """
    geometry = collision.copy()
    geometry.addAllCollisionPairs()
    if srdf is not None:
        pin.removeCollisionPairs(model, geometry, str(srdf))
    joints = [int(g.parentJoint) for g in collision.geometryObjects]
    parents = [int(p) for p in model.parents]
    pairs = set()
    for pair in geometry.collisionPairs:
        i, j = sorted((int(pair.first), int(pair.second)))
        a, b = joints[i], joints[j]
        if a != b and parents[a] != b and parents[b] != a:
            pairs.add((i, j))
    return tuple(sorted(pairs))


def _locked(model: pin.Model, names: Sequence[str]) -> tuple[list[int], tuple[LockedJoint, ...]]:
    """The ids of the joints to lock, and the lockable ones (of one coordinate) at neutral.

    Raises:
        UnknownFrameError: A name is not a joint of ``model``.
    """
    known = [str(n) for n in list(model.names)[1:]]
    ids = []
    for joint in names:
        if not model.existJointName(joint):
            raise UnknownFrameError("locked_joints", joint, known)
        ids.append(model.getJointId(joint))
    neutral = pin.neutral(model)
    lockable = []
    for joint, index in zip(names, ids, strict=True):
        if model.joints[index].nq != 1:  # a continuous or free joint stays at its neutral
            continue
        i = model.joints[index].idx_q
        value = float(neutral[i])
        lower, upper = float(model.lowerPositionLimit[i]), float(model.upperPositionLimit[i])
        lockable.append(LockedJoint(joint, lower, upper, value, value))
    return ids, tuple(lockable)


def _fixed_values(
    robot: str, lockable: Sequence[LockedJoint], fixed: Mapping[str, float] | None
) -> tuple[float, ...]:
    """The value of every lockable joint: the one ``fixed`` gives, else its neutral value.

    Args:
        robot: The robot's name, for errors.
        lockable: The robot's lockable joints.
        fixed: Values by joint name [rad] or [m]; ``None`` or empty: every joint at neutral.

    Raises:
        UnknownFixedJointError: A name is not a lockable joint.
        FixedJointLimitError: A value is outside its joint's limits (or not a number).
    """
    given = dict(fixed or {})
    names = [j.name for j in lockable]
    for name in given:
        if name not in names:
            raise UnknownFixedJointError(robot, name, names)
    values = []
    for joint in lockable:
        value = float(given.get(joint.name, joint.neutral))
        if joint.name in given and not joint.lower <= value <= joint.upper:
            raise FixedJointLimitError(joint.name, value, joint.lower, joint.upper)
        values.append(value)
    return tuple(values)


class Robot:
    """Owns a robot's Pinocchio model, data and geometry models.

    Every kinematic update goes through :meth:`kinematics`, so that planners share one model and
    one data and never rebuild them.

    Attributes:
        name: Registry name of the robot.
        model: Pinocchio kinematic model.
        data: Pinocchio data of ``model``.
        collision_model: Pinocchio collision geometry.
        visual_model: Pinocchio visual geometry.
        tool_frame: Name of the tool frame.
        task_dim: Number of task-space coordinates a goal has (2 for planar robots, else 3).
        description: One line for listings.
        srdf: The SRDF whose disabled collision pairs :attr:`self_pairs` leaves out, if any.
        collision_model_name: Name of the collision model loaded (which URDF of the robot).
        collision_model_names: Names of the collision models the robot can be loaded with.
        default_protect: ``tool`` (planar robots, and robots without collision geometry) or
            ``body`` (spatial arms): what a problem keeps clear of obstacles unless told
            otherwise.

    Args:
        name: Registry name of the robot.
        urdf: Path of the URDF file.
        tool_frame: Frame whose origin is the tool point.
        task_dim: Number of coordinates of a goal.
        package_dirs: Folders that contain the packages of ``package://`` mesh paths.
        locked_joints: Joints fixed (e.g. a gripper's fingers): the kinematic and geometry
            models are reduced with ``pin.buildReducedModel`` at the reference configuration
            that holds them at their ``fixed_joints`` values, the others at neutral.
        fixed_joints: Values of locked joints of one coordinate (revolute, prismatic)
            [rad] or [m], within their limits; the omitted ones take their neutral value.
        description: One line for listings.
        srdf: Path of an SRDF file whose ``disable_collisions`` entries name the link pairs
            that never collide (or need not be checked).
        text: The URDF document to parse instead of reading ``urdf`` (which then only names
            the robot's file and folder).
        collision_model_name: Name of the collision model ``urdf`` holds.
        collision_model_names: Names of every collision model of the robot;
            ``(collision_model_name,)`` if empty.

    Raises:
        UnknownFrameError: ``tool_frame`` or a locked joint is not in the model.
        UnknownFixedJointError: A joint of ``fixed_joints`` is not a lockable joint.
        FixedJointLimitError: A value of ``fixed_joints`` is outside its joint's limits.
        RobotDataError: ``srdf`` is not a file.
    """

    def __init__(
        self,
        name: str,
        urdf: Path,
        tool_frame: str,
        task_dim: int,
        package_dirs: list[str] | None = None,
        *,
        locked_joints: Sequence[str] = (),
        fixed_joints: Mapping[str, float] | None = None,
        description: str = "",
        srdf: Path | None = None,
        text: str | None = None,
        collision_model_name: str = URDF_COLLISION_MODEL,
        collision_model_names: Sequence[str] = (),
    ) -> None:
        if srdf is not None and not Path(srdf).is_file():
            raise RobotDataError(f"srdf = {str(srdf)!r}: no such file")
        dirs = [str(urdf.parent), *(package_dirs or [])]
        self.name = name
        self.urdf = urdf
        self.description = description
        self.srdf = None if srdf is None else Path(srdf)
        if text is None:
            model, collision, visual = pin.buildModelsFromUrdf(str(urdf), package_dirs=dirs)
        else:
            model = pin.buildModelFromXML(text)
            collision, visual = (
                pin.buildGeomFromUrdfString(model, text, kind, package_dirs=dirs)
                for kind in (pin.GeometryType.COLLISION, pin.GeometryType.VISUAL)
            )
        self.collision_model_name = collision_model_name
        self.collision_model_names = tuple(collision_model_names) or (collision_model_name,)
        ids, lockable = _locked(model, locked_joints)
        values = _fixed_values(name, lockable, fixed_joints)
        self._locked = tuple(replace(j, value=v) for j, v in zip(lockable, values, strict=True))
        if ids:
            reference = pin.neutral(model)
            for joint, value in zip(lockable, values, strict=True):
                reference[model.joints[model.getJointId(joint.name)].idx_q] = value
            model, (collision, visual) = pin.buildReducedModel(
                model, [collision, visual], ids, reference
            )
        self.model, self.collision_model, self.visual_model = model, collision, visual
        if not self.model.existFrame(tool_frame):
            raise UnknownFrameError("tool_frame", tool_frame, [f.name for f in model.frames])
        self.data = self.model.createData()
        self.collision_data = pin.GeometryData(self.collision_model)
        self.tool_frame = tool_frame
        self.tool_frame_id = self.model.getFrameId(tool_frame)
        self.task_dim = task_dim
        has_bodies = self.collision_model.ngeoms > 0
        self.default_protect = "body" if self.spatial and has_bodies else "tool"
        self._convex_geometries: list[object] | None = None
        self._self_pairs = _self_pairs(self.model, self.collision_model, self.srdf)
        # What the model says of its joints, read once: checks run on every request.
        self._joint_names = tuple(str(n) for n in list(self.model.names)[1:])
        self._lower = _frozen(self.model.lowerPositionLimit)
        self._upper = _frozen(self.model.upperPositionLimit)
        self._velocity = _frozen(self.model.velocityLimit)
        self._stamp = 0
        # What collision rules add (robots.attachments): none on a robot loaded from its files.
        self._base: Robot | None = None
        self._rules = CollisionRules()
        self._allowed_rows: Mapping[str, frozenset[int]] = MappingProxyType({})
        self._outside: tuple[tuple[str, str], ...] = ()

    @property
    def spatial(self) -> bool:
        """Whether the robot is a spatial arm (3-D goals), not a planar robot (z = 0)."""
        return self.task_dim == 3

    @property
    def nq(self) -> int:
        """Number of configuration values."""
        return int(self.model.nq)

    @property
    def nv(self) -> int:
        """Number of joint velocities."""
        return int(self.model.nv)

    @property
    def joint_names(self) -> list[str]:
        """Names of the actuated joints, in configuration order."""
        return list(self._joint_names)

    @property
    def lower_limits(self) -> FloatArray:
        """Lower joint position limits [rad] or [m] (read-only)."""
        return self._lower

    @property
    def upper_limits(self) -> FloatArray:
        """Upper joint position limits [rad] or [m] (read-only)."""
        return self._upper

    @property
    def velocity_limits(self) -> FloatArray:
        """Joint velocity limits of the URDF [rad/s] or [m/s] (read-only)."""
        return self._velocity

    @property
    def lockable_joints(self) -> tuple[str, ...]:
        """Names of the locked joints that :attr:`fixed_joints` gives values of."""
        return tuple(j.name for j in self._locked)

    @property
    def fixed_joints(self) -> Mapping[str, float]:
        """Value of every lockable joint in this robot, neutral ones included [rad] or [m].

        A read-only mapping, in the order of :attr:`lockable_joints`.
        """
        return MappingProxyType({j.name: j.value for j in self._locked})

    @property
    def variant(self) -> RobotVariant:
        """The collision model, fixed joint values and collision rules of this robot."""
        return RobotVariant(
            self.collision_model_name,
            tuple((j.name, j.value) for j in self._locked),
            self._rules.key,
        )

    def variant_for(
        self,
        collision_model: str | None = None,
        fixed_joints: Mapping[str, float] | None = None,
        collisions: CollisionRules | None = None,
    ) -> RobotVariant:
        """The variant a request asks for, checked against this robot's choices.

        Args:
            collision_model: One of :attr:`collision_model_names`; this robot's if ``None``.
            fixed_joints: Values of lockable joints [rad] or [m]; the omitted ones take their
                neutral value (not this robot's).
            collisions: Attached objects and allowed collisions (checked by
                :meth:`with_collisions`, not here); none if ``None``.

        Raises:
            UnknownCollisionModelError: The robot has no such collision model.
            UnknownFixedJointError: A joint of ``fixed_joints`` is not a lockable joint.
            FixedJointLimitError: A value of ``fixed_joints`` is outside its joint's limits.
        """
        model = self.collision_model_name if collision_model is None else collision_model
        if model not in self.collision_model_names:
            raise UnknownCollisionModelError(self.name, model, self.collision_model_names)
        values = _fixed_values(self.name, self._locked, fixed_joints)
        key = "" if collisions is None else collisions.key
        return RobotVariant(model, tuple(zip(self.lockable_joints, values, strict=True)), key)

    @property
    def link_names(self) -> tuple[str, ...]:
        """The robot's links (its model's body frames), in the model's order."""
        return link_names(self.model)

    @property
    def collision_rules(self) -> CollisionRules:
        """The attached objects and allowed collisions of this robot (empty if none)."""
        return self._rules

    @property
    def base(self) -> Robot:
        """This robot without collision rules: itself if it has none."""
        return self if self._base is None else self._base

    def with_collisions(self, rules: CollisionRules) -> Robot:
        """This robot holding ``rules``' objects, with its allowed collisions left unchecked.

        The objects' shapes become collision bodies (appended to :attr:`collision_model`, on
        the joint of their link, placed at the link frame's placement times the shape's
        pose); the self pairs leave out the allowed pairs of links and gain every pair of an
        object and a body of another link than its own and its touch links (and of two
        objects). The new robot shares this one's kinematic model (read only) and has data
        of its own; rules replace any this robot has (they apply to its :attr:`base`).

        Args:
            rules: The objects and allowed pairs; empty gives :attr:`base`.

        Raises:
            DuplicateObjectIdError: An id given twice, the name of a link, or whose geometry
                names are taken.
            UnknownLinkError: A ``link_name`` or touch link that is not a link of the robot.
            AttachmentError: An object without shapes.
            RobotDataError: A shape is a flat mesh.
        """
        base = self.base
        if rules.empty:
            return base
        layout = lay_out(base.name, base.model, base.collision_model, base.self_pairs, rules)
        robot = copy.copy(base)
        collision = base.collision_model.copy()
        for geometry in layout.objects:
            collision.addGeometryObject(geometry)
        robot.collision_model = collision
        robot.collision_data = pin.GeometryData(collision)
        robot.data = base.model.createData()
        robot._stamp = 0
        robot._convex_geometries = [
            *base.convex_geometries(),
            *(_convex(g.geometry, g.name) for g in layout.objects),
        ]
        robot._self_pairs = layout.self_pairs
        robot.default_protect = "body" if base.spatial else base.default_protect
        robot._base = base
        robot._rules = rules
        robot._allowed_rows = MappingProxyType(dict(layout.allowed_rows))
        robot._outside = layout.outside
        return robot

    @property
    def allowed_obstacles(self) -> Mapping[str, frozenset[int]]:
        """The world obstacles the collision rules allow, by name, and their bodies.

        Per obstacle, the bodies allowed to touch it (see :meth:`allowed_bodies`); read-only,
        empty without rules.
        """
        return self._allowed_rows

    def allowed_bodies(self, obstacle: str) -> frozenset[int]:
        """The collision bodies allowed to touch the world obstacle named ``obstacle``.

        Indices into ``collision_model.geometryObjects``; their rows against that obstacle are
        left out of the whole-body distances. Empty unless :attr:`collision_rules` allow it.
        """
        return self._allowed_rows.get(obstacle, frozenset())

    def check_obstacle_names(self, names: Sequence[str]) -> None:
        """Check that every name of the allowed collisions that is not the robot's is an obstacle.

        Args:
            names: The obstacles of the world the robot is used in (its labels).

        Raises:
            UnknownObjectNameError: A name of ``allowed_collisions`` that is no link, no
                attached object and none of ``names``.
        """
        if not self._outside:
            return
        known = set(names)
        for field, name in self._outside:
            if name not in known:
                ids = [o.id for o in self._rules.attached_objects]
                choices = [*self.link_names, *ids, *names]
                raise UnknownObjectNameError(field, name, self.name, choices)

    @property
    def self_pairs(self) -> tuple[tuple[int, int], ...]:
        """Pairs of collision geometries to check against each other, sorted.

        Each pair ``(i, j)``, ``i < j``, indexes ``collision_model.geometryObjects``: two
        geometries on different joints that are not adjacent (neither joint is the other's
        parent in ``model.parents``) and whose links the SRDF (if any) does not disable.
        Computed once, when the robot is loaded.
        """
        return self._self_pairs

    def info(self) -> RobotInfo:
        """The robot as a listing shows it."""
        return RobotInfo(
            name=self.name,
            description=self.description,
            joint_names=tuple(self.joint_names),
            lower_limits=tuple(float(v) for v in self.lower_limits),
            upper_limits=tuple(float(v) for v in self.upper_limits),
            velocity_limits=tuple(float(v) for v in self.velocity_limits),
            tool_frame=self.tool_frame,
            task_dim=self.task_dim,
            collision_bodies=tuple(str(g.name) for g in self.collision_model.geometryObjects),
            default_protect=self.default_protect,
            collision_model=self.collision_model_name,
            collision_models=self.collision_model_names,
            lockable_joints=self._locked,
        )

    def convex_geometries(self) -> list[object]:
        """The collision geometries with every mesh replaced by its convex hull.

        coal computes signed distances (negative in penetration) only between convex shapes;
        the hulls are built once per robot. Primitive shapes are returned as they are.

        Raises:
            RobotDataError: A mesh is flat or has a vertex that is not finite.
        """
        if self._convex_geometries is None:
            self._convex_geometries = [
                _convex(g.geometry, g.name) for g in self.collision_model.geometryObjects
            ]
        return self._convex_geometries

    def kinematics(self, q: FloatArray) -> KinematicState:
        """Update the kinematics at ``q`` and return them as a state.

        This is the one place where the robot's data is updated from Python: joint
        placements, every joint's Jacobian (read back with :meth:`joint_jacobians`) and frame
        placements.

        Args:
            q: Configuration, shape (nq,).

        Returns:
            The configuration, the tool position [m] and its translational Jacobian
            (world-aligned), stamped with this update.
        """
        pin.computeJointJacobians(self.model, self.data, q)
        pin.updateFramePlacements(self.model, self.data)
        jac = frame_jacobian(self.model, self.data, self.tool_frame_id, pin.LOCAL_WORLD_ALIGNED)
        self._stamp += 1
        return KinematicState(
            q=_frozen(q),
            position=_frozen(self.data.oMf[self.tool_frame_id].translation),
            jacobian=_frozen(jac[:3]),
            stamp=self._stamp,
        )

    def data_changed(self) -> None:
        """Note that compiled code moved the data: every earlier state becomes stale."""
        self._stamp += 1

    def require_current(self, state: KinematicState) -> None:
        """Check that the robot's data is still at ``state``'s configuration.

        Raises:
            StaleStateError: The data was updated after ``state`` was computed.
        """
        if state.stamp != self._stamp:
            raise StaleStateError(self.name, state.stamp, self._stamp)

    def joint_jacobians(self, state: KinematicState) -> tuple[FloatArray, FloatArray]:
        """Joint origins and Jacobians at ``state``.

        Returns:
            The origin of every joint (universe first), (njoints, 3) [m], and its Jacobian in
            ``LOCAL_WORLD_ALIGNED`` (linear rows first), (njoints, 6, nv).

        Raises:
            StaleStateError: The data was updated after ``state`` was computed.
        """
        self.require_current(state)
        model, data = self.model, self.data
        origins = np.array([m.translation for m in data.oMi])
        jacs = np.zeros((model.njoints, 6, model.nv))
        for j in range(1, model.njoints):
            jac = pin.getJointJacobian(model, data, j, pin.LOCAL_WORLD_ALIGNED)
            jacs[j] = np.asarray(jac).reshape(6, model.nv)
        return origins, jacs

    def tool_twist_jacobian(self, state: KinematicState) -> FloatArray:
        """The tool frame's Jacobian at ``state``, ``LOCAL_WORLD_ALIGNED``, linear rows first.

        Returns:
            d (v, ω) / d q̇, (6, nv): the tool's linear velocity [m/s] and angular velocity
            [rad/s], both in world axes, per joint velocity.

        Raises:
            StaleStateError: The data was updated after ``state`` was computed.
        """
        self.require_current(state)
        return frame_jacobian(self.model, self.data, self.tool_frame_id, pin.LOCAL_WORLD_ALIGNED)

    def clamp(self, q: FloatArray) -> FloatArray:
        """``q`` clipped to the joint position limits."""
        return np.clip(q, self.lower_limits, self.upper_limits)

    def tool_position(self, q: ArrayLike) -> FloatArray:
        """Tool position at ``q`` in the world frame, shape (3,) [m]."""
        return self.kinematics(np.asarray(q, dtype=float)).position

    def tool_jacobian(self, q: ArrayLike) -> FloatArray:
        """Translational tool Jacobian at ``q``, shape (3, nv)."""
        return self.kinematics(np.asarray(q, dtype=float)).jacobian

    def task_point(self, values: ArrayLike, field: str = "goal") -> FloatArray:
        """A task-space point from ``task_dim`` values, padded to 3-D with z = 0.

        Raises:
            WrongDimensionError: Not ``task_dim`` values.
            NonFiniteError: A value is NaN or infinite.
        """
        arr = np.asarray(values, dtype=float).reshape(-1)
        if arr.size != self.task_dim:
            raise WrongDimensionError(field, self.task_dim, arr.size)
        if not np.all(np.isfinite(arr)):
            raise NonFiniteError(field, arr.tolist())
        out = np.zeros(3)
        out[: self.task_dim] = arr
        return out

    def check_configuration(self, q: ArrayLike, field: str = "start") -> FloatArray:
        """Validate a configuration before it reaches Pinocchio.

        Pinocchio raises nothing on NaN and silently gives garbage, so every input is checked.

        Args:
            q: Configuration values.
            field: Name of the input, used in error messages.

        Returns:
            The configuration as a float array of shape (nq,).

        Raises:
            WrongDimensionError: Not ``nq`` values.
            NonFiniteError: A value is NaN or infinite.
            OutOfLimitsError: A joint is outside its position limits.
        """
        arr = np.asarray(q, dtype=float).reshape(-1)
        if arr.size != self.nq:
            raise WrongDimensionError(field, self.nq, arr.size)
        if not np.all(np.isfinite(arr)):
            raise NonFiniteError(field, arr.tolist())
        lower, upper = self._lower, self._upper
        if not (np.all(lower <= arr) and np.all(arr <= upper)):
            i = int(np.flatnonzero((arr < lower) | (arr > upper))[0])
            raise OutOfLimitsError(field, self._joint_names[i], float(arr[i]), lower[i], upper[i])
        return arr
