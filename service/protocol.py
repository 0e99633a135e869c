"""Protocol v1 of the planning service: JSON messages as pydantic models, and their caps.

Every message is a JSON object sent with the ``application/json`` encoding. A plan request is a
:class:`PlanRequest`; the service answers with a :class:`PlanResponse`, or with an
:class:`ErrorReply` sent as a zenoh error reply. :func:`schemas` gives the JSON Schemas that the
service publishes on its ``schema`` key.

Numbers in replies are ``null`` where they are not finite (NaN or infinity), so that every
reply is strict JSON.

Limits of a plan request (:func:`caps`): its payload (:data:`MAX_REQUEST_BYTES`), its JSON
nesting (:data:`MAX_JSON_DEPTH`), ``nb_steps`` (:data:`MAX_NB_STEPS`), the obstacles of an
inline world (:data:`MAX_OBSTACLES`) and the compute deadline ``time_limit``
(:data:`MAX_TIME_LIMIT_S`, also its default) are checked, and a value above its cap is answered
``too_large``. A request plans one robot: ``robot`` is one name or one URDF file. A worker
holds at most :data:`MAX_PENDING_PLANS` plan requests; beyond that it answers ``unavailable``
at once, and clients ask another worker.

A :class:`SweepRequest` asks for one plan per cell of a parameter grid (planners × shapes ×
``repulsive_weight`` × ``epsilon``, for every start × goal of a world); it holds at most
:data:`MAX_SWEEP_CELLS` plans (``too_large`` above) and is answered with a
:class:`SweepResponse`, one row per cell.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from enum import StrEnum
from pathlib import PurePath
from typing import TYPE_CHECKING, Annotated, Any, Final, Literal, Protocol

from pydantic import (
    AfterValidator,
    BeforeValidator,
    ConfigDict,
    Discriminator,
    Field,
    Tag,
    model_validator,
)
from pydantic_core import PydanticCustomError

import planners
from armplan.goals.defaults import DEFAULT_ORIENTATION_WEIGHT
from armplan.selftest.versions import installed_versions
from planners import world_caps
from planners.params import PROGRESS_RATIO, SPATIAL_PROGRESS_WINDOW
from planners.result import Status
from service.cancel import CancelReply, CancelRequest
from service.provenance import Provenance
from service.wire import WireModel

# The messages load none of the planning stack (Pinocchio, coal, OSQP, OMPL, TOPP-RA): clients
# import them. What turns a message into a planner's input, or a result into a reply, imports
# it when called.
if TYPE_CHECKING:
    import numpy as np
    from numpy.typing import NDArray

    import robots
    from armplan import goals
    from armplan.selftest import SelfTestReport
    from armplan.trajectories import Trajectory
    from planners import PlanResult, Problem, SafetyTrace
    from planners.sweep import SweepGrid, SweepResult

PROTOCOL_VERSION: Final = 1
"""Version of the messages described here."""
JSON_ENCODING: Final = "application/json"
"""Encoding of every payload of the service."""

MAX_REQUEST_BYTES: Final = 65_536
"""Largest plan request payload the service accepts [bytes]."""
MAX_JSON_DEPTH: Final = 32
"""Deepest nesting of arrays and objects in a plan request (a valid one needs 5 levels)."""
MAX_NB_STEPS: Final = 20_000
"""Largest ``nb_steps`` the service accepts (a reply holds up to this many points)."""
MAX_OBSTACLES: Final = 64
"""Most obstacles (spheres and other obstacles together) an inline world may have."""
MAX_TIME_LIMIT_S: Final = 30.0
"""Largest compute deadline ``time_limit`` of a plan, and its default [s]."""
MAX_PENDING_PLANS: Final = 16
"""Most plan and sweep requests one worker holds (the one planning and those queued); a
request beyond this is answered ``unavailable``."""
MAX_SWEEP_CELLS: Final = 2_000
"""Most plans of one sweep request: planners × shapes × α × ε × starts × goals."""

SHIPPED_WORLD_TAG: Final = "shipped_world"
"""Validation tag of a world given by name (dropped from error field paths)."""
INLINE_WORLD_TAG: Final = "inline_world"
"""Validation tag of a world given inline (dropped from error field paths)."""
NAMED_ROBOT_TAG: Final = "named_robot"
"""Validation tag of a robot given by name (dropped from error field paths)."""
URDF_ROBOT_TAG: Final = "urdf_robot"
"""Validation tag of a robot given by its URDF file (dropped from error field paths)."""
URDF_ROBOT_PREFIX: Final = "urdf:"
"""Prefix of the name of a URDF robot in replies, e.g. ``urdf:two_link``."""
MAX_PACKAGE_DIRS: Final = 16
"""Most ``package_dirs`` a URDF robot may have."""
MAX_RATE_HZ: Final = 1000.0
"""Highest sampling rate of a trajectory's points [Hz]."""
MAX_IK_ATTEMPTS: Final = 64
"""Most seeds an inverse-kinematics request may ask for."""
MAX_LOCKED_JOINTS: Final = 32
"""Most joints a request may lock (a URDF robot's ``locked_joints``) or fix (``fixed_joints``)."""
POSITION_GOAL_TAG: Final = "position_goal"
"""Validation tag of a goal given as a list, a tool position (dropped from error paths)."""
OBJECT_GOAL_TAG: Final = "object_goal"
"""Validation tag of a goal given as an object (dropped from error field paths)."""
OBSTACLE_KINDS: Final = ("box", "capsule", "cylinder", "cone", "mesh", "plane", "sphere")
"""Values of an obstacle's ``type``."""
UNION_TAGS: Final = frozenset(
    {
        SHIPPED_WORLD_TAG,
        INLINE_WORLD_TAG,
        NAMED_ROBOT_TAG,
        URDF_ROBOT_TAG,
        POSITION_GOAL_TAG,
        OBJECT_GOAL_TAG,
        *(f"{kind}_obstacle" for kind in OBSTACLE_KINDS),
    }
)
"""Every validation tag that may appear in a pydantic error location."""

LocalPlannerName = Literal["potential", "clfcbf"]
"""Name of a local (descent) planner: the planners of a sweep."""
PlannerName = Literal["potential", "clfcbf", "rrtconnect"]
"""Name of a planner in a request: a local planner, or the sampling-based RRT-Connect."""
FallbackName = Literal["rrtconnect", "none"]
"""What a local plan that fails falls back to."""
MAX_SEED: Final = 2**31 - 2
"""Largest seed of a plan's sampling-based search."""
PROGRESS_RATE_HZ: Final = 5.0
"""Most intermediate replies a plan with ``progress`` sends per second."""
PROGRESS_ATTACHMENT: Final = b"armplan-progress/1"
"""The attachment that marks an intermediate (progress) reply."""
QUEUED_ATTACHMENT: Final = b"armplan-queued/1"
"""The attachment that marks a queue notice (:class:`QueuedReply`)."""
ShapeName = Literal["conic", "quadratic"]
"""Shape of the attractive potential in a request."""
ProtectName = Literal["tool", "body"]
"""What a plan keeps clear of obstacles: the tool point or every collision body."""


class ErrorCode(StrEnum):
    """What went wrong, as carried by every error reply."""

    MALFORMED_JSON = "malformed_json"
    """The payload is empty, not UTF-8 or not JSON."""
    INVALID_REQUEST = "invalid_request"
    """The JSON does not follow the request schema (the field and what it allows are named)."""
    UNKNOWN_ROBOT = "unknown_robot"
    """No robot has that name (the known ones are listed)."""
    FORBIDDEN = "forbidden"
    """The service does not allow what was asked: a URDF robot while it was started without
    ``--allow-urdf DIR``, or a URDF file or package folder outside the folders it allows (the
    message says how to allow it)."""
    UNKNOWN_WORLD = "unknown_world"
    """No shipped world has that name (the shipped ones are listed)."""
    WRONG_DIMENSION = "wrong_dimension"
    """``start`` or ``goal`` has the wrong number of values for the robot."""
    NON_FINITE = "non_finite"
    """A number is NaN or infinite (``1e400`` parses as infinity)."""
    OUT_OF_LIMITS = "out_of_limits"
    """``start`` is outside the robot's joint limits."""
    START_IN_COLLISION = "start_in_collision"
    """The tool is inside an obstacle at ``start``."""
    TOO_LARGE = "too_large"
    """The payload, its nesting, ``nb_steps``, ``time_limit``, the number of obstacles or the
    plans of a sweep is above its cap."""
    UNAVAILABLE = "unavailable"
    """The worker is stopping or holds its cap of plan requests; ask another one (clients
    retry this on their own)."""
    INTERNAL = "internal"
    """An unexpected failure of the service; the request may be sent again."""
    WORLD_DELETED = "world_deleted"
    """The shared world a filter stream uses was deleted: the stream is closed."""
    STREAM_CLOSED = "stream_closed"
    """A filter stream was closed: by its client, its worker stopping, or a lost client."""


RETRYABLE_CODES: Final = frozenset({ErrorCode.UNAVAILABLE})
"""Error codes that another worker may answer differently."""


def _reject_non_finite(value: Any) -> Any:
    """Reject NaN, infinities and integers beyond the float range before range checks."""
    if isinstance(value, int) and not isinstance(value, bool):
        try:
            float(value)
        except OverflowError:
            raise PydanticCustomError(
                ErrorCode.NON_FINITE.value,
                "must be a finite number, got an integer of {digits} digits",
                {"digits": len(str(abs(value)))},
            ) from None
    elif isinstance(value, float) and not math.isfinite(value):
        raise PydanticCustomError(
            ErrorCode.NON_FINITE.value,
            "must be a finite number, got {value}",
            {"value": repr(value)},
        )
    return value


def _cap_nb_steps(value: int) -> int:
    if value > MAX_NB_STEPS:
        raise PydanticCustomError(
            ErrorCode.TOO_LARGE.value,
            "nb_steps = {value} is above the cap of {cap} steps",
            {"value": value, "cap": MAX_NB_STEPS},
        )
    return value


def _cap_time_limit(value: float) -> float:
    if value > MAX_TIME_LIMIT_S:
        raise PydanticCustomError(
            ErrorCode.TOO_LARGE.value,
            "time_limit = {value} s is above the cap of {cap} s",
            {"value": f"{value:g}", "cap": f"{MAX_TIME_LIMIT_S:g}"},
        )
    return value


