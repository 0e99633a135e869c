"""Exceptions of the robots package."""

from __future__ import annotations

from collections.abc import Sequence


class RobotError(Exception):
    """Base class of every error raised by the robots package."""


class UnknownRobotError(RobotError):
    """The robot name is not one of the known robots.

    Attributes:
        name: The name that was asked for.
        known: The names that can be loaded.
    """

    def __init__(self, name: str, known: Sequence[str]) -> None:
        self.name = name
        self.known = tuple(known)
        super().__init__(f"unknown robot {name!r}; known robots: {', '.join(self.known)}")


class ConfigurationError(RobotError):
    """A configuration that the robot cannot take.

    Attributes:
        field: Name of the offending input (e.g. ``start``).
    """

    def __init__(self, message: str, field: str) -> None:
        self.field = field
        super().__init__(message)


class WrongDimensionError(ConfigurationError):
    """A configuration or position with the wrong number of values."""

    def __init__(self, field: str, expected: int, got: int) -> None:
        self.expected = expected
        self.got = got
        super().__init__(f"{field} must have {expected} values, got {got}", field)


class NonFiniteError(ConfigurationError):
    """A configuration or position holding NaN or infinity."""

    def __init__(self, field: str, values: Sequence[float]) -> None:
        super().__init__(f"{field} must be finite numbers, got {list(values)}", field)


class OutOfLimitsError(ConfigurationError):
    """A configuration outside the joint position limits."""

    def __init__(self, field: str, joint: str, value: float, lower: float, upper: float) -> None:
        self.joint = joint
        super().__init__(
            f"{field}: joint {joint!r} = {value:.6g} is outside its limits "
            f"[{lower:.6g}, {upper:.6g}]",
            field,
        )


class RobotDataError(RobotError):
    """Robot description files that cannot be found or loaded."""


class UnknownFrameError(RobotError):
    """A frame or joint name that the model does not have.

    Attributes:
        field: Name of the offending input (e.g. ``tool_frame``).
        value: The name that was asked for.
        known: The names the model has.
    """

    def __init__(self, field: str, value: str, known: Sequence[str]) -> None:
        self.field = field
        self.value = value
        self.known = tuple(known)
        shown = ", ".join(list(known)[:12]) + (", …" if len(known) > 12 else "")
        super().__init__(f"{field} = {value!r} is not in the model; choose one of: {shown}")


class StaleStateError(RobotError):
    """A kinematic state used after the robot's data moved to another configuration."""

    def __init__(self, robot: str, stamp: int, current: int) -> None:
        super().__init__(
            f"robot {robot!r}: this kinematic state (update {stamp}) is no longer the robot's "
            f"data (update {current}); compute it again with Robot.kinematics(q)"
        )
        self.stamp = stamp
        self.current = current


class UnknownCollisionModelError(RobotError):
    """A collision model that the robot does not have.

    Attributes:
        field: ``collision_model``.
        robot: The robot's name.
        value: The model that was asked for.
        known: The robot's collision models.
    """

    field = "collision_model"

    def __init__(self, robot: str, value: str, known: Sequence[str]) -> None:
        self.robot = robot
        self.value = value
        self.known = tuple(known)
        super().__init__(
            f"collision_model = {value!r} is not a collision model of robot {robot!r}; "
            f"choose one of: {', '.join(self.known)}"
        )


class FixedJointError(RobotError):
    """A value of ``fixed_joints`` that the robot cannot take.

    Attributes:
        field: ``fixed_joints``.
        allowed: The names the field allows, when the error is about a name (else empty).
    """

    field = "fixed_joints"

    def __init__(self, message: str, allowed: Sequence[str] = ()) -> None:
        self.allowed = tuple(allowed)
        super().__init__(message)


class UnknownFixedJointError(FixedJointError):
    """A joint of ``fixed_joints`` that is not one of the robot's locked joints.

    Attributes:
        joint: The name that was given.
    """

    def __init__(self, robot: str, joint: str, lockable: Sequence[str]) -> None:
        self.joint = joint
        if lockable:
            which = f"the lockable joints are: {', '.join(lockable)}"
        else:
            which = f"robot {robot!r} has no lockable joints"
        super().__init__(
            f"fixed_joints: {joint!r} is not a locked joint of robot {robot!r}; {which}",
            lockable,
        )


class FixedJointLimitError(FixedJointError):
    """A value of ``fixed_joints`` outside its joint's position limits.

    Attributes:
        joint: The joint.
        value: The value that was given [rad] or [m].
    """

    def __init__(self, joint: str, value: float, lower: float, upper: float) -> None:
        self.joint = joint
        self.value = value
        super().__init__(
            f"fixed_joints: joint {joint!r} = {value:.6g} is outside its limits "
            f"[{lower:.6g}, {upper:.6g}]"
        )


class AttachmentError(RobotError):
    """A held object or an allowed collision pair that the robot cannot take.

    Attributes:
        field: Path of the offending request field (e.g. ``attached_objects[0].link_name``).
        value: The value that was given.
        allowed: The names the field allows, when the error is about a name (else empty).
    """

    def __init__(self, message: str, field: str, value: str, allowed: Sequence[str] = ()) -> None:
        self.field = field
        self.value = value
        self.allowed = tuple(allowed)
        super().__init__(message)


def _listed(names: Sequence[str], most: int = 40) -> str:
    """``names`` joined by commas, the first ``most`` of them."""
    return ", ".join(list(names)[:most]) + (", …" if len(names) > most else "")


class UnknownLinkError(AttachmentError):
    """A link name (an attached object's ``link_name`` or ``touch_links``) the robot lacks."""

    def __init__(self, field: str, value: str, robot: str, links: Sequence[str]) -> None:
        super().__init__(
            f"{field} = {value!r} is not a link of {robot}; choose one of: {_listed(links)}",
            field,
            value,
            links,
        )


class UnknownObjectNameError(AttachmentError):
    """A name of ``allowed_collisions`` that is no link, attached object or world obstacle."""

    def __init__(self, field: str, value: str, robot: str, known: Sequence[str]) -> None:
        super().__init__(
            f"{field} = {value!r} is not a link of {robot}, an attached object or an obstacle "
            f"of the world; choose one of: {_listed(known)}",
            field,
            value,
            known,
        )


class DuplicateObjectIdError(AttachmentError):
    """An attached object's id given twice, or the name of one of the robot's links."""
