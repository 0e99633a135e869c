"""Errors of the service, and the one place where every exception becomes an error code."""

from __future__ import annotations

import logging
import re
from collections.abc import Sequence

from pydantic import ValidationError
from pydantic_core import ErrorDetails

import planners
import robots
from armplan import goals, ik, rrt, trajectories
from robots.distance_text import measured
from service.protocol import (
    MAX_JSON_DEPTH,
    MAX_SWEEP_CELLS,
    UNION_TAGS,
    ErrorCode,
    ErrorDetail,
    ErrorReply,
)

LOG = logging.getLogger(__name__)


class ServiceError(Exception):
    """Base class of the errors raised by the service package."""


class StartupError(ServiceError):
    """The service or one of its workers could not start."""


class RequestError(ServiceError):
    """A request that the service answers with an error reply.

    Attributes:
        code: The error code sent to the client.
        field: Dotted path of the offending field, or ``None`` for the whole request.
        allowed: The values the field allows, when they are few (empty: not listed).
    """

    code: ErrorCode = ErrorCode.INTERNAL

    def __init__(self, message: str, field: str | None = None, allowed: Sequence[str] = ()) -> None:
        self.field = field
        self.allowed = tuple(allowed)
        super().__init__(message)


class MalformedJsonError(RequestError):
    """The payload is empty, not UTF-8 or not JSON."""

    code = ErrorCode.MALFORMED_JSON


class PayloadTooLargeError(RequestError):
    """The payload is above :data:`service.protocol.MAX_REQUEST_BYTES`."""

    code = ErrorCode.TOO_LARGE


class NestingTooDeepError(RequestError):
    """Arrays and objects nest deeper than :data:`service.protocol.MAX_JSON_DEPTH`."""

    code = ErrorCode.TOO_LARGE

    def __init__(self) -> None:
        super().__init__(
            f"the request's arrays and objects nest deeper than the cap of {MAX_JSON_DEPTH} levels"
        )


class SweepTooLargeError(RequestError):
    """A sweep request with more plans than :data:`service.protocol.MAX_SWEEP_CELLS`."""

    code = ErrorCode.TOO_LARGE

    def __init__(self, cells: int, sizes: dict[str, int]) -> None:
        field = max(sizes, key=lambda name: sizes[name])
        product = " × ".join(f"{n} {name}" for name, n in sizes.items())
        super().__init__(
            f"the sweep has {product} = {cells} plans, above the cap of {MAX_SWEEP_CELLS} "
            f"plans; shorten {field} (the longest list)",
            field,
        )


class StartInCollisionError(RequestError):
    """A protected point or body touches or is inside an obstacle at the start: ``d <= 0``.

    A start clear of contact but closer than the margin is planned: its path leaves the margin
    first.

    Attributes:
        obstacle: The nearest row's name (``sphere 1``, ``tool_0 / sphere 1``, or two bodies
            of the robot ``panda_link5_1 / panda_hand_0``).
        distance: Its signed distance [m].
        margin: The clearance margin in force [m].
    """

    code = ErrorCode.START_IN_COLLISION

    def __init__(self, obstacle: str, distance: float, margin: float = 0.0) -> None:
        self.obstacle = obstacle
        self.distance = distance + 0.0  # -0.0 reads as 0
        self.margin = margin
        super().__init__(
            f"start is in collision: {obstacle} ({_signed_distance_text(self.distance)}); "
            "choose a start in free space (signed distance > 0)",
            "start",
        )


class StartInMarginError(RequestError):
    """A start clear of contact but inside the margin, with no way out of the margin.

    Attributes:
        obstacle: The nearest row's name.
        distance: Its signed distance [m], > 0.
        margin: The clearance margin in force [m].
    """

    code = ErrorCode.START_IN_COLLISION

    def __init__(self, obstacle: str, distance: float, margin: float, why: str) -> None:
        self.obstacle = obstacle
        self.distance = distance
        self.margin = margin
        super().__init__(
            f"start is inside the margin: {obstacle} (signed distance {distance:.6g} m <= the "
            f"margin {margin:g} m) and {why}; choose a start clear by more than the margin, "
            "or a smaller margin",
            "start",
        )


