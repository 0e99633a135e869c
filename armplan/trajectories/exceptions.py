"""Errors of the trajectory layer: every message names the field and what it allows."""

from __future__ import annotations


class TrajectoryError(Exception):
    """Base class of the errors this package raises."""


class InvalidLimitError(TrajectoryError, ValueError):
    """A joint limit, scale or option outside its allowed range.

    Args:
        field: Name of the field, with its index (e.g. ``acceleration_limits[2]``).
        value: The value given.
        allowed: What the field allows, with its unit.
    """

    def __init__(self, field: str, value: object, allowed: str) -> None:
        self.field = field
        self.value = value
        self.allowed = allowed
        super().__init__(f"{field} = {value!r} is not allowed; it must be {allowed}")


class InvalidPathError(TrajectoryError, ValueError):
    """A path of the wrong shape, with non-finite values or outside the joint limits."""


class UnsupportedRobotError(TrajectoryError):
    """A robot whose joints the motion bound does not cover (only 1-dof joints are)."""
