"""Exceptions of the goals package."""

from __future__ import annotations

from collections.abc import Sequence


class GoalError(Exception):
    """Base class of every error raised by the goals package.

    Attributes:
        field: Name of the offending input (e.g. ``goal.orientation``).
    """

    def __init__(self, message: str, field: str) -> None:
        self.field = field
        super().__init__(message)


class InvalidGoalError(GoalError):
    """A goal whose values the robot cannot use: wrong size, non-finite, not a rotation."""


class UnknownGoalFrameError(GoalError):
    """A tool frame that the robot's model does not have.

    Attributes:
        value: The frame that was asked for.
        known: The frames the model has.
    """

    def __init__(self, value: str, known: Sequence[str]) -> None:
        self.value = value
        self.known = tuple(known)
        super().__init__(
            f"tool_frame {value!r} is not a frame of the robot; its frames: "
            + ", ".join(self.known),
            "tool_frame",
        )
