"""Messages of the safety filter, its streams and the shared worlds (protocol v1).

A filter query (``<prefix>/filter``) asks for the safe joint velocity at one configuration; a
stream (opened on ``<prefix>/worker/<id>/stream``) carries states from a control loop on
``…/stream/<sid>/state`` and the worker's commands on ``…/stream/<sid>/command``. A shared world
is put on ``<prefix>/worlds/<name>`` and requests name it in ``world``.
"""

from __future__ import annotations

from typing import Annotated, Final, Literal

from pydantic import ConfigDict, Field, model_validator
from pydantic_core import PydanticCustomError

import planners
from service.protocol import (
    PROTOCOL_VERSION,
    AllowedCollisionsField,
    AttachedObjectsField,
    CollisionModelField,
    ErrorDetail,
    Finite,
    FixedJointsField,
    Message,
    NonNegative,
    Positive,
    ProtectName,
    RobotField,
    ScaleField,
    WorldField,
    WorldSpec,
    WorldVersion,
)
from service.wire import WireModel

DEFAULT_CBF_RATE: Final = planners.params.DEFAULT_CBF_RATE
"""The filter's CBF rate unless told [1/s]."""
MAX_CBF_RATE: Final = 1000.0
"""Largest CBF rate of a filter [1/s]."""
DEFAULT_WATCHDOG_S: Final = 0.1
"""A stream's watchdog unless told [s]."""
MIN_WATCHDOG_S: Final = 0.005
"""Shortest watchdog of a stream [s]."""
MAX_WATCHDOG_S: Final = 10.0
"""Longest watchdog of a stream [s]."""
MAX_STREAMS: Final = 64
"""Most streams one worker holds open at once."""
MAX_WORLD_VERSION: Final = 2**53
"""Largest version of a shared world."""

CbfRate = Annotated[Positive, Field(le=MAX_CBF_RATE)]
"""A CBF rate [1/s], in (0, :data:`MAX_CBF_RATE`]."""
Watchdog = Annotated[Positive, Field(ge=MIN_WATCHDOG_S, le=MAX_WATCHDOG_S)]
"""A watchdog [s], in [:data:`MIN_WATCHDOG_S`, :data:`MAX_WATCHDOG_S`]."""
MIN_VALIDITY_S: Final = 0.001
"""Shortest validity of a stream's commands [s]."""
Validity = Annotated[Positive, Field(ge=MIN_VALIDITY_S, le=MAX_WATCHDOG_S)]
"""How long a command is valid [s], in [:data:`MIN_VALIDITY_S`, :data:`MAX_WATCHDOG_S`]."""
FilterStatusName = Literal["ok", "modified", "infeasible"]
"""What the filter did to the reference."""
CommandStatusName = Literal["ok", "modified", "infeasible", "stopped", "closed", "error"]
"""What a stream's command is: a filter answer, the watchdog's stop, the end, or an error."""


class SharedWorldDocument(Message):
    """The payload of a put on ``<prefix>/worlds/<name>``: a world and its version.

    A worker keeps the highest version it has seen (at equal versions, the larger SHA-256);
    ``PlanClient.put_world`` puts one more than the highest any worker holds.
    """

    version: int = Field(ge=1, le=MAX_WORLD_VERSION, description="Version, >= 1.")
    world: WorldSpec = Field(description="The world, as inline in a request.")


class SharedWorldReply(WireModel):
    """One worker's copy of a shared world (a reply of a get on ``<prefix>/worlds/<name>``)."""

    model_config = ConfigDict(frozen=True)

    world_version: WorldVersion
    world: WorldSpec
    worker: str = Field(description="Id of the worker that holds it.")


