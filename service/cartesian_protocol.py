"""Messages of Cartesian paths (protocol v1), with the field names of ROS 2's ``GetCartesianPath``.

A request on ``<prefix>/cartesian`` is MoveIt's ``moveit_msgs/srv/GetCartesianPath`` request as
JSON (``header``, ``start_state``, ``group_name``, ``link_name``, ``waypoints``, ``max_step``,
``jump_threshold``, ``prismatic_jump_threshold``, ``revolute_jump_threshold``,
``avoid_collisions``, ``max_velocity_scaling_factor``, ``max_acceleration_scaling_factor``),
with armplan's robot, world and margin; the reply is the service's response (``start_state``,
``solution``, ``fraction``, ``error_code``) with armplan's ``status``, ``reason`` and
``warnings``. The path itself is :func:`ik.cartesian.cartesian_path`'s.

MoveIt error codes (``moveit_msgs/msg/MoveItErrorCodes``) in ``error_code.val``: ``SUCCESS``
(1) for every path followed, partial ones included (``fraction`` < 1, as MoveIt answers),
``START_STATE_IN_COLLISION`` (-10) for a start not clear by the margin, ``PREEMPTED`` (-7) for
a cancelled request. A request that cannot be followed at all (an unknown link, joint or
frame, a malformed field) is an error reply naming the field, as every armplan request's.
"""

from __future__ import annotations

import math
from typing import Any, Final, Literal

from pydantic import ConfigDict, Field, model_validator
from pydantic_core import PydanticCustomError

import planners
from armplan.ik.cartesian_status import MAX_STEPS, CartesianStatus
from armplan.moveit import MoveItErrorCode
from service.protocol import (
    PROTOCOL_VERSION,
    AllowedCollisionsField,
    AttachedObjectsField,
    CollisionModelField,
    Finite,
    FixedJointsField,
    JointName,
    Message,
    NonNegative,
    Positive,
    RobotField,
    WorldField,
    WorldSpec,
    WorldVersion,
)
from service.ros_messages import (
    ErrorCodeReply,
    RobotStateReply,
    RobotTrajectoryReply,
)
from service.wire import WireModel

MAX_WAYPOINTS: Final = 1000
"""Most waypoints of one request."""
MAX_STATE_JOINTS: Final = 64
"""Most joints a start state may name."""
SUCCESS: Final = int(MoveItErrorCode.SUCCESS)
"""A path was followed (``fraction`` says how far)."""
PREEMPTED: Final = int(MoveItErrorCode.PREEMPTED)
"""The request was cancelled."""
START_STATE_IN_COLLISION: Final = int(MoveItErrorCode.START_STATE_IN_COLLISION)
"""The start is not clear by the margin."""
ERROR_CODES: Final = {
    CartesianStatus.COMPLETE: SUCCESS,
    CartesianStatus.COLLISION: SUCCESS,
    CartesianStatus.JOINT_LIMIT: SUCCESS,
    CartesianStatus.JUMP: SUCCESS,
    CartesianStatus.IK_FAILED: SUCCESS,
    CartesianStatus.START_IN_COLLISION: START_STATE_IN_COLLISION,
    CartesianStatus.CANCELLED: PREEMPTED,
}
"""The MoveIt error code of each way a path ends."""
QUATERNION_SLACK: Final = 1e-3
"""A waypoint's quaternion whose norm is further than this from 1 is normalized with a warning."""

CartesianStatusName = Literal[
    "complete", "collision", "joint_limit", "jump", "ik_failed", "start_in_collision", "cancelled"
]
"""How a Cartesian path ended (:class:`ik.cartesian.CartesianStatus`)."""


class StampSpec(Message):
    """A ``builtin_interfaces/Time`` (read, not used)."""

    sec: int = Field(default=0, ge=-(2**31), le=2**31 - 1, description="Seconds [s].")
    nanosec: int = Field(default=0, ge=0, le=999_999_999, description="Nanoseconds [ns].")


class HeaderSpec(Message):
    """A ``std_msgs/Header``: the frame the waypoints are given in."""

    stamp: StampSpec | None = Field(default=None, description="Time stamp (not used).")
    frame_id: str = Field(
        default="",
        max_length=256,
        description=(
            "Frame of the waypoints: empty, world, or the robot's root link (e.g. panda_link0), "
            "which coincide."
        ),
    )