def _signed_distance_text(distance: float) -> str:
    """``signed distance -0.002 m <= 0``, or ``in contact, depth unknown`` when coal gave none."""
    if not measured(distance):
        return "in contact, depth unknown"
    return f"signed distance {distance:.6g} m <= 0"


class InvalidAttachedShapeError(RequestError):
    """A shape of ``attached_objects`` that the world format refuses, or that is not a solid."""

    code = ErrorCode.INVALID_REQUEST


class ForbiddenError(RequestError):
    """The request asks for something this service does not allow (e.g. a URDF file)."""

    code = ErrorCode.FORBIDDEN


class InvalidUrdfError(RequestError):
    """A URDF robot whose file or folders cannot be used (missing, not absolute, ...)."""

    code = ErrorCode.INVALID_REQUEST


class UrdfTooLargeError(RequestError):
    """A URDF file, one of its meshes or all of them together above a cap."""

    code = ErrorCode.TOO_LARGE

    def __init__(self, what: str, cap: str) -> None:
        super().__init__(f"{what}, above the cap of {cap}", "robot.urdf")


class WorkerStoppingError(RequestError):
    """The worker is shutting down and plans no more."""

    code = ErrorCode.UNAVAILABLE

    def __init__(self) -> None:
        super().__init__("this worker is stopping; send the request to another worker")


class WorkerBusyError(RequestError):
    """The worker already holds its cap of plan requests."""

    code = ErrorCode.UNAVAILABLE

    def __init__(self, cap: int) -> None:
        super().__init__(
            f"this worker already holds {cap} plan requests, its cap; send the request to "
            "another worker"
        )


def field_path(loc: Sequence[int | str]) -> str | None:
    """A pydantic error location as a dotted path with indices, e.g. ``world.spheres[0]``.

    Validation tags of unions (:data:`service.protocol.UNION_TAGS`) are dropped.
    """
    out = ""
    for part in loc:
        if isinstance(part, int):
            out += f"[{part}]"
        elif part not in UNION_TAGS:
            out += f".{part}" if out else part
    return out or None


_CUSTOM_CODES = {
    ErrorCode.NON_FINITE.value: ErrorCode.NON_FINITE,
    ErrorCode.TOO_LARGE.value: ErrorCode.TOO_LARGE,
}
"""Pydantic error types raised by the protocol's own validators, by their code.

The protocol's validators may also put ``field`` (a sub-field to append to the location) and
``allowed`` (a comma-separated list) in an error's context.
"""


_LITERAL = re.compile(r"'([^']*)'")
"""A quoted value in pydantic's ``expected`` context of a literal error."""


def _validation_detail(exc: ValidationError) -> ErrorDetail:
    """The first error of a failed request validation."""
    errors = exc.errors(include_url=False)
    first: ErrorDetails = errors[0]
    ctx = first.get("ctx") or {}
    loc = tuple(first["loc"])
    if "field" in ctx:
        loc = (*loc, str(ctx["field"]))
    if "allowed" in ctx:
        allowed: list[str] | None = str(ctx["allowed"]).split(", ")
    elif first["type"] == "literal_error":
        allowed = _LITERAL.findall(str(ctx.get("expected", ""))) or None
    else:
        allowed = None
    path = field_path(loc)
    code = _CUSTOM_CODES.get(first["type"], ErrorCode.INVALID_REQUEST)
    message = f"{path}: {first['msg']}" if path else f"request: {first['msg']}"
    if len(errors) > 1:
        message += f" (and {len(errors) - 1} more problem{'s' if len(errors) > 2 else ''})"
    return ErrorDetail(code=code, message=message, field=path, allowed=allowed)