class FilterFields(Message):
    """What a filter query and a stream share: the robot, its world and the rows' settings."""

    version: Literal[1] = Field(default=PROTOCOL_VERSION, description="Protocol version.")
    id: str | None = Field(
        default=None, max_length=128, description="Caller's tag, echoed back in the reply."
    )
    robot: RobotField = Field(description="Robot name (see the robots key), or a URDF robot.")
    collision_model: CollisionModelField = None
    fixed_joints: FixedJointsField = None
    attached_objects: AttachedObjectsField = None
    allowed_collisions: AllowedCollisionsField = None
    world: WorldField = Field(
        default="sphereworld",
        description="A shipped world by name, a shared world by name, or an inline world.",
    )
    margin: NonNegative | None = Field(
        default=None,
        description=(
            "Clearance margin [m]: the rows keep d - margin >= 0; 0 on planar robots and "
            f"{planners.SPATIAL_MARGIN:g} on spatial arms if omitted."
        ),
    )
    self_collision: bool | None = Field(
        default=None,
        description="Keep the robot's own bodies apart; on for spatial arms if omitted.",
    )
    protect: ProtectName | None = Field(
        default=None,
        description="Keep the tool point or every collision body clear; the robot's default.",
    )
    cbf_rate: CbfRate = Field(
        default=DEFAULT_CBF_RATE,
        description=(
            "CBF rate c_h [1/s], at most 1000: a barrier h may shrink at most at c_h h per second."
        ),
    )
    velocity_scale: ScaleField = Field(
        default=1.0, description="Share of the URDF's joint velocity limits the answer keeps."
    )


class FilterReference(Message):
    """A configuration and the velocity wanted there."""

    q: list[Finite] = Field(description="Configuration, one value per joint [rad] or [m].")
    qdot_ref: list[Finite] | None = Field(
        default=None, description="Wanted joint velocity [rad/s] or [m/s], one per joint."
    )
    tool_velocity: list[Finite] | None = Field(
        default=None,
        description=(
            "Wanted tool velocity instead of qdot_ref: 3 values (linear [m/s]) or 6 (linear, "
            "then angular [rad/s]), world axes; mapped by damped least squares."
        ),
    )

    @model_validator(mode="after")
    def _one_reference(self) -> FilterReference:
        given = [n for n in ("qdot_ref", "tool_velocity") if getattr(self, n) is not None]
        if len(given) != 1:
            raise PydanticCustomError(
                "invalid_reference",
                "give exactly one of qdot_ref and tool_velocity (got {got})",
                {"got": ", ".join(given) or "neither", "field": "qdot_ref"},
            )
        if self.tool_velocity is not None and len(self.tool_velocity) not in (3, 6):
            raise PydanticCustomError(
                "invalid_reference",
                "tool_velocity has {n} values; give 3 (linear) or 6 (linear, angular)",
                {"n": len(self.tool_velocity), "field": "tool_velocity"},
            )
        return self


class FilterRequest(FilterFields, FilterReference):
    """A filter query: the safe velocity at ``q`` closest to the reference."""


class FilterRowReply(WireModel):
    """A row that binds at the answer."""

    model_config = ConfigDict(frozen=True)

    kind: Literal["obstacle", "self", "joint_limit", "velocity"]
    label: str = Field(description="body / obstacle, body / body, or the joint's limit.")
    h: float = Field(description="Barrier value: d - margin [m], or the room to the limit.")


class FilterAnswer(WireModel):
    """What a filter query and a stream's command share."""

    model_config = ConfigDict(frozen=True)

    status: CommandStatusName = Field(description="ok, modified, infeasible (or a stream's end).")
    qdot: list[float] = Field(description="The safe joint velocity [rad/s] or [m/s].")
    active: list[FilterRowReply] = Field(
        default_factory=list, description="The rows that bind at qdot."
    )
    h_min: float | None = Field(
        default=None, description="Smallest barrier value d - margin [m] (null without rows)."
    )
    closest: str = Field(default="", description="The row of h_min.")
    reason: str = Field(description="One sentence on the outcome.")
    world_version: WorldVersion | None = Field(
        default=None, description="The shared world's version used (null for other worlds)."
    )


