"""Messages of the ``moveit/plan`` key: MoveIt's own, with ROS 2's field names, as JSON.

The request is ``{"planning_scene": PlanningScene, "motion_plan_request": MotionPlanRequest}``
and, optionally, ``"armplan"``: armplan's options a MoveIt message has no field for. The
MoveIt messages are read field by field by :mod:`moveit` (whose errors name the field's path);
the models here describe them for the schema key and hold the response.
"""

from __future__ import annotations

from typing import Any

from pydantic import ConfigDict, Field

from armplan.moveit.codes import MoveItErrorCode
from planners.world_caps import DEFAULT_INFLUENCE
from service.protocol import (
    PROTOCOL_VERSION,
    CollisionModelField,
    FallbackName,
    Message,
    NonNegative,
    PlannerName,
    Positive,
    RobotField,
)
from service.ros_messages import ErrorCodeReply, RobotStateReply, RobotTrajectoryReply
from service.wire import WireModel


class Described(WireModel):
    """A MoveIt message as the schema key describes it (fields beyond these are read too)."""

    model_config = ConfigDict(extra="allow")


class Vector3(Described):
    """``geometry_msgs/Point`` or ``Vector3`` [m]."""

    x: float = 0.0
    y: float = 0.0
    z: float = 0.0


class Quaternion(Described):
    """``geometry_msgs/Quaternion``, x, y, z, w (normalized when read; all 0: no rotation)."""

    x: float = 0.0
    y: float = 0.0
    z: float = 0.0
    w: float = 1.0


class Pose(Described):
    """``geometry_msgs/Pose`` (a list [x, y, z] / [x, y, z, w] is read too)."""

    position: Vector3 | list[float] = Field(default_factory=Vector3)
    orientation: Quaternion | list[float] = Field(default_factory=Quaternion)


class Header(Described):
    """``std_msgs/Header``: only ``frame_id`` is read ("" or ``world``: the planning frame)."""

    frame_id: str = ""


class SolidPrimitive(Described):
    """``shape_msgs/SolidPrimitive``.

    BOX 1 [x, y, z], SPHERE 2 [r], CYLINDER 3 [h, r], CONE 4 [h, r] (or the names ``box``,
    ``sphere``, ``cylinder``, ``cone``).
    """

    type: int | str
    dimensions: list[float]


class MeshTriangle(Described):
    """``shape_msgs/MeshTriangle``: three indices into the mesh's vertices."""

    vertex_indices: list[int]


class Mesh(Described):
    """``shape_msgs/Mesh``, at most :data:`planners.world_caps.MAX_MESH_TRIANGLES` triangles."""

    triangles: list[MeshTriangle]
    vertices: list[Vector3]


class Plane(Described):
    """``shape_msgs/Plane``: ``a x + b y + c z + d = 0``."""

    coef: list[float] = Field(min_length=4, max_length=4)


class CollisionObject(Described):
    """``moveit_msgs/CollisionObject``: operation ADD 0, REMOVE 1, APPEND 2, MOVE 3."""

    header: Header = Field(default_factory=Header)
    id: str
    pose: Pose | None = None
    primitives: list[SolidPrimitive] = Field(default_factory=list)
    primitive_poses: list[Pose] = Field(default_factory=list)
    meshes: list[Mesh] = Field(default_factory=list)
    mesh_poses: list[Pose] = Field(default_factory=list)
    planes: list[Plane] = Field(default_factory=list)
    plane_poses: list[Pose] = Field(default_factory=list)
    operation: int = 0


class AttachedCollisionObject(Described):
    """``moveit_msgs/AttachedCollisionObject``: an object held by ``link_name``."""

    link_name: str
    object: CollisionObject
    touch_links: list[str] = Field(default_factory=list)


class JointState(Described):
    """``sensor_msgs/JointState``: ``name`` and ``position`` are read."""

    header: Header = Field(default_factory=Header)
    name: list[str] = Field(default_factory=list)
    position: list[float] = Field(default_factory=list)
    velocity: list[float] = Field(default_factory=list)
    effort: list[float] = Field(default_factory=list)


