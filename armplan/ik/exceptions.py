"""Exceptions of the ik package's Cartesian paths.

Every message names the offending field and what it allows, so that it can be shown to a user
as it is.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Final

INVALID_LINK_NAME: Final = -18
"""``moveit_msgs/MoveItErrorCodes.INVALID_LINK_NAME``: what MoveIt answers for an unknown link."""


class IkError(Exception):
    """Base class of the errors this package raises.

    Attributes:
        field: Name of the offending input, dotted for nested fields.
    """

    def __init__(self, message: str, field: str) -> None:
        self.field = field
        super().__init__(message)


class CartesianParameterError(IkError):
    """A parameter of a Cartesian path outside its range (a step, a threshold, a waypoint).

    Attributes:
        value: The value given.
        allowed: What the field allows, with its unit.
    """

    def __init__(self, field: str, value: object, allowed: str) -> None:
        self.value = value
        self.allowed = allowed
        super().__init__(f"{field} = {value!r} is not allowed; {field} must be {allowed}", field)


class PathTooLongError(IkError):
    """A Cartesian path that takes more steps than allowed at its step sizes.

    Attributes:
        steps: The steps the path would take.
        cap: The most steps allowed.
    """

    def __init__(self, steps: int, cap: int, field: str = "max_step") -> None:
        self.steps = steps
        self.cap = cap
        super().__init__(
            f"the path takes {steps} steps at this {field}, above the cap of {cap} steps; "
            f"give a larger {field} or shorter segments",
            field,
        )


class UnknownLinkError(IkError):
    """A link the robot's model does not have.

    Attributes:
        value: The link asked for.
        known: The robot's links.
        moveit_code: The MoveIt error code of this failure (``INVALID_LINK_NAME``).
    """

    moveit_code: int = INVALID_LINK_NAME

    def __init__(self, value: str, known: Sequence[str], field: str = "link_name") -> None:
        self.value = value
        self.known = tuple(known)
        super().__init__(
            f"{field} = {value!r} is not a link of the robot; its links: " + ", ".join(self.known),
            field,
        )
