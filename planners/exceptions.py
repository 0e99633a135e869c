"""Exceptions of the planners package.

Every message names the offending field and what it allows, so that it can be shown to a user
as it is.
"""

from __future__ import annotations

from collections.abc import Sequence


class PlannerError(Exception):
    """Base class of every error raised by the planners package.

    Attributes:
        field: Name of the offending input, dotted for nested fields.
    """

    def __init__(self, message: str, field: str) -> None:
        self.field = field
        super().__init__(message)


class InvalidParameterError(PlannerError):
    """A numeric parameter outside its allowed range."""

    def __init__(self, field: str, value: object, allowed: str) -> None:
        self.value = value
        self.allowed = allowed
        super().__init__(f"{field} = {value!r} is not allowed; {field} must be {allowed}", field)


class UnknownChoiceError(PlannerError):
    """A name that is not one of a fixed set of choices."""

    def __init__(self, field: str, value: object, choices: Sequence[str]) -> None:
        self.value = value
        self.choices = tuple(choices)
        super().__init__(
            f"{field} = {value!r} is not allowed; choose one of: {', '.join(self.choices)}",
            field,
        )


class NoCollisionBodiesError(PlannerError):
    """Whole-body protection asked for a robot that has no collision geometry.

    Attributes:
        robot: The robot's name.
        choices: What ``protect`` allows for this robot.
    """

    def __init__(self, robot: str, choices: Sequence[str]) -> None:
        self.robot = robot
        self.choices = tuple(choices)
        super().__init__(
            f"protect = 'body' is not allowed: robot {robot!r} has no collision geometry, so "
            f"nothing would be kept clear; choose one of: {', '.join(self.choices)}",
            "protect",
        )


class UnknownWorldError(UnknownChoiceError):
    """A world name that is not shipped."""

    def __init__(self, name: str, known: Sequence[str]) -> None:
        super().__init__("world", name, known)


class WorldFormatError(PlannerError):
    """A world description that does not follow the world format."""