Finite = Annotated[float, BeforeValidator(_reject_non_finite)]
"""A finite number (integers are accepted)."""
Positive = Annotated[float, Field(gt=0.0), BeforeValidator(_reject_non_finite)]
"""A finite number > 0."""
NonNegative = Annotated[float, Field(ge=0.0), BeforeValidator(_reject_non_finite)]
"""A finite number >= 0."""
NbSteps = Annotated[int, Field(ge=1), AfterValidator(_cap_nb_steps)]
"""A number of path points, 1 to :data:`MAX_NB_STEPS`."""
TimeLimit = Annotated[Positive, AfterValidator(_cap_time_limit)]
"""A compute deadline [s], > 0 and at most :data:`MAX_TIME_LIMIT_S`."""
ScaleField = Annotated[float, Field(gt=0.0, le=1.0), BeforeValidator(_reject_non_finite)]
"""A scale of limits, in (0, 1]."""
TrajectoryRate = Annotated[float, Field(gt=0.0, le=1000.0), BeforeValidator(_reject_non_finite)]
"""A sampling rate [Hz], in (0, :data:`MAX_RATE_HZ`]."""
JointName = Annotated[str, Field(min_length=1, max_length=256)]
"""The name of a joint of a robot's model."""
CollisionModelField = Annotated[
    str | None,
    Field(
        min_length=1,
        max_length=64,
        description=(
            "Collision model of the robot: capsules (the default) or meshes (convex hulls of "
            "the collision meshes, box fingers) for the Panda, the one model of the other "
            "robots (the robots key lists each robot's collision_models; urdf for a URDF "
            "robot); the robot's default if omitted."
        ),
    ),
]
"""The collision model a request asks for (``None``: the robot's default)."""
FixedJointsField = Annotated[
    dict[JointName, Finite] | None,
    Field(
        max_length=MAX_LOCKED_JOINTS,
        description=(
            "Values of joints the planning model locks [rad] or [m], within their limits, e.g. "
            'the Panda\'s fingers open {"panda_finger_joint1": 0.04, "panda_finger_joint2": '
            "0.04} (the robots key lists each robot's lockable_joints; a URDF robot's are its "
            "locked_joints); the omitted ones keep their neutral value (the Panda's fingers "
            "closed, 0)."
        ),
    ),
]
"""The values a request fixes locked joints at (``None``: every one at neutral)."""


class Message(WireModel):
    """Base of the request models: strict types, unknown fields named with the allowed ones."""

    model_config = ConfigDict(strict=True, extra="forbid", frozen=True)

    @model_validator(mode="before")
    @classmethod
    def _known_fields(cls, data: Any) -> Any:
        if isinstance(data, dict) and not data.keys() <= cls.__pydantic_fields__.keys():
            unknown = sorted(str(k) for k in data if k not in cls.model_fields)
            if unknown:
                allowed = ", ".join(cls.model_fields)
                raise PydanticCustomError(
                    "unknown_field",
                    "unknown field '{field}'; allowed fields: {allowed}",
                    {"field": unknown[0], "allowed": allowed},
                )
        return data


def _printable_name(value: str | None) -> str | None:
    if value is not None and not value.isprintable():
        raise PydanticCustomError(
            "invalid_name", "name = {value} must be printable characters", {"value": repr(value)}
        )
    return value


ObstacleName = Annotated[
    str | None,
    Field(
        min_length=1,
        max_length=world_caps.MAX_NAME_LENGTH,
        description=(
            "Name of the obstacle, unique within the world (e.g. a MoveIt object's id): "
            "messages, rows and allowed_collisions name it so instead of its label (sphere 1, "
            "box 0)."
        ),
    ),
    AfterValidator(_printable_name),
]
"""An obstacle's optional name, 1 to :data:`world_caps.MAX_NAME_LENGTH` characters."""
InfluenceField = Annotated[
    Positive | None,
    Field(
        description=(
            "Distance below which the obstacle repels [m]; "
            f"{world_caps.DEFAULT_INFLUENCE:g} if omitted."
        ),
    ),
]
"""An obstacle's influence distance [m] (``None``: :data:`world_caps.DEFAULT_INFLUENCE`)."""


class SphereSpec(Message):
    """A spherical obstacle of an inline world."""

    center: list[Finite] = Field(
        min_length=2, max_length=3, description="Center, 2 or 3 coordinates [m]."
    )
    radius: Finite = Field(
        description="Radius [m], non-zero; negative for a hollow sphere whose inside is free."
    )
    influence: InfluenceField = None
    name: ObstacleName = None


class PlacedSpec(Message):
    """Pose of an obstacle: a position and at most one of orientation and rpy."""

    position: list[Finite] | None = Field(
        default=None,
        min_length=2,
        max_length=3,
        description="Center (a mesh's or a plane's frame origin) [m]; the origin if omitted.",
    )
    orientation: list[Finite] | None = Field(
        default=None, min_length=4, max_length=4, description="Unit quaternion (x, y, z, w)."
    )
    rpy: list[Finite] | None = Field(
        default=None,
        min_length=3,
        max_length=3,
        description="Roll, pitch, yaw about the fixed x, y, z axes [rad].",
    )
    influence: InfluenceField = None
    name: ObstacleName = None

    @model_validator(mode="after")
    def _one_rotation(self) -> PlacedSpec:
        if self.orientation is not None and self.rpy is not None:
            raise PydanticCustomError(
                "invalid_pose", "give orientation or rpy, not both", {"field": "orientation"}
            )
        return self


class BoxSpec(PlacedSpec):
    """A filled box."""

    type: Literal["box"]
    size: list[Positive] = Field(
        min_length=3, max_length=3, description="Full side lengths (x, y, z) [m]."
    )


class CapsuleSpec(PlacedSpec):
    """A filled capsule along its local z axis."""

    type: Literal["capsule"]
    radius: Positive = Field(description="Radius [m].")
    length: Positive = Field(description="Axis length, hemispheres excluded [m].")


class CylinderSpec(PlacedSpec):
    """A filled cylinder along its local z axis."""

    type: Literal["cylinder"]
    radius: Positive = Field(description="Radius [m].")
    length: Positive = Field(description="Axis length [m].")


class BallSpec(PlacedSpec):
    """A sphere, filled or hollow (the robot inside)."""

    type: Literal["sphere"]
    radius: Positive = Field(description="Radius [m].")
    hollow: bool = Field(default=False, description="Whether the free space is inside the sphere.")


class ConeSpec(PlacedSpec):
    """A filled cone along its local z axis, centered on the middle of its axis (as MoveIt's)."""

    type: Literal["cone"]
    radius: Positive = Field(description="Radius of its base, at z = -length / 2 [m].")
    length: Positive = Field(description="Height, base to apex at z = +length / 2 [m].")


def _cap_items(cap: int, what: str) -> BeforeValidator:
    """A validator refusing a list of more than ``cap`` items (before reading them)."""

    def check(value: Any) -> Any:
        if isinstance(value, list) and len(value) > cap:
            raise PydanticCustomError(
                ErrorCode.TOO_LARGE.value,
                "{count} {what} are above the cap of {cap} {what} per mesh",
                {"count": len(value), "what": what, "cap": cap},
            )
        return value

    return BeforeValidator(check)


Vertex = Annotated[list[Finite], Field(min_length=3, max_length=3)]
"""A point ``[x, y, z]`` [m]."""
TriangleIndices = Annotated[list[Annotated[int, Field(ge=0)]], Field(min_length=3, max_length=3)]
"""Three vertex indices ``[i, j, k]`` of a triangle, from 0."""


class MeshSpec(PlacedSpec):
    """A triangle mesh, exactly as given (not its convex hull): a surface, as MoveIt's."""

    type: Literal["mesh"]
    vertices: Annotated[
        list[Vertex],
        _cap_items(world_caps.MAX_MESH_VERTICES, "vertices"),
        Field(
            min_length=3,
            description=(
                "Vertices [x, y, z] in the mesh's frame [m], at most "
                f"{world_caps.MAX_MESH_VERTICES}."
            ),
            json_schema_extra={"maxItems": world_caps.MAX_MESH_VERTICES},
        ),
    ]
    triangles: Annotated[
        list[TriangleIndices],
        _cap_items(world_caps.MAX_MESH_TRIANGLES, "triangles"),
        Field(
            min_length=1,
            description=(
                "Triangles, three indices into vertices each, not collinear, at most "
                f"{world_caps.MAX_MESH_TRIANGLES} (and "
                f"{world_caps.MAX_WORLD_TRIANGLES} in the whole world)."
            ),
            json_schema_extra={"maxItems": world_caps.MAX_MESH_TRIANGLES},
        ),
    ]


class PlaneSpec(PlacedSpec):
    """MoveIt's plane: two-sided and thin, a x + b y + c z + d = 0 in its frame."""

    type: Literal["plane"]
    coefficients: list[Finite] = Field(
        min_length=4,
        max_length=4,
        description=(
            "[a, b, c, d] of a x + b y + c z + d = 0, (a, b, c) not zero, in the frame placed "
            "by position and orientation or rpy (the world's if omitted)."
        ),
    )


def _obstacle_tag(value: Any) -> str | None:
    kind = value.get("type") if isinstance(value, dict) else getattr(value, "type", None)
    return f"{kind}_obstacle" if kind in OBSTACLE_KINDS else None


ObstacleField = Annotated[
    Annotated[BoxSpec, Tag("box_obstacle")]
    | Annotated[CapsuleSpec, Tag("capsule_obstacle")]
    | Annotated[CylinderSpec, Tag("cylinder_obstacle")]
    | Annotated[ConeSpec, Tag("cone_obstacle")]
    | Annotated[MeshSpec, Tag("mesh_obstacle")]
    | Annotated[PlaneSpec, Tag("plane_obstacle")]
    | Annotated[BallSpec, Tag("sphere_obstacle")],
    Discriminator(
        _obstacle_tag,
        custom_error_type="invalid_obstacle",
        custom_error_message=(
            "an obstacle must be an object whose type is one of: " + ", ".join(OBSTACLE_KINDS)
        ),
    ),
]
"""A box, capsule, cylinder, cone, mesh, plane or sphere obstacle, by its ``type``."""


