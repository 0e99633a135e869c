"""Robots as URDF loaded into Pinocchio, by name."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from robots.exceptions import (
    ConfigurationError,
    NonFiniteError,
    OutOfLimitsError,
    RobotError,
    UnknownRobotError,
    WrongDimensionError,
)
from robots.robot import Robot, ToolKinematics

URDF_DIR = Path(__file__).parent / "urdf"


@dataclass(frozen=True)
class RobotSpec:
    """Where a named robot comes from.

    Attributes:
        urdf: Path of the URDF file.
        tool_frame: Frame whose origin is the tool point.
        task_dim: Number of coordinates of a goal (2 for planar robots).
        description: One line for listings.
    """

    urdf: Path
    tool_frame: str
    task_dim: int
    description: str


REGISTRY: dict[str, RobotSpec] = {
    "point": RobotSpec(
        URDF_DIR / "point_robot.urdf", "tool", 2, "planar point robot (prismatic x, y)"
    ),
    "two_link": RobotSpec(
        URDF_DIR / "two_link.urdf", "tool", 2, "planar two-link arm, links of 5 m"
    ),
}


def names() -> list[str]:
    """Names of the robots that :func:`load` accepts, sorted."""
    return sorted(REGISTRY)


def load(name: str) -> Robot:
    """Load a robot by name.

    Args:
        name: One of :func:`names`.

    Raises:
        UnknownRobotError: The name is not known.
    """
    spec = REGISTRY.get(name)
    if spec is None:
        raise UnknownRobotError(name, names())
    return Robot(name, spec.urdf, spec.tool_frame, spec.task_dim)


__all__ = [
    "ConfigurationError",
    "NonFiniteError",
    "OutOfLimitsError",
    "Robot",
    "RobotError",
    "RobotSpec",
    "ToolKinematics",
    "UnknownRobotError",
    "WrongDimensionError",
    "load",
    "names",
]