class JointStateSpec(Message):
    """A ``sensor_msgs/JointState``: joint names and their positions."""

    header: HeaderSpec | None = Field(default=None, description="Not used.")
    name: list[JointName] = Field(
        max_length=MAX_STATE_JOINTS,
        description=(
            "Joint names: every joint the robot moves, and optionally its lockable joints "
            "(a gripper's fingers), which become its fixed joints."
        ),
    )
    position: list[Finite] = Field(
        max_length=MAX_STATE_JOINTS, description="One position per name [rad] or [m]."
    )
    velocity: list[Finite] = Field(
        default_factory=list,
        max_length=MAX_STATE_JOINTS,
        description="Empty, or one per name (not used: the path starts at rest).",
    )
    effort: list[Finite] = Field(
        default_factory=list,
        max_length=MAX_STATE_JOINTS,
        description="Empty, or one per name (not used).",
    )

    @model_validator(mode="after")
    def _one_per_name(self) -> JointStateSpec:
        n = len(self.name)
        if len(self.position) != n:
            raise PydanticCustomError(
                "invalid_joint_state",
                "position has {got} values for {n} names; give one per name",
                {"got": len(self.position), "n": n, "field": "position"},
            )
        for extra in ("velocity", "effort"):
            got = len(getattr(self, extra))
            if got not in (0, n):
                raise PydanticCustomError(
                    "invalid_joint_state",
                    "{extra} has {got} values for {n} names; give none or one per name",
                    {"extra": extra, "got": got, "n": n, "field": extra},
                )
        return self


class RobotStateSpec(Message):
    """A ``moveit_msgs/RobotState``: the start configuration, by joint names."""

    joint_state: JointStateSpec = Field(description="The joints' positions.")
    multi_dof_joint_state: dict[str, Any] | None = Field(
        default=None, description="Read for its transforms only: each must be the identity."
    )
    attached_collision_objects: list[dict[str, Any]] = Field(
        default_factory=list,
        description=(
            "Must be empty: give held objects in planning_scene.robot_state (or as "
            "attached_objects)."
        ),
    )
    is_diff: bool = Field(
        default=False,
        description="Must be false: the state is the whole start (the service keeps no current "
        "state to apply a difference to).",
    )

    @model_validator(mode="after")
    def _whole(self) -> RobotStateSpec:
        if self.attached_collision_objects:
            raise PydanticCustomError(
                "invalid_robot_state",
                "start_state.attached_collision_objects is not read here; give held objects in "
                "planning_scene.robot_state.attached_collision_objects or attached_objects",
                {"field": "attached_collision_objects"},
            )
        transforms = (self.multi_dof_joint_state or {}).get("transforms") or []
        for transform in transforms:
            moved = [*(transform.get("translation") or [0, 0, 0])]
            rotation = [*(transform.get("rotation") or [0, 0, 0, 1])]
            if isinstance(moved, list) and (
                any(v != 0 for v in moved) or rotation[:3] != [0, 0, 0]
            ):
                raise PydanticCustomError(
                    "invalid_robot_state",
                    "start_state.multi_dof_joint_state.transforms must be the identity: the "
                    "robot's base stands at the world's origin",
                    {"field": "multi_dof_joint_state"},
                )
        if self.is_diff:
            raise PydanticCustomError(
                "invalid_robot_state",
                "is_diff = true is not supported: the service keeps no current state; give the "
                "whole start state with is_diff false",
                {"field": "is_diff", "allowed": "false"},
            )
        return self


class PointSpec(Message):
    """A ``geometry_msgs/Point`` [m]."""

    x: Finite
    y: Finite
    z: Finite


class QuaternionSpec(Message):
    """A ``geometry_msgs/Quaternion`` (normalized by the service)."""

    x: Finite
    y: Finite
    z: Finite
    w: Finite

    @model_validator(mode="after")
    def _not_zero(self) -> QuaternionSpec:
        if self.norm < 1e-9:
            raise PydanticCustomError(
                "invalid_quaternion",
                "the quaternion (x, y, z, w) = ({x}, {y}, {z}, {w}) has norm 0; give a unit "
                "quaternion",
                {"x": self.x, "y": self.y, "z": self.z, "w": self.w, "field": "w"},
            )
        return self

    @property
    def norm(self) -> float:
        """The quaternion's norm."""
        return math.sqrt(self.x**2 + self.y**2 + self.z**2 + self.w**2)


