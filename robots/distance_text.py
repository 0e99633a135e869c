"""Signed distances as a person reads them: metres apart, or in contact.

coal reports a penetration it could not measure (its search fails deep inside a mesh or a
cylinder) as about ``-1.8e308``; that is "in contact" with no depth, never a number.
"""

from __future__ import annotations

import math
from typing import Final

UNMEASURED_DEPTH: Final = -1e300
"""A signed distance at or below this (or NaN) is a contact whose depth is unknown [m]."""


def measured(distance: float) -> bool:
    """Whether ``distance`` [m] is a real signed distance (not coal's failed-depth value).

    ``inf`` (nothing to be near) is one; NaN and anything at or below :data:`UNMEASURED_DEPTH`
    are not.
    """
    return not math.isnan(distance) and distance > UNMEASURED_DEPTH


def distance_text(distance: float) -> str:
    """``d = 0.0123 m``, ``d = -0.002 m`` (that deep inside) or ``in contact, depth unknown``."""
    if not measured(distance):
        return "in contact, depth unknown"
    return f"d = {distance + 0.0:.4g} m"


def apart_text(distance: float, label: str) -> str:
    """How far a body is from ``label``, or that it touches it.

    ``0.0123 m from <label>``, ``in contact with <label> (d = -0.002 m)`` or, with no depth,
    ``in contact with <label> (depth unknown)``.
    """
    if not measured(distance):
        return f"in contact with {label} (depth unknown)"
    if distance <= 0.0:
        return f"in contact with {label} (d = {distance + 0.0:.4g} m)"
    return f"{distance:.4g} m from {label}"