class WorldVersion(WireModel):
    """Which version of a shared world an answer used."""

    model_config = ConfigDict(frozen=True)

    name: str = Field(description="The shared world's name.")
    version: int = Field(description="Its version: each update is one more.")
    sha256: str = Field(description="SHA-256 of the world's canonical JSON.")


class ObjectPoseSpec(Message):
    """The pose of a MoveIt collision object in the world."""

    position: list[Finite] = Field(min_length=3, max_length=3, description="Position [m].")
    orientation: list[Finite] = Field(
        min_length=4, max_length=4, description="Quaternion (x, y, z, w)."
    )


ObstacleNameText = Annotated[str, Field(min_length=1, max_length=128)]
"""A collision object's id."""


class WorldSpec(Message):
    """An inline world: spheres and, optionally, other obstacles."""

    spheres: list[SphereSpec] = Field(
        default_factory=list,
        description=f"Spherical obstacles; with obstacles, at most {MAX_OBSTACLES} in all.",
    )
    obstacles: list[ObstacleField] = Field(
        default_factory=list,
        description=(
            "Boxes, capsules, cylinders, cones, triangle meshes, planes and spheres with a pose."
        ),
    )
    object_poses: dict[ObstacleNameText, ObjectPoseSpec] | None = Field(
        default=None,
        description=(
            "Poses of MoveIt collision objects whose shapes are the obstacles named id or "
            "id#k (kept so that a later scene diff's MOVE moves them as MoveIt does); the "
            "planners do not read them."
        ),
    )

    @model_validator(mode="after")
    def _cap_obstacles(self) -> WorldSpec:
        count = len(self.spheres) + len(self.obstacles)
        if count > MAX_OBSTACLES:
            raise PydanticCustomError(
                ErrorCode.TOO_LARGE.value,
                "{count} obstacles are above the cap of {cap} obstacles",
                {"count": count, "cap": MAX_OBSTACLES},
            )
        triangles = sum(len(o.triangles) for o in self.obstacles if isinstance(o, MeshSpec))
        if triangles > world_caps.MAX_WORLD_TRIANGLES:
            raise PydanticCustomError(
                ErrorCode.TOO_LARGE.value,
                "{count} mesh triangles are above the cap of {cap} triangles per world",
                {"count": triangles, "cap": world_caps.MAX_WORLD_TRIANGLES},
            )
        return self


def _world_tag(value: Any) -> str | None:
    if isinstance(value, str):
        return SHIPPED_WORLD_TAG
    if isinstance(value, dict | WorldSpec):
        return INLINE_WORLD_TAG
    return None


WorldField = Annotated[
    Annotated[str, Tag(SHIPPED_WORLD_TAG)] | Annotated[WorldSpec, Tag(INLINE_WORLD_TAG)],
    Discriminator(
        _world_tag,
        custom_error_type="invalid_world",
        custom_error_message=(
            'world must be the name of a shipped world or an object {"spheres": [...]}'
        ),
    ),
]
"""A shipped world by name, or an inline world."""


class UrdfRobotSpec(Message):
    """A robot from a URDF file on the service's host.

    Allowed only when the service was started with ``armplan serve --allow-urdf DIR``: the
    file and the package folders, symlinks and ``..`` resolved, must lie inside such a folder.
    """

    urdf: str = Field(
        min_length=1,
        max_length=4096,
        description=(
            "Absolute path of the URDF file on the service's host, inside a folder the "
            "service allows (armplan serve --allow-urdf DIR)."
        ),
    )
    tool_frame: str = Field(
        min_length=1, max_length=256, description="Frame whose origin is the tool point."
    )
    package_dirs: list[Annotated[str, Field(min_length=1, max_length=4096)]] = Field(
        default_factory=list,
        max_length=MAX_PACKAGE_DIRS,
        description=(
            "Folders holding the packages of package:// mesh paths, also inside the allowed "
            "folders; the URDF's own folder is always searched."
        ),
    )
    task_dim: Literal[2, 3] = Field(
        default=3,
        description=(
            "Goal coordinates: 3 for a spatial arm, 2 for a robot that moves in the plane z = 0."
        ),
    )
    locked_joints: list[JointName] = Field(
        default_factory=list,
        max_length=MAX_LOCKED_JOINTS,
        description=(
            "Joints the planning model locks (e.g. a gripper's fingers), at their neutral value "
            "unless the request's fixed_joints gives others."
        ),
    )

    @property
    def name(self) -> str:
        """The robot's name in replies: ``urdf:`` and the file's stem."""
        return URDF_ROBOT_PREFIX + PurePath(self.urdf).stem


class GoalSpec(Message):
    """A goal given as an object: a tool pose (either part may be left out) or a configuration.

    ``{"position": [x, y, z], "orientation": [qx, qy, qz, qw]}`` (or ``"rpy"``) fixes the tool
    frame's pose, a position or an orientation alone leaves the other free;
    ``{"configuration": [q1, ...]}`` is a joint goal.
    """

    position: list[Finite] | None = Field(
        default=None,
        min_length=2,
        max_length=3,
        description="Tool position, task_dim values [m]; any position if omitted.",
    )
    orientation: list[Finite] | None = Field(
        default=None,
        min_length=4,
        max_length=4,
        description="Tool orientation as a quaternion [qx, qy, qz, qw] (normalized).",
    )
    rpy: list[Finite] | None = Field(
        default=None,
        min_length=3,
        max_length=3,
        description="Tool orientation as roll, pitch, yaw about the fixed x, y, z axes [rad].",
    )
    configuration: list[Finite] | None = Field(
        default=None,
        description="A joint goal, one value per joint [rad] or [m], inside the joint limits.",
    )

    @model_validator(mode="after")
    def _one_goal(self) -> GoalSpec:
        if self.orientation is not None and self.rpy is not None:
            raise PydanticCustomError(
                "invalid_goal", "give orientation or rpy, not both", {"field": "orientation"}
            )
        pose = (self.position, self.orientation, self.rpy)
        if self.configuration is not None and any(v is not None for v in pose):
            raise PydanticCustomError(
                "invalid_goal",
                "a configuration goal takes no position, orientation or rpy",
                {"field": "configuration"},
            )
        if self.configuration is None and all(v is None for v in pose):
            raise PydanticCustomError(
                "invalid_goal",
                "goal must give one of position, orientation, rpy (a pose) or configuration",
                {"field": "position"},
            )
        return self


def _goal_tag(value: Any) -> str | None:
    if isinstance(value, list):
        return POSITION_GOAL_TAG
    if isinstance(value, dict | GoalSpec):
        return OBJECT_GOAL_TAG
    return None


GoalField = Annotated[
    Annotated[list[Finite], Tag(POSITION_GOAL_TAG)] | Annotated[GoalSpec, Tag(OBJECT_GOAL_TAG)],
    Discriminator(
        _goal_tag,
        custom_error_type="invalid_goal",
        custom_error_message=(
            "goal must be a tool position [x, y(, z)] or an object with position, "
            "orientation or rpy, or configuration"
        ),
    ),
]
"""A goal: a tool position (a list), or a pose or configuration (an object)."""


def _robot_tag(value: Any) -> str | None:
    if isinstance(value, str):
        return NAMED_ROBOT_TAG
    if isinstance(value, dict | UrdfRobotSpec):
        return URDF_ROBOT_TAG
    return None


RobotField = Annotated[
    Annotated[str, Field(max_length=64), Tag(NAMED_ROBOT_TAG)]
    | Annotated[UrdfRobotSpec, Tag(URDF_ROBOT_TAG)],
    Discriminator(
        _robot_tag,
        custom_error_type="invalid_robot",
        custom_error_message=(
            'robot must be a robot name or an object {"urdf": "/path/robot.urdf", '
            '"tool_frame": "..."}'
        ),
    ),
]
"""A robot by name, or a URDF robot."""


MAX_ATTACHED_OBJECTS: Final = 16
"""Most objects a request's robot may hold (``attached_objects``)."""
MAX_ATTACHED_SHAPES: Final = 64
"""Most shapes of a request's attached objects, all objects together."""
MAX_TOUCH_LINKS: Final = 64
"""Most ``touch_links`` of one attached object."""
MAX_ALLOWED_COLLISIONS: Final = 1024
"""Most pairs of a request's ``allowed_collisions``."""
CollisionName = Annotated[str, Field(min_length=1, max_length=256)]
"""A name of ``allowed_collisions``: a link, an attached object's id or a world obstacle."""


class AttachedObjectSpec(Message):
    """An object the robot holds: shapes fixed to one of its links.

    Its shapes become collision bodies of the robot, named ``<id>_<k>``: with whole-body
    protection (the spatial arms' default), every planner, the inverse kinematics and the
    safety filter keep them clear of the world and (with self-collision) of every body of the
    robot but those of ``link_name`` and ``touch_links``.
    """

    id: str = Field(
        min_length=1,
        max_length=128,
        description="Unique name of the object (not a link's name), e.g. in allowed_collisions.",
    )
    link_name: CollisionName = Field(description="The link of the robot that holds it.")
    shapes: list[dict[str, Any]] = Field(
        min_length=1,
        max_length=MAX_ATTACHED_SHAPES,
        description=(
            "Its shapes, obstacles of the world format (box, sphere, capsule, cylinder, cone, "
            "mesh, as in world.obstacles; a mesh is held as its convex hull, a plane or a "
            "hollow sphere is refused), each posed (position, orientation or rpy) in the "
            "link's frame; influence may be left out and is not used."
        ),
    )
    touch_links: list[CollisionName] = Field(
        default_factory=list,
        max_length=MAX_TOUCH_LINKS,
        description=(
            "Links whose bodies it may touch (e.g. the fingers that grasp it); link_name's "
            "bodies are never checked against it either."
        ),
    )


def _cap_attached_shapes(value: list[AttachedObjectSpec] | None) -> list[AttachedObjectSpec] | None:
    count = sum(len(o.shapes) for o in value or ())
    if count > MAX_ATTACHED_SHAPES:
        raise PydanticCustomError(
            ErrorCode.TOO_LARGE.value,
            "{count} attached shapes are above the cap of {cap} shapes",
            {"count": count, "cap": MAX_ATTACHED_SHAPES},
        )
    return value


