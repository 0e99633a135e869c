"""Exceptions of the moveit package.

Every message names the offending field by its path in the MoveIt message (e.g.
``world.collision_objects[3].primitives[0].type``) and what it allows.
"""

from __future__ import annotations

from collections.abc import Sequence


class MoveItError(Exception):
    """Base class of every error raised by the moveit package.

    Attributes:
        field: Path of the offending field in the message.
    """

    def __init__(self, message: str, field: str) -> None:
        self.field = field
        super().__init__(message)


class MessageFormatError(MoveItError):
    """A field that is missing or has the wrong kind of value."""


class UnsupportedShapeError(MoveItError):
    """A collision object part that armplan's worlds cannot hold (a mesh, a plane, a cone).

    Attributes:
        allowed: The shapes that convert.
    """

    def __init__(self, message: str, field: str, allowed: Sequence[str]) -> None:
        self.allowed = tuple(allowed)
        super().__init__(f"{message}; choose one of: {', '.join(self.allowed)}", field)


class UnsupportedFrameError(MoveItError):
    """A pose given in a frame other than the world's or the robot base's.

    Attributes:
        frame: The frame that was given.
        allowed: The frames that convert.
    """

    def __init__(self, field: str, frame: str, allowed: Sequence[str]) -> None:
        self.frame = frame
        self.allowed = tuple(allowed)
        names = ", ".join(repr(f) for f in self.allowed)
        super().__init__(f"{field} = {frame!r} is not supported; choose one of: {names}", field)


class MissingJointError(MoveItError):
    """A joint of the robot that a start state or a joint goal leaves out.

    Attributes:
        joint: The joint left out.
        required: Every joint the field must name.
    """

    def __init__(self, field: str, joint: str, required: Sequence[str]) -> None:
        self.joint = joint
        self.required = tuple(required)
        super().__init__(
            f"{field} has no {joint}; it must name every joint of the robot: "
            + ", ".join(self.required),
            field,
        )