class RobotState(Described):
    """``moveit_msgs/RobotState``."""

    joint_state: JointState = Field(default_factory=JointState)
    multi_dof_joint_state: dict[str, Any] = Field(default_factory=dict)
    attached_collision_objects: list[AttachedCollisionObject] = Field(default_factory=list)
    is_diff: bool = False


class AllowedCollisionMatrix(Described):
    """``moveit_msgs/AllowedCollisionMatrix`` (a row is ``{enabled: [...]}`` or a list)."""

    entry_names: list[str] = Field(default_factory=list)
    entry_values: list[dict[str, list[bool]] | list[bool]] = Field(default_factory=list)
    default_entry_names: list[str] = Field(default_factory=list)
    default_entry_values: list[bool] = Field(default_factory=list)


class PlanningSceneWorld(Described):
    """``moveit_msgs/PlanningSceneWorld`` (an octomap with data is refused)."""

    collision_objects: list[CollisionObject] = Field(default_factory=list)


class PlanningScene(Described):
    """``moveit_msgs/PlanningScene``.

    With ``is_diff`` and a ``name``, a change to the shared world of that name.
    """

    name: str = ""
    robot_state: RobotState | None = None
    robot_model_name: str = ""
    allowed_collision_matrix: AllowedCollisionMatrix | None = None
    world: PlanningSceneWorld = Field(default_factory=PlanningSceneWorld)
    is_diff: bool = False


class JointConstraint(Described):
    """``moveit_msgs/JointConstraint``."""

    joint_name: str
    position: float
    tolerance_above: float = 0.0
    tolerance_below: float = 0.0
    weight: float = 1.0


class BoundingVolume(Described):
    """``moveit_msgs/BoundingVolume``: a goal region of boxes, spheres and cylinders."""

    primitives: list[SolidPrimitive] = Field(default_factory=list)
    primitive_poses: list[Pose] = Field(default_factory=list)


class PositionConstraint(Described):
    """``moveit_msgs/PositionConstraint``."""

    header: Header = Field(default_factory=Header)
    link_name: str
    target_point_offset: Vector3 | list[float] = Field(default_factory=Vector3)
    constraint_region: BoundingVolume
    weight: float = 1.0


class OrientationConstraint(Described):
    """``moveit_msgs/OrientationConstraint``."""

    header: Header = Field(default_factory=Header)
    orientation: Quaternion | list[float]
    link_name: str
    absolute_x_axis_tolerance: float = 0.0
    absolute_y_axis_tolerance: float = 0.0
    absolute_z_axis_tolerance: float = 0.0
    weight: float = 1.0


class Constraints(Described):
    """``moveit_msgs/Constraints``: one set of goal constraints (one way to succeed)."""

    name: str = ""
    joint_constraints: list[JointConstraint] = Field(default_factory=list)
    position_constraints: list[PositionConstraint] = Field(default_factory=list)
    orientation_constraints: list[OrientationConstraint] = Field(default_factory=list)


class WorkspaceParameters(Described):
    """``moveit_msgs/WorkspaceParameters``."""

    header: Header = Field(default_factory=Header)
    min_corner: Vector3 | list[float] = Field(default_factory=Vector3)
    max_corner: Vector3 | list[float] = Field(default_factory=Vector3)


class MotionPlanRequest(Described):
    """``moveit_msgs/MotionPlanRequest``."""

    workspace_parameters: WorkspaceParameters | None = None
    start_state: RobotState
    goal_constraints: list[Constraints]
    planner_id: str = ""
    group_name: str
    num_planning_attempts: int = 1
    allowed_planning_time: float = 0.0
    max_velocity_scaling_factor: float = 0.0
    max_acceleration_scaling_factor: float = 0.0