AttachedObjectsField = Annotated[
    list[AttachedObjectSpec] | None,
    Field(
        max_length=MAX_ATTACHED_OBJECTS,
        description=(
            'Objects the robot holds, each {"id": ..., "link_name": ..., "shapes": [...], '
            f'"touch_links": [...]}}, at most {MAX_ATTACHED_OBJECTS} objects and '
            f"{MAX_ATTACHED_SHAPES} shapes in all; none if omitted."
        ),
    ),
    AfterValidator(_cap_attached_shapes),
]
"""The objects a request's robot holds (``None``: none)."""
AllowedCollisionsField = Annotated[
    list[Annotated[list[CollisionName], Field(min_length=2, max_length=2)]] | None,
    Field(
        max_length=MAX_ALLOWED_COLLISIONS,
        description=(
            "Pairs [name_a, name_b] that are never checked against each other: names of the "
            "robot's links, of attached objects (their id) or of the world's obstacles (their "
            "name, else their label, e.g. box 0); a name is matched against the links first, "
            "then the attached objects. Two links: their self pairs are left out; a link or "
            "an object and an obstacle: those rows are left out of every distance. None if "
            "omitted."
        ),
    ),
]
"""The pairs of names a request never checks (``None``: none)."""


class RobotRequest(Protocol):
    """A request that names a robot and the variant of it to load (plan, IK, sweep, filter)."""

    @property
    def robot(self) -> str | UrdfRobotSpec:
        """The robot's name, or its URDF file."""

    @property
    def collision_model(self) -> str | None:
        """The collision model asked for (``None``: the robot's default)."""

    @property
    def fixed_joints(self) -> Mapping[str, float] | None:
        """The values of locked joints asked for [rad] or [m] (``None``: neutral)."""

    @property
    def attached_objects(self) -> list[AttachedObjectSpec] | None:
        """The objects the robot holds (``None``: none)."""

    @property
    def allowed_collisions(self) -> list[list[str]] | None:
        """The pairs of names never checked (``None``: none)."""


class PotentialSpec(Message):
    """Shape and weight of the total potential ``U = U_attr + α Σ U_rep``."""

    shape: ShapeName | None = Field(
        default=None,
        description=(
            "Attractive shape; quadratic if omitted, except the CLF-CBF planner's CLF on "
            "spatial arms, conic (V = |e|, which reaches the goal instead of slowing down "
            "near it)."
        ),
    )
    repulsive_weight: NonNegative = Field(default=1.0, description="Repulsive weight α.")

    def params(self) -> planners.PotentialParams:
        """The planners' potential parameters."""
        shape = planners.Shape(self.shape) if self.shape is not None else planners.Shape.QUADRATIC
        return planners.PotentialParams(shape, self.repulsive_weight)


class TargetFields(Message):
    """What plan and IK requests share: the robot, its world, the goal and how close counts.

    The goal is a tool position (a list), a pose, position or orientation of ``tool_frame``,
    or a joint configuration (an object); the margin and self-collision keep the robot clear.
    """

    version: Literal[1] = Field(default=PROTOCOL_VERSION, description="Protocol version.")
    id: str | None = Field(
        default=None, max_length=128, description="Caller's tag, echoed back in the reply."
    )
    robot: RobotField = Field(
        description=(
            "Robot name, e.g. point, two_link, panda or ur5 (see the robots key), or a URDF "
            "robot on the service's host (when the service allows it)."
        )
    )
    collision_model: CollisionModelField = None
    fixed_joints: FixedJointsField = None
    attached_objects: AttachedObjectsField = None
    allowed_collisions: AllowedCollisionsField = None
    goal: GoalField = Field(
        description=(
            "Tool position, task_dim values (2 for planar) [m]; or an object: "
            '{"position": [...], "orientation": [qx, qy, qz, qw]} (or "rpy": [r, p, y] [rad]), '
            'either part may be left out, or {"configuration": [q1, ...]} (a joint goal).'
        )
    )
    tool_frame: str | None = Field(
        default=None,
        min_length=1,
        max_length=256,
        description=(
            "Frame of the robot the goal is about (any frame of its model); the robot's tool "
            "frame if omitted."
        ),
    )
    world: WorldField = Field(
        default="sphereworld", description="A shipped world by name, or an inline world."
    )
    goal_tolerance: Positive | None = Field(
        default=None,
        description=(
            "A stop this close to the goal position is converged [m]; 0.01 on planar robots "
            f"and {planners.SPATIAL_GOAL_TOLERANCE:g} on spatial arms (whose plans stop at the "
            "first point within every tolerance) if omitted."
        ),
    )
    orientation_tolerance: Positive = Field(
        default=0.01, description="A pose or orientation goal is reached within this angle [rad]."
    )
    joint_tolerance: Positive = Field(
        default=1e-3,
        description="A configuration goal is reached with every joint this close [rad] or [m].",
    )
    orientation_weight: Positive = Field(
        default=DEFAULT_ORIENTATION_WEIGHT,
        description=(
            "Weight of the orientation error against the position error in a pose goal's "
            "error [m/rad]: the default counts a rotation as the displacement of a point "
            "0.3 m from the frame."
        ),
    )
    margin: NonNegative | None = Field(
        default=None,
        description=(
            "Clearance margin [m]: the barriers keep d - margin >= 0 (the reply's clearances "
            "stay true distances; a start touching an obstacle is start_in_collision, one clear "
            "of contact but closer than the margin is led out of the margin first, with a "
            "warning); "
            f"0 on planar robots and {planners.SPATIAL_MARGIN:g} on spatial arms if omitted."
        ),
    )
    self_collision: bool | None = Field(
        default=None,
        description=(
            "Keep the robot's own collision bodies apart (the pairs its SRDF does not disable, "
            "adjacent links left out), whole-body protection only; on for spatial arms with "
            "body protection if omitted."
        ),
    )
    protect: ProtectName | None = Field(
        default=None,
        description=(
            "Keep the tool point or every collision body clear (the point robot's body is its "
            "point; body is refused, invalid_request, for a robot without collision "
            "geometry); the robot's default (tool for planar robots and robots without "
            "collision geometry, body for spatial arms) if omitted."
        ),
    )

    @property
    def robot_name(self) -> str:
        """The robot's name in the reply: its name, or ``urdf:<stem>`` for a URDF robot."""
        return self.robot if isinstance(self.robot, str) else self.robot.name

    def margin_for(self, robot: robots.Robot) -> float:
        """The clearance margin in force on ``robot`` [m]."""
        if self.margin is not None:
            return self.margin
        return planners.SPATIAL_MARGIN if robot.spatial else 0.0

    def target(self, robot: robots.Robot) -> goals.Goal:
        """The goal of the request on ``robot``.

        Raises:
            robots.ConfigurationError: A position or configuration the robot cannot take.
            goals.GoalError: An unknown tool frame, or an orientation on a planar robot.
        """
        from armplan import goals

        goal = self.goal
        if isinstance(goal, list):
            return goals.Goal.position_goal(robot, goal, self.tool_frame)
        if goal.configuration is not None:
            return goals.Goal.configuration_goal(robot, goal.configuration)
        rotation = None
        if goal.orientation is not None:
            rotation = goals.rotation_from_quaternion(goal.orientation)
        elif goal.rpy is not None:
            rotation = goals.rotation_from_rpy(goal.rpy)
        return goals.Goal.pose_goal(
            robot, goal.position, rotation, self.tool_frame, self.orientation_weight
        )