class PoseSpec(Message):
    """A ``geometry_msgs/Pose``: position [m] and orientation."""

    position: PointSpec
    orientation: QuaternionSpec


class CartesianRequest(Message):
    """A Cartesian path request: ``GetCartesianPath``'s fields, with armplan's robot and world.

    The link ``link_name`` moves from its pose at ``start_state`` along straight segments
    through ``waypoints`` (orientations by slerp), in steps of at most ``max_step`` [m] and
    ``max_rotation_step`` [rad].
    """

    version: Literal[1] = Field(default=PROTOCOL_VERSION, description="Protocol version.")
    id: str | None = Field(
        default=None, max_length=128, description="Caller's tag, echoed back in the reply."
    )
    robot: RobotField = Field(
        default="panda", description="Robot name (see the robots key), or a URDF robot."
    )
    collision_model: CollisionModelField = None
    fixed_joints: FixedJointsField = None
    world: WorldField = Field(
        default_factory=WorldSpec,
        description="A shipped or shared world by name, or an inline world; empty if omitted.",
    )
    attached_objects: AttachedObjectsField = None
    allowed_collisions: AllowedCollisionsField = None
    planning_scene: dict[str, Any] | None = Field(
        default=None,
        description=(
            "A moveit_msgs/PlanningScene instead of world, attached_objects and "
            "allowed_collisions: its collision objects, the objects its robot state holds and "
            "its allowed-collision matrix."
        ),
    )
    margin: NonNegative | None = Field(
        default=None,
        description=(
            "Clearance margin [m] every configuration and motion keeps (avoid_collisions); "
            f"{planners.SPATIAL_MARGIN:g} on spatial arms and 0 on planar robots if omitted."
        ),
    )
    self_collision: bool | None = Field(
        default=None,
        description="Keep the robot's own bodies apart too (avoid_collisions); on if omitted.",
    )
    header: HeaderSpec = Field(
        default_factory=HeaderSpec, description="The frame of the waypoints (header.frame_id)."
    )
    start_state: RobotStateSpec = Field(description="Where the path starts.")
    group_name: str = Field(
        default="",
        max_length=256,
        description="MoveIt's planning group; echoed (the robot's moving joints are the group).",
    )
    link_name: str = Field(
        default="",
        max_length=256,
        description="The link that follows the waypoints; the robot's tool frame if empty.",
    )
    waypoints: list[PoseSpec] = Field(
        min_length=1,
        max_length=MAX_WAYPOINTS,
        description=f"Poses of link_name to pass through, in order, at most {MAX_WAYPOINTS}.",
    )
    max_step: Positive = Field(description="Largest translation of the link per step [m].")
    max_rotation_step: Positive | None = Field(
        default=None,
        description=(
            "Largest rotation of the link per step [rad]; max_step / 0.3 m (a point 0.3 m "
            "from the link moves at most max_step), at most 0.1 rad, if omitted."
        ),
    )
    jump_threshold: NonNegative = Field(
        default=0.0,
        description=(
            "Relative jump factor: a step whose joint-space distance (sum of the joints' "
            "changes) exceeds this times the mean step cuts the path before it; 0 for none."
        ),
    )
    prismatic_jump_threshold: NonNegative = Field(
        default=0.0,
        description="Largest change of a prismatic joint per step [m]; 0 for none.",
    )
    revolute_jump_threshold: NonNegative = Field(
        default=0.0,
        description=(
            "Largest change of a revolute joint per step [rad]; 0 for none (both absolute "
            "thresholds are used only with jump_threshold 0, as MoveIt does)."
        ),
    )
    avoid_collisions: bool = Field(
        default=True,
        description=(
            "Stop the path at the first configuration or motion not clear by the margin "
            "(every body, obstacles and the robot itself)."
        ),
    )
    max_velocity_scaling_factor: Finite = Field(
        default=0.0,
        description="Share of the joint velocity limits the timing keeps; outside (0, 1]: 1.",
    )
    max_acceleration_scaling_factor: Finite = Field(
        default=0.0,
        description="Share of the joint acceleration limits the timing keeps; outside (0, 1]: 1.",
    )
    path_constraints: dict[str, Any] | None = Field(
        default=None,
        description="Must constrain nothing (empty lists): armplan keeps no path constraint.",
    )
    cartesian_speed_limited_link: str = Field(
        default="", description="Must be empty with max_cartesian_speed 0 (not supported)."
    )
    max_cartesian_speed: NonNegative = Field(
        default=0.0, description="Must be 0: a Cartesian speed limit is not supported [m/s]."
    )

    @model_validator(mode="after")
    def _nothing_unsupported(self) -> CartesianRequest:
        constraints = self.path_constraints or {}
        for kind in ("joint_constraints", "position_constraints", "orientation_constraints",
                     "visibility_constraints"):  # fmt: skip
            if constraints.get(kind):
                raise PydanticCustomError(
                    "invalid_request",
                    "path_constraints.{kind} is not supported: armplan keeps no constraint "
                    "along the path; leave it empty",
                    {"kind": kind, "field": f"path_constraints.{kind}"},
                )
        if self.max_cartesian_speed > 0.0:
            raise PydanticCustomError(
                "invalid_request",
                "max_cartesian_speed = {value} is not supported; give 0 (the timing keeps the "
                "joint limits only)",
                {"value": self.max_cartesian_speed, "field": "max_cartesian_speed"},
            )
        return self

    @model_validator(mode="after")
    def _one_scene(self) -> CartesianRequest:
        given = sorted({"world", "attached_objects", "allowed_collisions"} & self.model_fields_set)
        if self.planning_scene is not None and given:
            raise PydanticCustomError(
                "invalid_request",
                "give planning_scene or {fields}, not both",
                {"fields": ", ".join(given), "field": given[0]},
            )
        return self

    @property
    def robot_name(self) -> str:
        """The robot's name in the reply: its name, or ``urdf:<stem>`` for a URDF robot."""
        return self.robot if isinstance(self.robot, str) else self.robot.name


