"""Errors of the sampling-based planner: every message names the field and what it allows."""

from __future__ import annotations


class RrtError(Exception):
    """Base class of the errors this package raises."""


class InvalidRrtParameterError(RrtError, ValueError):
    """A parameter of the sampling-based planner outside its range.

    Args:
        field: Name of the field.
        value: The value given.
        allowed: What the field allows, with its unit.
    """

    def __init__(self, field: str, value: object, allowed: str) -> None:
        self.field = field
        self.value = value
        self.allowed = allowed
        super().__init__(f"{field} = {value!r} is not allowed; it must be {allowed}")


class UnsupportedProtectionError(RrtError):
    """The compiled checks cover whole-body protection only."""

    def __init__(self, protect: str) -> None:
        super().__init__(
            f"protect = {protect!r}: the compiled sampling checks cover protect = 'body' only"
        )
        self.protect = protect
