"""Where the ``example-robot-data`` package keeps its robot files."""

from __future__ import annotations

import importlib.metadata
from functools import cache
from pathlib import Path

from robots.exceptions import RobotDataError

DISTRIBUTION = "example-robot-data"
"""Name of the installed distribution that ships the robot descriptions."""
PACKAGE = "example-robot-data"
"""ROS package name used by the URDFs' ``package://`` mesh paths."""


@cache
def share_dir() -> Path:
    """The folder that contains ``example-robot-data``, for Pinocchio's ``package_dirs``.

    It is found from the installed distribution's file list, not from a fixed path.

    Raises:
        RobotDataError: The distribution is not installed or ships no robot files.
    """
    try:
        dist = importlib.metadata.distribution(DISTRIBUTION)
    except importlib.metadata.PackageNotFoundError:
        raise RobotDataError(f"the {DISTRIBUTION!r} package is not installed") from None
    for file in dist.files or ():
        parts = file.parts
        if PACKAGE in parts and "robots" in parts and file.suffix == ".urdf":
            index = parts.index(PACKAGE)
            return Path(str(dist.locate_file(Path(*parts[:index])))).resolve()
    raise RobotDataError(f"the {DISTRIBUTION!r} package ships no URDF under {PACKAGE}/robots")


def urdf_path(description: str, filename: str) -> Path:
    """Path of a URDF of ``example-robot-data``.

    Args:
        description: Robot folder, e.g. ``panda_description``.
        filename: URDF file name, e.g. ``panda_collision.urdf``.

    Raises:
        RobotDataError: The file does not exist.
    """
    path = share_dir() / PACKAGE / "robots" / description / "urdf" / filename
    if not path.is_file():
        raise RobotDataError(f"{PACKAGE} has no {description}/urdf/{filename}")
    return path
