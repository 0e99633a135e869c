"""Executable trajectories: certified-clear, simplified, time-optimal under joint limits.

:func:`time_path` turns a plan's path into a :class:`Trajectory` sampled at a fixed rate;
:class:`JointLimits` holds the velocity and acceleration limits (URDF velocities, documented
acceleration defaults per shipped robot); :class:`SegmentChecker` certifies joint-space
segments and curves by conservative advancement; :func:`simplify` drops redundant points and
takes only certified shortcuts.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import lazy_loader

if TYPE_CHECKING:
    from armplan.trajectories.checker import CurveCheck, MotionBound, RowGroup, SegmentChecker
    from armplan.trajectories.exceptions import (
        InvalidLimitError,
        InvalidPathError,
        TrajectoryError,
        UnsupportedRobotError,
    )
    from armplan.trajectories.limits import JointLimits
    from armplan.trajectories.shortcuts import Shortcuts, Simplified, simplify
    from armplan.trajectories.timing import Timings, TimingStatus, Trajectory, time_path

__all__ = [
    "CurveCheck",
    "InvalidLimitError",
    "InvalidPathError",
    "JointLimits",
    "MotionBound",
    "RowGroup",
    "SegmentChecker",
    "Shortcuts",
    "Simplified",
    "TimingStatus",
    "Timings",
    "Trajectory",
    "TrajectoryError",
    "UnsupportedRobotError",
    "simplify",
    "time_path",
]

__getattr__, __dir__, _ = lazy_loader.attach(
    __name__,
    submodules=["checker", "exceptions", "limits", "shortcuts", "through", "timing"],
    submod_attrs={
        "checker": ["CurveCheck", "MotionBound", "RowGroup", "SegmentChecker"],
        "exceptions": [
            "InvalidLimitError",
            "InvalidPathError",
            "TrajectoryError",
            "UnsupportedRobotError",
        ],
        "limits": ["JointLimits"],
        "shortcuts": ["Shortcuts", "Simplified", "simplify"],
        "timing": ["Timings", "TimingStatus", "Trajectory", "time_path"],
    },
)
"""Public names and submodules, imported when first read: importing the package imports none
of its modules."""