def error_detail(exc: BaseException) -> ErrorDetail:
    """The error code, message and field of any exception raised while answering.

    This is the only place where exceptions are mapped to error codes.

    Args:
        exc: What was raised.

    Returns:
        The detail sent to the client. Unexpected exceptions become ``internal``.
    """
    match exc:
        case RequestError():
            allowed = list(exc.allowed) if exc.allowed else None
            return ErrorDetail(code=exc.code, message=str(exc), field=exc.field, allowed=allowed)
        case ValidationError():
            return _validation_detail(exc)
        case robots.UnknownRobotError():
            return ErrorDetail(
                code=ErrorCode.UNKNOWN_ROBOT,
                message=str(exc),
                field="robot",
                allowed=list(exc.known),
            )
        case planners.UnknownWorldError():
            return ErrorDetail(
                code=ErrorCode.UNKNOWN_WORLD,
                message=str(exc),
                field="world",
                allowed=list(exc.choices),
            )
        case robots.UnknownCollisionModelError():
            return ErrorDetail(
                code=ErrorCode.INVALID_REQUEST,
                message=str(exc),
                field=exc.field,
                allowed=list(exc.known),
            )
        case robots.FixedJointError():
            return ErrorDetail(
                code=ErrorCode.INVALID_REQUEST,
                message=str(exc),
                field=exc.field,
                allowed=list(exc.allowed) or None,
            )
        case robots.AttachmentError():
            return ErrorDetail(
                code=ErrorCode.INVALID_REQUEST,
                message=str(exc),
                field=exc.field,
                allowed=list(exc.allowed) or None,
            )
        case robots.UnknownFrameError():
            # Only a request's URDF robot is loaded while answering: its field is under robot.
            return ErrorDetail(
                code=ErrorCode.INVALID_REQUEST,
                message=f"robot.{exc}",
                field=f"robot.{exc.field}",
                allowed=list(exc.known),
            )
        case robots.RobotDataError():
            return ErrorDetail(
                code=ErrorCode.INVALID_REQUEST, message=f"robot.{exc}", field="robot.urdf"
            )
        case robots.WrongDimensionError():
            return ErrorDetail(code=ErrorCode.WRONG_DIMENSION, message=str(exc), field=exc.field)
        case robots.NonFiniteError():
            return ErrorDetail(code=ErrorCode.NON_FINITE, message=str(exc), field=exc.field)
        case robots.OutOfLimitsError():
            return ErrorDetail(code=ErrorCode.OUT_OF_LIMITS, message=str(exc), field=exc.field)
        case planners.WorldFormatError():
            return ErrorDetail(
                code=ErrorCode.INVALID_REQUEST,
                message=f"world.{exc}",
                field=f"world.{exc.field}",
            )
        case planners.NoCollisionBodiesError():
            return ErrorDetail(
                code=ErrorCode.INVALID_REQUEST,
                message=str(exc),
                field=exc.field,
                allowed=list(exc.choices),
            )
        case planners.UnknownChoiceError():
            return ErrorDetail(
                code=ErrorCode.INVALID_REQUEST,
                message=str(exc),
                field=exc.field,
                allowed=list(exc.choices),
            )
        case trajectories.InvalidLimitError() | rrt.InvalidRrtParameterError():
            return ErrorDetail(code=ErrorCode.INVALID_REQUEST, message=str(exc), field=exc.field)
        case goals.UnknownGoalFrameError():
            return ErrorDetail(
                code=ErrorCode.INVALID_REQUEST,
                message=str(exc),
                field=exc.field,
                allowed=list(exc.known),
            )
        case goals.GoalError():
            return ErrorDetail(code=ErrorCode.INVALID_REQUEST, message=str(exc), field=exc.field)
        case ik.UnknownLinkError():
            return ErrorDetail(
                code=ErrorCode.INVALID_REQUEST,
                message=str(exc),
                field=exc.field,
                allowed=list(exc.known),
            )
        case ik.PathTooLongError():
            return ErrorDetail(code=ErrorCode.TOO_LARGE, message=str(exc), field=exc.field)
        case ik.IkError():
            return ErrorDetail(code=ErrorCode.INVALID_REQUEST, message=str(exc), field=exc.field)
        case planners.PlannerError():
            return ErrorDetail(code=ErrorCode.INVALID_REQUEST, message=str(exc), field=exc.field)
        case _:
            LOG.error("internal error", exc_info=exc)
            return ErrorDetail(
                code=ErrorCode.INTERNAL,
                message=f"internal error ({type(exc).__name__}: {exc}); the service is still "
                "running and the request may be sent again",
            )


def error_reply(exc: BaseException, worker: str | None) -> ErrorReply:
    """The error reply of ``exc``, answered by ``worker``."""
    return ErrorReply(error=error_detail(exc), worker=worker)