class PlanRequest(TargetFields):
    """A plan request.

    ``epsilon`` and ``nb_steps`` default to the classic values of the chosen planner
    (potential: ε = 0.01, 1000 steps; clfcbf: ε = 0.5, 20 steps, or ε = 0.05, 1000 steps on
    spatial arms). ``c_v``, ``c_h``, ``m``, ``velocity_bound`` and ``joint_limits`` are read by
    the CLF-CBF planner only.
    """

    planner: PlannerName = Field(description="Planner.")
    start: list[Finite] = Field(
        description="Start configuration, one value per joint [m] or [rad]."
    )
    potential: PotentialSpec = Field(
        default_factory=PotentialSpec, description="Potential shape and repulsive weight."
    )
    epsilon: Positive | None = Field(
        default=None, description="Step size ε; the planner's classic default if omitted."
    )
    nb_steps: NbSteps | None = Field(
        default=None,
        description=(
            f"Most points of the path, start included, at most {MAX_NB_STEPS}; the planner's "
            "classic default if omitted."
        ),
        json_schema_extra={"maximum": MAX_NB_STEPS},
    )
    time_limit: TimeLimit | None = Field(
        default=None,
        description=(
            f"Compute deadline of the plan [s], at most {MAX_TIME_LIMIT_S:g} (the default): "
            "past it the plan stops timed_out with its path so far."
        ),
        json_schema_extra={"maximum": MAX_TIME_LIMIT_S},
    )
    tolerance: NonNegative = Field(default=1e-3, description="Stop when |control| < tolerance.")
    progress_window: int | None = Field(
        default=None,
        ge=0,
        le=MAX_NB_STEPS,
        description=(
            "No-progress rule of a potential or clfcbf plan [steps]: the plan stops stalled "
            "where its best goal error (the distance to a position goal, the norm of a pose or "
            f"configuration goal's error) has fallen by less than {PROGRESS_RATIO * 100:g}% over "
            "this many steps while farther than ten times the goal's tolerances from it, so "
            "that a stuck plan gives way to the fallback early; 0 for no such stop. "
            f"{SPATIAL_PROGRESS_WINDOW} on spatial arms and off on planar robots if omitted."
        ),
    )
    c_v: Positive = Field(default=1.0, description="CLF rate c_V (clfcbf).")
    c_h: Positive = Field(default=1.0, description="CBF rate c_h (clfcbf).")
    m: Positive | None = Field(
        default=None,
        description=(
            "CLF slack weight (clfcbf); if omitted, the repulsive weight α on planar robots "
            f"and {planners.SPATIAL_SLACK_WEIGHT:g} on spatial arms."
        ),
    )
    velocity_bound: Positive | list[Positive] | None = Field(
        default=None,
        description=(
            "Bound on each joint velocity (clfcbf) [rad/s] or [m/s]: one number for every "
            "joint, or one per joint (e.g. the URDF's limits, from the robots key)."
        ),
    )
    joint_limits: bool | None = Field(
        default=None,
        description=(
            "Add the joint limits as barrier rows (clfcbf); if omitted, yes on spatial arms "
            "and no on planar robots."
        ),
    )
    trajectory: bool | None = Field(
        default=None,
        description=(
            "Also time the plan: its path simplified with certified shortcuts, a curve "
            "fitted through what is left and checked clear by the margin, then timed "
            "optimally with TOPP-RA within the joint velocity and acceleration limits; the "
            "reply's trajectory. On for spatial arms and off for planar robots if omitted."
        ),
    )
    velocity_scale: ScaleField = Field(
        default=1.0, description="Multiplies every joint velocity limit (trajectory), (0, 1]."
    )
    acceleration_scale: ScaleField = Field(
        default=1.0,
        description="Multiplies every joint acceleration limit (trajectory), (0, 1].",
    )
    velocity_limits: list[Positive] | None = Field(
        default=None,
        description=(
            "Joint velocity limits of the trajectory, one per joint [rad/s] or [m/s]; the "
            "URDF's if omitted."
        ),
    )
    acceleration_limits: list[Positive] | None = Field(
        default=None,
        description=(
            "Joint acceleration limits of the trajectory, one per joint [rad/s²]; the robot's "
            "documented defaults if omitted (the Panda's from Franka's datasheet)."
        ),
    )
    trajectory_rate: TrajectoryRate = Field(
        default=100.0,
        description=f"Samples per second of the trajectory's points [Hz], at most {MAX_RATE_HZ:g}.",
        json_schema_extra={"maximum": MAX_RATE_HZ},
    )
    fallback: FallbackName | None = Field(
        default=None,
        description=(
            "When a potential or clfcbf plan ends stalled, collision, infeasible, diverged or "
            "max_steps short of the goal, plan again with RRT-Connect (within what is left of "
            "time_limit) and answer that plan; the reply's planner_used and local_attempt say "
            "so. On (rrtconnect) for spatial arms and off (none) for planar robots if omitted."
        ),
    )
    seed: int = Field(
        default=0,
        ge=0,
        le=MAX_SEED,
        description=(
            "Seed of RRT-Connect (planner rrtconnect or the fallback) and of its "
            "inverse-kinematics seeds: the same seed gives the same plan."
        ),
    )
    ik: bool = Field(
        default=False,
        description=(
            "Solve the goal by inverse kinematics first (as the ik key does, the start as the "
            "first seed, within min(time_limit, 1 s)) and plan in joint space to that "
            "configuration; a goal no seed reaches ends the plan unreachable (timed_out when "
            "the solve ran out of time), with the solve's reason."
        ),
    )
    trace: bool = Field(
        default=False,
        description=(
            "Also answer the plan's safety trace: per point V, δ, the smallest barrier value "
            "and the rows that held (enforced, and tight in the step taken), joint limit and "
            "velocity rows; the gradient planner's attractive and repulsive gradients. "
            "potential and clfcbf plans only (null for a plan of rrtconnect)."
        ),
    )
    progress: bool = Field(
        default=False,
        description=(
            f"Send intermediate replies while planning (step, distance to the goal, smallest "
            f"clearance so far; at most {PROGRESS_RATE_HZ:g} a second, marked by the "
            f"attachment {PROGRESS_ATTACHMENT.decode()!r}) before the final one, which is the "
            "same as without progress; potential and clfcbf plans only."
        ),
    )
    provenance: bool = Field(
        default=False,
        description=(
            "Also answer what planned it: the worker's versions, a SHA-256 of every URDF, "
            "mesh and world file read, and the world as planned (armplan plan --save)."
        ),
    )
    visualize: bool = Field(
        default=False,
        description=(
            "Also draw the plan, animated, in meshcat on a page of its own; the reply's "
            "viewer_url is that page (served by the answering worker on its host, on "
            "127.0.0.1 only, for viewer_ttl_s)."
        ),
    )

    def trajectory_for(self, robot: robots.Robot) -> bool:
        """Whether the plan is timed: ``trajectory``, else yes on spatial arms."""
        return robot.spatial if self.trajectory is None else self.trajectory

    def fallback_for(self, robot: robots.Robot) -> bool:
        """Whether a failed local plan falls back to RRT-Connect: else yes on spatial arms."""
        if self.fallback is None:
            return robot.spatial
        return self.fallback == "rrtconnect"

    def descent_params(self, defaults: planners.DescentParams) -> planners.DescentParams:
        """Loop parameters, with the planner's defaults where the request has none.

        Args:
            defaults: The planner's defaults for the robot (``default_descent``).
        """
        return planners.DescentParams(
            epsilon=self.epsilon if self.epsilon is not None else defaults.epsilon,
            nb_steps=self.nb_steps if self.nb_steps is not None else defaults.nb_steps,
            time_limit=self.time_limit if self.time_limit is not None else MAX_TIME_LIMIT_S,
            tolerance=self.tolerance,
            goal_tolerance=(
                self.goal_tolerance if self.goal_tolerance is not None else defaults.goal_tolerance
            ),
            orientation_tolerance=self.orientation_tolerance,
            joint_tolerance=self.joint_tolerance,
            stop_at_goal=defaults.stop_at_goal,
            progress_window=(
                defaults.progress_window
                if self.progress_window is None
                else self.progress_window or None
            ),
            progress_ratio=defaults.progress_ratio,
        )

    def clfcbf_params(self) -> planners.ClfCbfParams:
        """QP weights of the CLF-CBF planner."""
        shape = self.potential.shape
        return planners.ClfCbfParams(
            c_v=self.c_v,
            c_h=self.c_h,
            m=self.m,
            velocity_bound=(
                tuple(self.velocity_bound)
                if isinstance(self.velocity_bound, list)
                else self.velocity_bound
            ),
            joint_limits=self.joint_limits,
            clf_shape=None if shape is None else planners.Shape(shape),
        )


class IkRequest(TargetFields):
    """An inverse-kinematics request: a configuration that puts ``tool_frame`` at the goal.

    The answer is inside the joint limits and clear of the obstacles and of the robot itself
    by the margin; it is searched from several seeds (``initial`` first, then random ones
    from ``seed``) within ``time_limit``.
    """

    initial: list[Finite] | None = Field(
        default=None,
        description=(
            "A first guess, one value per joint [rad] or [m]; random seeds only if omitted."
        ),
    )
    attempts: int = Field(
        default=8, ge=1, le=MAX_IK_ATTEMPTS, description="Seeds tried, the initial guess first."
    )
    seed: int = Field(default=0, ge=0, description="Seed of the random seeds (reproducible).")
    time_limit: TimeLimit = Field(
        default=1.0,
        description=f"Compute budget of the whole solve [s], at most {MAX_TIME_LIMIT_S:g}.",
        json_schema_extra={"maximum": MAX_TIME_LIMIT_S},
    )

    def goal_tolerance_for(self, robot: robots.Robot) -> float:
        """The position tolerance in force on ``robot`` [m]."""
        if self.goal_tolerance is not None:
            return self.goal_tolerance
        return planners.SPATIAL_GOAL_TOLERANCE if robot.spatial else 0.01


Index = Annotated[int, Field(ge=0)]
"""An index into a world's starts or goals."""


def _default_planners() -> list[LocalPlannerName]:
    return ["potential"]


def _default_shapes() -> list[ShapeName]:
    return ["quadratic"]


class SweepRequest(Message):
    """A parameter sweep: one plan per (planner, shape, α, ε, start, goal) cell.

    The starts are the world's starts (point robot) or theta starts (two-link arm); the goals
    are the world's goals. The point robot's gradient cells in a world of spheres run together
    as arrays; every other cell is planned one at a time.
    """

    version: Literal[1] = Field(default=PROTOCOL_VERSION, description="Protocol version.")
    id: str | None = Field(
        default=None, max_length=128, description="Caller's tag, echoed back in the reply."
    )
    robot: Literal["point", "two_link"] = Field(description="Robot: point or two_link.")
    collision_model: CollisionModelField = None
    fixed_joints: FixedJointsField = None
    world: WorldField = Field(
        default="sphereworld",
        description=(
            "A shipped world by name, or an inline world (its starts and goals are planned)."
        ),
    )
    planner: list[LocalPlannerName] = Field(
        default_factory=_default_planners, min_length=1, description="Planners to cross."
    )
    shape: list[ShapeName] = Field(
        default_factory=_default_shapes,
        min_length=1,
        description="Attractive shapes to cross.",
    )
    repulsive_weight: list[NonNegative] = Field(
        min_length=1, description="Repulsive weights α to cross."
    )
    epsilon: list[Positive] = Field(min_length=1, description="Step sizes ε to cross.")
    nb_steps: NbSteps = Field(
        default=1000,
        description=f"Most points of every path, start included, at most {MAX_NB_STEPS}.",
        json_schema_extra={"maximum": MAX_NB_STEPS},
    )
    time_limit: TimeLimit | None = Field(
        default=None,
        description=(
            f"Compute deadline of the whole sweep [s], at most {MAX_TIME_LIMIT_S:g} (the "
            "default): past it the cells still running end timed_out."
        ),
        json_schema_extra={"maximum": MAX_TIME_LIMIT_S},
    )
    tolerance: NonNegative = Field(default=1e-3, description="Stop when |control| < tolerance.")
    goal_tolerance: Positive = Field(
        default=0.01, description="A stop this close to the goal is converged [m]."
    )
    starts: list[Index] | None = Field(
        default=None,
        min_length=1,
        description="Indices of the starts, from 0 (printed tables number them from 1); every "
        "start if omitted.",
    )
    goals: list[Index] | None = Field(
        default=None,
        min_length=1,
        description="Indices of the goals, from 0 (printed tables show goal 0 as g1); every "
        "goal if omitted.",
    )

    @property
    def attached_objects(self) -> None:
        """A sweep's robots hold no objects."""
        return None

    @property
    def allowed_collisions(self) -> None:
        """A sweep allows no collisions."""
        return None

    def grid(self) -> SweepGrid:
        """The planners' sweep grid.

        Raises:
            planners.PlannerError: A value the planners reject.
        """
        from planners.sweep import SweepGrid

        return SweepGrid(
            tuple(self.repulsive_weight),
            tuple(self.epsilon),
            tuple(planners.Shape(s) for s in self.shape),
            tuple(self.planner),
            self.nb_steps,
            self.tolerance,
            self.goal_tolerance,
            self.time_limit if self.time_limit is not None else MAX_TIME_LIMIT_S,
        )


