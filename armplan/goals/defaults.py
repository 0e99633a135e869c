"""Defaults of goals that the wire protocol reads without Pinocchio."""

from typing import Final

DEFAULT_ORIENTATION_WEIGHT: Final = 0.3
"""Default weight of the orientation error against the position error [m/rad]: a rotation
counts as the displacement it gives a point 0.3 m from the frame's origin (a hand's length),
so that a pose goal's orientation converges along with its position."""