class CartesianResponse(WireModel):
    """A Cartesian path: ``GetCartesianPath``'s response, with armplan's status and reason."""

    model_config = ConfigDict(frozen=True)

    version: Literal[1] = Field(default=PROTOCOL_VERSION, description="Protocol version.")
    id: str | None = Field(default=None, description="The request's id, if it had one.")
    robot: str = Field(description="Robot name (urdf:<file stem> for a URDF robot).")
    start_state: RobotStateReply = Field(
        description="The start: the moving joints, then the fixed joints at their values."
    )
    solution: RobotTrajectoryReply = Field(description="The path, timed.")
    fraction: float = Field(
        description=(
            "MoveIt's share of the path followed: (i + k / n) / N for N waypoints, i segments "
            "complete and k of the n steps of the next; times the share of points kept before "
            "a jump."
        )
    )
    error_code: ErrorCodeReply
    status: CartesianStatusName = Field(description="How the path ended.")
    reason: str = Field(description="One sentence on why, with the numbers behind it.")
    warnings: list[str] = Field(description="What was changed or not used, a sentence each.")
    link_name: str = Field(description="The link that followed the waypoints.")
    group_name: str = Field(description="The request's group_name.")
    steps: int = Field(description="Steps of the whole path as planned.")
    path_length: float = Field(description="Length of the whole path asked for [m].")
    position_error: float = Field(
        description="Largest distance of the link from its step's pose at a point [m]."
    )
    orientation_error: float = Field(
        description="Largest angle of the link from its step's orientation at a point [rad]."
    )
    margin: float = Field(description="Clearance margin in force [m].")
    avoid_collisions: bool
    timing: str = Field(description="How the points were timed, with the duration.")
    duration: float = Field(description="Time of the last point [s].")
    planning_time_s: float = Field(description="Time spent following and timing the path [s].")
    worker: str = Field(description="Id of the worker that answered.")
    world_version: WorldVersion | None = Field(
        default=None, description="The shared world's version used (null for other worlds)."
    )


def cartesian_schemas() -> dict[str, object]:
    """The Cartesian path's JSON Schemas and caps (on the schema key)."""
    return {
        "cartesian_caps": {
            "max_waypoints": MAX_WAYPOINTS,
            "max_state_joints": MAX_STATE_JOINTS,
            "max_steps": MAX_STEPS,
        },
        "cartesian_request": CartesianRequest.model_json_schema(),
        "cartesian_response": CartesianResponse.model_json_schema(),
    }