def _nullable(values: NDArray[np.float64]) -> Any:
    """``values`` as nested lists of Python floats, ``None`` where not finite."""
    import numpy as np

    values = np.asarray(values, dtype=np.float64)
    if np.isfinite(values).all():
        return values.tolist()
    out = values.astype(object)
    out[~np.isfinite(values)] = None
    return out.tolist()


def _finite_or_none(value: float) -> float | None:
    return value if math.isfinite(value) else None


class TraceReply(WireModel):
    """A plan's safety trace (``"trace": true``): arrays with one row per path point."""

    model_config = ConfigDict(frozen=True)

    clf_value: list[float | None] = Field(description="V: the attractive potential per point.")
    slack: list[float | None] = Field(description="The CLF slack δ per point (null without).")
    min_barrier: list[float | None] = Field(
        description="Smallest barrier value h = d − margin per point [m]."
    )
    rows: list[list[int]] = Field(
        description="Per point, the barrier rows the QP enforced (the gradient planner: the "
        "rows inside their influence), as indices into row_labels, −1 padded."
    )
    rows_h: list[list[float | None]] = Field(description="Their h [m], null padded.")
    rows_tight: list[list[bool]] = Field(
        description="Whether each was at its bound in the step taken from the point."
    )
    row_labels: list[str] = Field(
        description="Every barrier row: body / obstacle, body / body (self) or body / enclosure."
    )
    joint_limits: list[list[int]] = Field(
        description="Per point and joint: −1 / +1 when its lower / upper limit row was tight."
    )
    velocity_limits: list[list[int]] = Field(
        description="Per point and joint: −1 / +1 when its velocity bound was tight."
    )
    attractive_gradient: list[list[float | None]] | None = Field(
        default=None, description="Gradient planner: the joint-space gradient of U_attr."
    )
    repulsive_gradient: list[list[float | None]] | None = Field(
        default=None, description="Gradient planner: its repulsive part α ∇U_rep."
    )

    @classmethod
    def from_trace(cls, trace: SafetyTrace) -> TraceReply:
        """The reply of a computed trace."""
        t = trace
        return cls.model_construct(
            clf_value=_nullable(t.clf_value),
            slack=_nullable(t.slack),
            min_barrier=_nullable(t.min_barrier),
            rows=t.rows.tolist(),
            rows_h=_nullable(t.rows_h),
            rows_tight=t.rows_tight.tolist(),
            row_labels=list(t.row_labels),
            joint_limits=t.joint_limits.astype(int).tolist(),
            velocity_limits=t.velocity_limits.astype(int).tolist(),
            attractive_gradient=(
                None if t.attractive_gradient is None else _nullable(t.attractive_gradient)
            ),
            repulsive_gradient=(
                None if t.repulsive_gradient is None else _nullable(t.repulsive_gradient)
            ),
        )


class TrajectoryPoint(WireModel):
    """One point of a trajectory, as ROS's ``trajectory_msgs/JointTrajectoryPoint``."""

    model_config = ConfigDict(frozen=True)

    positions: list[float] = Field(description="Joint positions [rad] or [m].")
    velocities: list[float] = Field(description="Joint velocities [rad/s] or [m/s].")
    accelerations: list[float] = Field(description="Joint accelerations [rad/s²].")
    time_from_start: float = Field(description="Time of the point from the start [s].")


class TrajectoryReply(WireModel):
    """A plan timed within joint limits, as ROS's ``trajectory_msgs/JointTrajectory``."""

    model_config = ConfigDict(frozen=True)

    status: Literal["optimal", "polyline", "path_not_clear", "still"] = Field(
        description=(
            "optimal: TOPP-RA on the certified curve; polyline: the certified straight "
            "segments, rest to rest at each corner; path_not_clear: only the path's certified "
            "prefix is timed; still: the path does not move."
        )
    )
    reason: str = Field(description="One sentence on how it was timed, with the numbers.")
    joint_names: list[str] = Field(description="Joints, in the order of every point's values.")
    points: list[TrajectoryPoint] = Field(
        description="Points at the request's trajectory_rate, and the exact end point."
    )
    duration: float = Field(description="Time of the last point [s].")
    path_length: float = Field(description="Joint-space length of the timed curve [rad].")
    peak_velocity: list[float] = Field(description="Largest |velocity| per joint [rad/s].")
    peak_acceleration: list[float] = Field(description="Largest |acceleration| per joint [rad/s²].")
    velocity_limits: list[float] = Field(description="The velocity limits used [rad/s].")
    acceleration_limits: list[float] = Field(description="The acceleration limits used [rad/s²].")
    min_clearance: float | None = Field(
        description=(
            "Smallest true distance along the timed curve, obstacles and self pairs, from "
            "its certified check [m] (null without obstacles)."
        )
    )
    waypoints: int = Field(description="Points of the simplified path the curve goes through.")
    timing_s: float = Field(description="Time spent simplifying and timing [s].")

    @classmethod
    def from_trajectory(cls, trajectory: Trajectory) -> TrajectoryReply:
        """The reply of a computed trajectory."""
        t = trajectory
        points = [
            TrajectoryPoint.model_construct(
                positions=p.tolist(),
                velocities=v.tolist(),
                accelerations=a.tolist(),
                time_from_start=float(time),
            )
            for time, p, v, a in zip(
                t.times, t.positions, t.velocities, t.accelerations, strict=True
            )
        ]
        return cls.model_construct(
            status=t.status.value,
            reason=t.reason,
            joint_names=list(t.joint_names),
            points=points,
            duration=float(t.duration),
            path_length=float(t.path_length),
            peak_velocity=[float(v) for v in t.peak_velocity],
            peak_acceleration=[float(v) for v in t.peak_acceleration],
            velocity_limits=[float(v) for v in t.limits.velocity],
            acceleration_limits=[float(v) for v in t.limits.acceleration],
            min_clearance=_finite_or_none(float(t.min_clearance)),
            waypoints=len(t.waypoints),
            timing_s=float(t.timings.total),
        )


class LocalAttempt(WireModel):
    """The local plan that failed before a fallback answered, as it ended."""

    model_config = ConfigDict(frozen=True)

    planner: LocalPlannerName = Field(description="The local planner.")
    status: Status = Field(description="Why it stopped.")
    reason: str = Field(description="Its reason, with the numbers behind it.")
    steps: int = Field(description="Steps it took.")
    failed_step: int | None = Field(description="The step that failed, if one did.")
    final_distance: float | None = Field(description="Its last tool position to the goal [m].")
    planning_time_s: float = Field(description="Time it took [s].")

    @classmethod
    def of(cls, planner: LocalPlannerName, result: PlanResult, seconds: float) -> LocalAttempt:
        """The attempt of ``planner`` that ended as ``result`` after ``seconds`` [s]."""
        final = float(result.final_distance)
        return cls(
            planner=planner,
            status=Status(result.status),
            reason=str(result.reason),
            steps=int(result.steps),
            failed_step=None if result.failed_step is None else int(result.failed_step),
            final_distance=final if math.isfinite(final) else None,
            planning_time_s=float(seconds),
        )