class MoveItOptions(Message):
    """armplan's options of a MoveIt request (none is needed)."""

    robot: RobotField | None = Field(
        default=None,
        description="The robot (a URDF robot, say); the planning group's robot if omitted.",
    )
    planner: PlannerName | None = Field(
        default=None, description="The planner, overriding planner_id."
    )
    fallback: FallbackName | None = Field(
        default=None,
        description=(
            "Plan again with RRT-Connect when a local plan fails (rrtconnect) or not (none; a "
            "local plan that reaches its goal is then certified clear between its points, "
            "else INVALID_MOTION_PLAN); on for spatial arms if omitted."
        ),
    )
    collision_model: CollisionModelField = None
    margin: NonNegative = Field(
        default=0.0, description="Clearance kept from obstacles [m] (MoveIt pads nothing)."
    )
    influence: Positive = Field(
        default=DEFAULT_INFLUENCE,
        description="Distance below which each object repels the local planners [m].",
    )
    seed: int = Field(default=0, ge=0, le=2**31 - 2, description="Seed of the first attempt.")


class MoveItPlanRequest(Message):
    """A request of the ``moveit/plan`` key."""

    id: str | None = Field(default=None, max_length=128, description="Echoed in the reply.")
    planning_scene: dict[str, Any] = Field(
        description="A moveit_msgs/PlanningScene (see planning_scene_schema)."
    )
    motion_plan_request: dict[str, Any] = Field(
        description="A moveit_msgs/MotionPlanRequest (see motion_plan_request_schema)."
    )
    armplan: MoveItOptions = Field(default_factory=MoveItOptions)


class MotionPlanResponse(WireModel):
    """``moveit_msgs/MotionPlanResponse``."""

    trajectory_start: RobotStateReply = Field(
        description="The start: the group's joints, then the fixed joints at their values."
    )
    group_name: str
    trajectory: RobotTrajectoryReply = Field(
        description="The plan, timed within the scaled limits; no point when it failed."
    )
    planning_time: float = Field(description="Time spent planning [s].")
    error_code: ErrorCodeReply


class ArmplanOutcome(WireModel):
    """What armplan says of the answer beyond MoveIt's fields."""

    status: str = Field(
        description="The native plan's status, or invalid when the messages were refused."
    )
    reason: str = Field(description="One sentence on why, with the numbers behind it.")
    error_name: str = Field(description="The name of error_code.val (e.g. SUCCESS).")
    planner_used: str | None = Field(default=None, description="The planner that planned.")
    clearance: float | None = Field(
        default=None, description="Smallest distance along the path, obstacles and self [m]."
    )
    goal_index: int | None = Field(
        default=None,
        description="Which way to succeed was reached: its index in the request's goal options.",
    )
    seed: int = Field(default=0, description="The seed of the native plan answered.")
    goal_constraints: str | None = Field(
        default=None, description="The goal constraint set it comes from (its field's path)."
    )
    attempts: int = Field(default=0, description="Native plans made.")
    world_version: dict[str, Any] | None = Field(
        default=None, description="The shared world's version the plan used, if one."
    )
    warnings: list[str] = Field(default_factory=list, description="What was changed or left out.")
    worker: str = Field(description="Id of the worker that planned.")


class MoveItPlanReply(WireModel):
    """The reply of the ``moveit/plan`` key."""

    version: int = PROTOCOL_VERSION
    id: str | None = None
    motion_plan_response: MotionPlanResponse
    armplan: ArmplanOutcome


def moveit_schemas() -> dict[str, Any]:
    """The JSON Schemas of the ``moveit/plan`` messages (for the schema key)."""
    return {
        "moveit_plan_request": MoveItPlanRequest.model_json_schema(),
        "moveit_plan_reply": MoveItPlanReply.model_json_schema(),
        "planning_scene": PlanningScene.model_json_schema(),
        "motion_plan_request": MotionPlanRequest.model_json_schema(),
        "moveit_error_codes": {c.name: int(c) for c in MoveItErrorCode},
    }
