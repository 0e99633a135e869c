"""How a Cartesian path ends, and how long it may be.

The wire protocol reads these without Pinocchio; :mod:`armplan.ik.cartesian` follows the paths.
"""

from enum import StrEnum
from typing import Final

MAX_STEPS: Final = 20_000
"""Most steps of one path."""


class CartesianStatus(StrEnum):
    """How a Cartesian path ended."""

    COMPLETE = "complete"
    """Every waypoint was reached."""
    COLLISION = "collision"
    """A configuration or the motion to it is not clear by the margin."""
    JOINT_LIMIT = "joint_limit"
    """A step needs a configuration outside the joint limits."""
    JUMP = "jump"
    """A joint-space jump: the path is cut before it."""
    IK_FAILED = "ik_failed"
    """A step's Newton iterations did not converge (out of reach, a singularity)."""
    START_IN_COLLISION = "start_in_collision"
    """The start configuration is not clear by the margin: nothing was followed."""
    CANCELLED = "cancelled"
    """The cancel flag was set."""