class PlanResponse(WireModel):
    """A plan: the path and how it ended, with who planned it and how long it took."""

    model_config = ConfigDict(frozen=True)

    version: Literal[1] = Field(default=PROTOCOL_VERSION, description="Protocol version.")
    id: str | None = Field(default=None, description="The request's id, if it had one.")
    robot: str = Field(description="Robot name (urdf:<file stem> for a URDF robot).")
    planner: PlannerName = Field(description="Planner.")
    status: Status = Field(description="Why the plan stopped.")
    reason: str = Field(description="One sentence on why, with the numbers behind it.")
    succeeded: bool = Field(description="Whether the status is converged.")
    path: list[list[float | None]] = Field(description="Configurations, N × nq.")
    tool_path: list[list[float | None]] = Field(description="Tool positions, N × task_dim [m].")
    potential: list[float | None] = Field(
        description="Total potential U per point (null where undefined)."
    )
    clearance: list[float | None] = Field(
        description="Smallest signed obstacle distance per point [m]."
    )
    slack: list[float | None] | None = Field(
        description="CLF slack δ per point (clfcbf), else null."
    )
    steps: int = Field(description="Steps taken, N - 1.")
    min_clearance: float | None = Field(
        description="Smallest clearance along the path [m] (null without obstacles)."
    )
    final_distance: float | None = Field(
        description=(
            "Last tool position to the goal position [m] (the goal configuration's tool "
            "position for a joint goal; null for an orientation goal)."
        )
    )
    final_orientation_error: float | None = Field(
        default=None,
        description="Angle from the goal orientation at the end [rad]; null without one.",
    )
    final_joint_error: float | None = Field(
        default=None,
        description="Largest joint error at the end (joint goals) [rad] or [m]; else null.",
    )
    raw_path_length: float | None = Field(
        default=None,
        description=(
            "Joint-space length of the sampling planner's path as its trees joined it, before "
            "its certified shortcuts [rad] (rrtconnect); null for the local planners."
        ),
    )
    goal_reached: bool = Field(
        description=(
            "Whether the end is within every tolerance of the goal (goal_tolerance, "
            "orientation_tolerance, joint_tolerance)."
        )
    )
    goal_kind: Literal["position", "pose", "orientation", "configuration"] = Field(
        default="position", description="What the goal fixed."
    )
    trajectory: TrajectoryReply | None = Field(
        default=None, description="With trajectory: the plan timed within the limits."
    )
    trajectory_error: str | None = Field(
        default=None,
        description=(
            "With trajectory: why the plan's path could not be timed (e.g. it left the joint "
            "limits), the plan itself being in this reply; else null."
        ),
    )
    planner_used: PlannerName | None = Field(
        default=None,
        description=(
            "The planner whose plan this is: the request's, or rrtconnect when the fallback "
            "answered."
        ),
    )
    local_attempt: LocalAttempt | None = Field(
        default=None,
        description="When the fallback answered: the local plan that failed, as it ended.",
    )
    provenance: Provenance | None = Field(
        default=None,
        description="With provenance: versions, file hashes and the world as planned.",
    )
    world_version: WorldVersion | None = Field(
        default=None,
        description="The shared world's version planned in (null for shipped and inline worlds).",
    )
    trace: TraceReply | None = Field(
        default=None, description="With trace: the plan's safety trace (potential, clfcbf)."
    )
    ik_configuration: list[float] | None = Field(
        default=None,
        description=(
            "With ik: the configuration the plan went to (its joint goal, at which tool_frame "
            "meets the request's goal; the final errors are those of the joint-space plan); "
            "else null."
        ),
    )
    tool_frame: str | None = Field(default=None, description="The frame the goal was about.")
    margin: float = Field(default=0.0, description="Clearance margin in force [m].")
    self_collision: bool = Field(
        default=False, description="Whether the robot's own bodies were kept apart."
    )
    failed_step: int | None = Field(
        description="Point of a collision, divergence or QP failure, else null."
    )
    planning_time_s: float = Field(description="Time spent planning [s].")
    worker: str = Field(description="Id of the worker that planned.")
    viewer_url: str | None = Field(
        default=None,
        description=(
            "With visualize: this plan's own meshcat page, which shows this plan and no other "
            "(http://127.0.0.1:<port>/scenes/<scene id>, reachable on the worker's host only) "
            "for viewer_ttl_s, and then answers 410 Gone with a page saying it expired; null "
            "without visualize or when drawing failed."
        ),
    )
    viewer_ttl_s: float | None = Field(
        default=None,
        description=(
            "With visualize: how long viewer_url is kept from this reply [s] (the worker's "
            "armplan serve --scene-ttl), unless the worker draws --max-scenes newer plans "
            "first (the oldest expire first); null when viewer_url is."
        ),
    )
    viewer_error: str | None = Field(
        default=None,
        description=(
            "With visualize: why the plan could not be drawn (the plan is still in this "
            "reply); null otherwise."
        ),
    )
    warnings: list[str] = Field(
        default_factory=list,
        description=(
            "Sentences on what makes the request's goal unreachable, from the world's signed "
            "distances at the goal point: inside an obstacle, outside the enclosing (hollow) "
            "sphere, or on an obstacle's surface, e.g. 'goal [3.75, 0] is inside sphere 1 "
            "(d = -3 m): no plan can reach it'; empty when there is none."
        ),
    )

    @classmethod
    def from_result(
        cls,
        result: PlanResult,
        request: PlanRequest,
        worker: str,
        planning_time_s: float,
        *,
        viewer_url: str | None = None,
        viewer_error: str | None = None,
        viewer_ttl_s: float | None = None,
        warnings: list[str] | None = None,
        problem: Problem | None = None,
    ) -> PlanResponse:
        """The reply of ``request`` planned as ``result``.

        Every value is converted here to the exact type of its field (Python floats, ints,
        bools, ``None`` for non-finite numbers), so the model is built without validating it
        again: a 20,000-point reply would spend tens of milliseconds re-checking its floats.

        Args:
            result: The plan.
            request: What was asked (validated).
            worker: Id of the worker that planned.
            planning_time_s: Time spent planning [s].
            viewer_url: The plan's own page, if it was drawn.
            viewer_error: Why the plan could not be drawn, if drawing was asked and failed.
            viewer_ttl_s: How long the page is kept [s], if it was drawn.
            warnings: Why the goal cannot be reached, one sentence each; none if omitted.
            problem: What was planned (goal kind, frame, margin, self-collision in force).
        """
        goal = None if problem is None else problem.goal_spec
        return cls.model_construct(
            id=request.id,
            robot=request.robot_name,
            planner=request.planner,
            planner_used=request.planner,
            status=Status(result.status),
            reason=str(result.reason),
            succeeded=bool(result.succeeded),
            path=_nullable(result.path),
            tool_path=_nullable(result.tool_path),
            potential=_nullable(result.potential),
            clearance=_nullable(result.clearance),
            slack=None if result.slack is None else _nullable(result.slack),
            steps=int(result.steps),
            min_clearance=_finite_or_none(float(result.min_clearance)),
            final_distance=_finite_or_none(float(result.final_distance)),
            final_orientation_error=_finite_or_none(float(result.final_orientation_error)),
            final_joint_error=_finite_or_none(float(result.final_joint_error)),
            raw_path_length=_finite_or_none(float(result.raw_path_length)),
            goal_reached=bool(result.goal_reached),
            goal_kind="position" if goal is None else goal.kind.value,
            tool_frame=None if goal is None else goal.frame,
            margin=0.0 if problem is None else float(problem.margin),
            self_collision=False if problem is None else bool(problem.self_collision),
            failed_step=None if result.failed_step is None else int(result.failed_step),
            planning_time_s=float(planning_time_s),
            worker=worker,
            viewer_url=viewer_url,
            viewer_error=viewer_error,
            viewer_ttl_s=None if viewer_ttl_s is None else float(viewer_ttl_s),
            warnings=[str(w) for w in warnings or ()],
        )

    def array(
        self, name: Literal["path", "tool_path", "potential", "clearance"]
    ) -> NDArray[np.float64]:
        """One of the per-point fields as a float array, NaN where the reply has null.

        Args:
            name: ``path`` (N, nq), ``tool_path`` (N, task_dim), ``potential`` or
                ``clearance`` (N,).

        Returns:
            A ``numpy`` float64 array.
        """
        import numpy as np

        return np.array(getattr(self, name), dtype=float)


class SweepRow(WireModel):
    """One cell of a sweep: its parameters and how its plan ended."""

    model_config = ConfigDict(frozen=True)

    planner: LocalPlannerName = Field(description="Planner.")
    shape: ShapeName = Field(description="Attractive shape.")
    repulsive_weight: float = Field(description="Repulsive weight α.")
    epsilon: float = Field(description="Step size ε.")
    start: int = Field(
        description="Index of the start, from 0 (armplan sweep prints it plus 1: start 1-5)."
    )
    goal: int = Field(
        description="Index of the goal, from 0 (armplan sweep prints goal 0 as g1, 1 as g2)."
    )
    status: Status = Field(description="Why the plan stopped.")
    steps: int = Field(description="Steps taken.")
    min_clearance: float | None = Field(
        description="Smallest clearance along the path [m] (null without obstacles)."
    )
    final_distance: float | None = Field(description="Last tool position to goal [m].")
    goal_reached: bool = Field(
        description="Whether the plan ended within goal_tolerance of the goal without failing."
    )


class SweepResponse(WireModel):
    """A sweep: one row per cell in grid order (planner, shape, α, ε, start, goal)."""

    model_config = ConfigDict(frozen=True)

    version: Literal[1] = Field(default=PROTOCOL_VERSION, description="Protocol version.")
    id: str | None = Field(default=None, description="The request's id, if it had one.")
    robot: str = Field(description="Robot name.")
    world: str = Field(description="World name (inline for an inline world).")
    cells: list[SweepRow] = Field(description="One row per cell.")
    batched: int = Field(description="How many cells ran together as arrays.")
    planning_time_s: float = Field(description="Time spent planning every cell [s].")
    worker: str = Field(description="Id of the worker that planned.")

    @classmethod
    def from_result(
        cls,
        result: SweepResult,
        request: SweepRequest,
        worker: str,
        planning_time_s: float,
    ) -> SweepResponse:
        """The reply of ``request`` planned as ``result``.

        Args:
            result: The sweep.
            request: What was asked.
            worker: Id of the worker that planned.
            planning_time_s: Time spent planning [s].
        """
        tolerance = result.grid.goal_tolerance
        return cls(
            id=request.id,
            robot=result.robot,
            world=request.world if isinstance(request.world, str) else "inline",
            cells=[
                SweepRow(
                    planner="clfcbf" if c.planner == "clfcbf" else "potential",
                    shape="conic" if c.shape is planners.Shape.CONIC else "quadratic",
                    repulsive_weight=c.repulsive_weight,
                    epsilon=c.epsilon,
                    start=c.start,
                    goal=c.goal,
                    status=c.status,
                    steps=c.steps,
                    min_clearance=_finite_or_none(c.min_clearance),
                    final_distance=_finite_or_none(c.final_distance),
                    goal_reached=c.goal_reached(tolerance),
                )
                for c in result.cells
            ],
            batched=result.batched,
            planning_time_s=planning_time_s,
            worker=worker,
        )


IkStatusName = Literal["solved", "not_reached", "timed_out", "cancelled"]
"""How an inverse-kinematics solve ended."""


class IkAttemptReply(WireModel):
    """One seed's attempt of an inverse-kinematics solve."""

    model_config = ConfigDict(frozen=True)

    status: str = Field(
        description=(
            "The descent's plan status, start_in_collision (a seed closer than the margin, "
            "skipped), verified or unverified (after the polishing steps), or not_run."
        )
    )
    steps: int = Field(description="Descent and polishing steps taken.")
    position_error: float | None = Field(description="Final position error [m].")
    orientation_error: float | None = Field(description="Final orientation error [rad].")
    note: str = Field(description="Why the attempt ended.")