class FilterReply(FilterAnswer):
    """The reply of a filter query."""

    version: Literal[1] = Field(default=PROTOCOL_VERSION, description="Protocol version.")
    id: str | None = Field(default=None, description="The request's id.")
    robot: str
    qdot_ref: list[float] = Field(description="The reference the answer is closest to.")
    margin: float = Field(description="Clearance margin in force [m].")
    iterations: int = Field(description="OSQP iterations (0 when the reference was kept).")
    filter_time_s: float = Field(description="Time to build and solve the filter [s].")
    worker: str


class StreamOpenRequest(FilterFields):
    """Opens a filter stream on one worker (its ``stream`` key)."""

    watchdog_s: Watchdog = Field(
        default=DEFAULT_WATCHDOG_S,
        description=(
            "Longest wait for the next state [s]: past it the worker publishes a stop (zero "
            "velocity) and closes the stream."
        ),
    )
    validity_s: Validity | None = Field(
        default=None,
        description=(
            "How long after its state's time a command may be used [s] (its valid_until); "
            "the watchdog if omitted."
        ),
    )

    @property
    def command_validity(self) -> float:
        """How long a command is valid after its state's time [s]."""
        return self.validity_s if self.validity_s is not None else self.watchdog_s


class StreamOpened(WireModel):
    """The reply of a stream's opening: where to publish states and read commands."""

    model_config = ConfigDict(frozen=True)

    version: Literal[1] = Field(default=PROTOCOL_VERSION, description="Protocol version.")
    id: str | None = Field(default=None, description="The request's id.")
    stream: str = Field(description="The stream's id.")
    state_key: str = Field(description="Where the client puts its states (a delete closes).")
    command_key: str = Field(description="Where the worker puts the commands.")
    watchdog_s: float
    validity_s: float = Field(description="How long after its state a command is valid [s].")
    robot: str
    joint_names: list[str]
    margin: float
    world_version: WorldVersion | None = None
    worker: str


class StreamState(FilterReference):
    """A state of a stream's control loop: its number, time, configuration and reference."""

    seq: int = Field(ge=0, description="Sequence number, echoed in the command.")
    time: Finite | None = Field(
        default=None,
        description=(
            "The client's clock at sending [s]; the command's valid_until is on this clock "
            "(the worker's wall clock if omitted)."
        ),
    )


class StreamCommand(FilterAnswer):
    """A command of a stream: the filter's answer to one state, or the stream's end.

    ``stopped`` is the watchdog's stop (zero velocity, the stream is closed), ``closed`` the
    end of the stream for another reason (the client's delete, a deleted world, a stopping
    worker; ``error`` then says why in code), ``error`` a state that could not be used (zero
    velocity; the stream goes on).
    """

    stream: str
    seq: int | None = Field(description="The state's sequence number (null if unreadable).")
    valid_until: float | None = Field(
        description="Past this time the command must not be used (the state's clock) [s]."
    )
    filter_time_s: float = Field(default=0.0, description="Time to answer the state [s].")
    error: ErrorDetail | None = Field(default=None, description="Why, for error and closed.")
    worker: str


def filter_schemas() -> dict[str, object]:
    """The filter's, streams' and shared worlds' JSON Schemas and caps (on the schema key)."""
    return {
        "filter_caps": {
            "max_streams_per_worker": MAX_STREAMS,
            "watchdog_s": {
                "min": MIN_WATCHDOG_S,
                "max": MAX_WATCHDOG_S,
                "default": DEFAULT_WATCHDOG_S,
            },
            "validity_s": {"min": MIN_VALIDITY_S, "max": MAX_WATCHDOG_S, "default": "watchdog_s"},
            "cbf_rate": {"max": MAX_CBF_RATE, "default": DEFAULT_CBF_RATE},
        },
        "filter_request": FilterRequest.model_json_schema(),
        "filter_reply": FilterReply.model_json_schema(),
        "stream_open_request": StreamOpenRequest.model_json_schema(),
        "stream_opened": StreamOpened.model_json_schema(),
        "stream_state": StreamState.model_json_schema(),
        "stream_command": StreamCommand.model_json_schema(),
        "shared_world": SharedWorldDocument.model_json_schema(),
        "shared_world_reply": SharedWorldReply.model_json_schema(),
    }
