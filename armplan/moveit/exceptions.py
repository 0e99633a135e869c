"""Exceptions of the moveit package.

Every message names the offending field by its path in the MoveIt message (e.g.
``world.collision_objects[3].primitives[0].type``) and what it allows. A
:class:`MessageFormatError` is a message that is not well formed (armplan answers it with its
own ``invalid_request`` error); every other error is a well-formed message that MoveIt itself
would refuse, answered as a response whose ``error_code`` is the class's :attr:`~MoveItError.code`.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import ClassVar

from armplan.moveit.codes import MoveItErrorCode


class MoveItError(Exception):
    """Base class of every error raised by the moveit package.

    Attributes:
        field: Path of the offending field in the message.
        code: The MoveIt error code a response to the message carries.
    """

    code: ClassVar[MoveItErrorCode] = MoveItErrorCode.FAILURE

    def __init__(self, message: str, field: str) -> None:
        self.field = field
        super().__init__(message)


class MessageFormatError(MoveItError):
    """A field that is missing or has the wrong kind of value."""


class UnsupportedShapeError(MessageFormatError):
    """A collision object part that armplan's worlds cannot hold (a prism, an octomap).

    Attributes:
        allowed: The shapes that convert.
    """

    def __init__(self, message: str, field: str, allowed: Sequence[str]) -> None:
        self.allowed = tuple(allowed)
        super().__init__(f"{message}; choose one of: {', '.join(self.allowed)}", field)


class UnsupportedFrameError(MoveItError):
    """A pose given in a frame that is neither the world's, the robot base's nor a link's.

    Attributes:
        frame: The frame that was given.
        allowed: The frames that convert.
    """

    code = MoveItErrorCode.FRAME_TRANSFORM_FAILURE

    def __init__(self, field: str, frame: str, allowed: Sequence[str]) -> None:
        self.frame = frame
        self.allowed = tuple(allowed)
        names = ", ".join(repr(f) for f in self.allowed)
        super().__init__(f"{field} = {frame!r} is not a known frame; choose one of: {names}", field)


class InvalidGroupError(MoveItError):
    """A planning group (or robot model) that no robot of the service has.

    Attributes:
        group: The group asked for.
        allowed: The known groups.
    """

    code = MoveItErrorCode.INVALID_GROUP_NAME

    def __init__(self, field: str, group: str, allowed: Sequence[str]) -> None:
        self.group = group
        self.allowed = tuple(allowed)
        super().__init__(
            f"{field} = {group!r} is not a known planning group; choose one of: "
            + ", ".join(self.allowed),
            field,
        )


class InvalidRobotStateError(MoveItError):
    """A start state that does not give the group a configuration."""

    code = MoveItErrorCode.INVALID_ROBOT_STATE


class MissingJointError(InvalidRobotStateError):
    """A joint of the group that a start state leaves out.

    Attributes:
        joint: The joint left out.
        required: Every joint the field must name.
    """

    def __init__(self, field: str, joint: str, required: Sequence[str]) -> None:
        self.joint = joint
        self.required = tuple(required)
        super().__init__(
            f"{field} has no {joint}; it must name every joint of the group: "
            + ", ".join(self.required),
            field,
        )


class InvalidGoalError(MoveItError):
    """Goal constraints that armplan cannot honour (or that constrain nothing)."""

    code = MoveItErrorCode.INVALID_GOAL_CONSTRAINTS


class InvalidLinkError(MoveItError):
    """A link name that the robot does not have.

    Attributes:
        link: The name given.
        allowed: The robot's links.
    """

    code = MoveItErrorCode.INVALID_LINK_NAME

    def __init__(self, field: str, link: str, allowed: Sequence[str]) -> None:
        self.link = link
        self.allowed = tuple(allowed)
        super().__init__(
            f"{field} = {link!r} is not a link of the robot; choose one of: "
            + ", ".join(self.allowed),
            field,
        )


class InvalidObjectError(MoveItError):
    """An operation on a collision object that the scene does not hold.

    Attributes:
        object_id: The id given.
        allowed: The ids the scene holds.
    """

    code = MoveItErrorCode.INVALID_OBJECT_NAME

    def __init__(self, field: str, object_id: str, allowed: Sequence[str]) -> None:
        self.object_id = object_id
        self.allowed = tuple(allowed)
        held = ", ".join(repr(a) for a in self.allowed) if self.allowed else "none"
        super().__init__(
            f"{field} = {object_id!r} is not an object of the scene; it holds: {held}", field
        )