class IkResponse(WireModel):
    """An inverse-kinematics answer: a verified configuration, or why none was found."""

    model_config = ConfigDict(frozen=True)

    version: Literal[1] = Field(default=PROTOCOL_VERSION, description="Protocol version.")
    id: str | None = Field(default=None, description="The request's id, if it had one.")
    robot: str = Field(description="Robot name (urdf:<file stem> for a URDF robot).")
    status: IkStatusName = Field(description="How the solve ended.")
    reason: str = Field(description="One sentence on why, with the numbers behind it.")
    found: bool = Field(description="Whether the status is solved.")
    configuration: list[float] | None = Field(
        description=(
            "The answer, one value per joint, inside the limits and clear by the margin "
            "(verified by fresh kinematics and distances); null if none."
        )
    )
    tool_position: list[float] | None = Field(
        description="Position of tool_frame at the answer [m]; null if none."
    )
    position_error: float | None = Field(description="Position error at the answer [m].")
    orientation_error: float | None = Field(description="Orientation error there [rad].")
    joint_error: float | None = Field(description="Largest joint error (configuration goals).")
    min_clearance: float | None = Field(
        description="True smallest distance at the answer, obstacles and self pairs [m]."
    )
    margin: float = Field(description="Clearance margin in force [m].")
    self_collision: bool = Field(description="Whether the robot's own bodies were kept apart.")
    attempts: list[IkAttemptReply] = Field(description="Every attempt, in order.")
    planning_time_s: float = Field(description="Time spent solving [s].")
    worker: str = Field(description="Id of the worker that solved.")
    world_version: WorldVersion | None = Field(
        default=None,
        description="The shared world's version solved in (null for shipped and inline worlds).",
    )


class ErrorDetail(WireModel):
    """What went wrong with a request."""

    model_config = ConfigDict(frozen=True)

    code: ErrorCode = Field(description="Machine-readable error code.")
    message: str = Field(description="What is wrong and what is allowed.")
    field: str | None = Field(
        default=None,
        description="Dotted path of the offending field, e.g. world.spheres[2].radius.",
    )
    allowed: list[str] | None = Field(default=None, description="The allowed values, when a few.")


class ErrorReply(WireModel):
    """The payload of every error reply."""

    model_config = ConfigDict(frozen=True)

    version: Literal[1] = Field(default=PROTOCOL_VERSION, description="Protocol version.")
    error: ErrorDetail
    worker: str | None = Field(default=None, description="Id of the worker that answered.")


class JointInfo(WireModel):
    """One joint of a robot."""

    model_config = ConfigDict(frozen=True)

    name: str
    lower: float = Field(description="Lower position limit [m] or [rad].")
    upper: float = Field(description="Upper position limit [m] or [rad].")
    velocity: float = Field(description="Velocity limit of the URDF [m/s] or [rad/s].")


class LockableJointInfo(WireModel):
    """A joint the planning model locks, which a request's ``fixed_joints`` may set."""

    model_config = ConfigDict(frozen=True)

    name: str
    lower: float = Field(description="Lower position limit [m] or [rad].")
    upper: float = Field(description="Upper position limit [m] or [rad].")
    value: float = Field(description="Value it is fixed at unless told [m] or [rad].")


class RobotInfo(WireModel):
    """A robot the service can load."""

    model_config = ConfigDict(frozen=True)

    name: str
    description: str
    nq: int = Field(description="Number of configuration values (length of start).")
    task_dim: int = Field(description="Number of goal coordinates.")
    tool_frame: str
    default_protect: ProtectName = Field(description="What a plan protects unless told.")
    joints: list[JointInfo] = Field(description="Actuated joints, in configuration order.")
    collision_bodies: list[str] = Field(
        description="Names of the collision geometries (of the default collision model)."
    )
    collision_model: str = Field(description="The collision model a request gets unless told.")
    collision_models: list[str] = Field(
        description="The collision models a request may ask for (collision_model)."
    )
    lockable_joints: list[LockableJointInfo] = Field(
        description="The locked joints a request may fix at other values (fixed_joints)."
    )

    @classmethod
    def of(cls, robot: robots.Robot) -> RobotInfo:
        """The listing of a loaded robot."""
        info = robot.info()
        return cls(
            name=info.name,
            description=info.description,
            nq=robot.nq,
            task_dim=info.task_dim,
            tool_frame=info.tool_frame,
            default_protect="body" if info.default_protect == "body" else "tool",
            joints=[
                JointInfo(name=n, lower=lo, upper=hi, velocity=v)
                for n, lo, hi, v in zip(
                    info.joint_names,
                    info.lower_limits,
                    info.upper_limits,
                    info.velocity_limits,
                    strict=True,
                )
            ],
            collision_bodies=list(info.collision_bodies),
            collision_model=info.collision_model,
            collision_models=list(info.collision_models),
            lockable_joints=[
                LockableJointInfo(name=j.name, lower=j.lower, upper=j.upper, value=j.value)
                for j in info.lockable_joints
            ],
        )


class RobotsReply(WireModel):
    """The reply of the ``robots`` key."""

    model_config = ConfigDict(frozen=True)

    version: Literal[1] = Field(default=PROTOCOL_VERSION, description="Protocol version.")
    robots: list[RobotInfo]
    worlds: list[str] = Field(description="Names of the shipped worlds.")


class HealthReply(WireModel):
    """The reply of the ``health`` key: one worker's state."""

    model_config = ConfigDict(frozen=True)

    version: Literal[1] = Field(default=PROTOCOL_VERSION, description="Protocol version.")
    status: Literal["ok", "stopping"]
    worker: str = Field(description="Worker id (its zenoh session id).")
    pid: int = Field(description="Process id of the worker on its host.")
    host: str
    uptime_s: float = Field(description="Time since the worker started [s].")
    pending: int = Field(description="Plan requests received and not answered yet.")
    answered: int = Field(description="Plan requests answered with a plan.")
    rejected: int = Field(description="Plan requests answered with an error.")


class ProgressReply(WireModel):
    """An intermediate reply of a plan with ``progress``: where the plan is."""

    model_config = ConfigDict(frozen=True)

    version: Literal[1] = Field(default=PROTOCOL_VERSION, description="Protocol version.")
    id: str | None = Field(default=None, description="The request's id, if it had one.")
    step: int = Field(description="Index of the last point planned.")
    nb_steps: int = Field(description="The plan's point budget.")
    distance_to_goal: float = Field(description="Tool position to the goal position [m].")
    min_clearance: float | None = Field(description="Smallest protected distance so far [m].")
    elapsed_s: float = Field(description="Time since the plan started [s].")


class QueuedReply(WireModel):
    """A worker's notice that a request waits behind others, sent before its final reply.

    Sent at once, to clients that ask for it (see :mod:`service.cancel`), when a plan, sweep,
    IK or self-test request is queued behind others: each of those may plan up to
    :data:`MAX_TIME_LIMIT_S`, so the request may start only after ``wait_s``.
    """

    model_config = ConfigDict(frozen=True)

    version: Literal[1] = Field(default=PROTOCOL_VERSION, description="Protocol version.")
    ahead: int = Field(
        description="Requests held before this one (planning or queued), not counting the "
        "cancelled ones (they end at their next step)."
    )
    wait_s: float = Field(
        description="How long they may plan before this one starts [s]: ahead × the "
        "compute deadline's cap (a bound on their planning; a trajectory's timing, a drawing "
        "or a sampling-based fallback may add to it, which the client's own timeout covers)."
    )
    worker: str = Field(description="The worker that holds the request.")


class SelfTestCheck(WireModel):
    """One check of the self-test."""

    model_config = ConfigDict(frozen=True)

    name: str = Field(description="The check.")
    passed: bool = Field(description="Whether every number is within its tolerance.")
    detail: str = Field(description="One sentence with the numbers behind the verdict.")
    numbers: dict[str, float] = Field(description="Measured values and tolerances, by name.")
    seconds: float = Field(description="Wall time of the check [s].")


class SelfTestReply(WireModel):
    """The reply of the ``selftest`` key: the checks of one worker's own installation."""

    model_config = ConfigDict(frozen=True)

    version: Literal[1] = Field(default=PROTOCOL_VERSION, description="Protocol version.")
    worker: str = Field(description="Worker id (its zenoh session id).")
    passed: bool = Field(description="Whether every check passed.")
    checks: list[SelfTestCheck] = Field(description="The checks, in order.")
    seconds: float = Field(description="Wall time of the self-test [s].")
    versions: dict[str, str] = Field(
        description="Versions of armplan and of the libraries its answers depend on."
    )

    @property
    def failed(self) -> list[str]:
        """Names of the checks that failed."""
        return [c.name for c in self.checks if not c.passed]

    @classmethod
    def from_report(cls, report: SelfTestReport, worker: str) -> SelfTestReply:
        """The reply of ``report``, run by ``worker``, with this installation's versions."""
        return cls(
            worker=worker,
            passed=report.passed,
            checks=[
                SelfTestCheck(
                    name=c.name, passed=c.passed, detail=c.detail, numbers=c.numbers,
                    seconds=c.seconds,
                )
                for c in report.checks
            ],
            seconds=report.seconds,
            versions=installed_versions(),
        )  # fmt: skip


def caps() -> dict[str, float]:
    """The documented caps of a plan or sweep request (one robot per request, by its schema)."""
    return {
        "max_request_bytes": MAX_REQUEST_BYTES,
        "max_json_depth": MAX_JSON_DEPTH,
        "max_nb_steps": MAX_NB_STEPS,
        "max_obstacles": MAX_OBSTACLES,
        "max_time_limit_s": MAX_TIME_LIMIT_S,
        "max_pending_plans": MAX_PENDING_PLANS,
        "max_sweep_cells": MAX_SWEEP_CELLS,
    }


def schemas() -> dict[str, Any]:
    """The reply of the ``schema`` key: JSON Schemas of every message, with the caps."""
    return {
        "version": PROTOCOL_VERSION,
        "encoding": JSON_ENCODING,
        "caps": caps(),
        "request": PlanRequest.model_json_schema(),
        "response": PlanResponse.model_json_schema(),
        "sweep_request": SweepRequest.model_json_schema(),
        "sweep_response": SweepResponse.model_json_schema(),
        "ik_request": IkRequest.model_json_schema(),
        "ik_response": IkResponse.model_json_schema(),
        "error": ErrorReply.model_json_schema(),
        "robots": RobotsReply.model_json_schema(),
        "health": HealthReply.model_json_schema(),
        "selftest": SelfTestReply.model_json_schema(),
        "progress": ProgressReply.model_json_schema(),
        "queued": QueuedReply.model_json_schema(),
        "cancel_request": CancelRequest.model_json_schema(),
        "cancel_reply": CancelReply.model_json_schema(),
        "worlds": planners.shipped_worlds(),
    }
