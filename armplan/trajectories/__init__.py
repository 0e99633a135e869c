"""Executable trajectories: certified-clear, simplified, time-optimal under joint limits.

:func:`time_path` turns a plan's path into a :class:`Trajectory` sampled at a fixed rate;
:class:`JointLimits` holds the velocity and acceleration limits (URDF velocities, documented
acceleration defaults per shipped robot); :class:`SegmentChecker` certifies joint-space
segments and curves by conservative advancement; :func:`simplify` drops redundant points and
takes only certified shortcuts.
"""

from __future__ import annotations

from importlib import import_module
from importlib.util import find_spec
from typing import TYPE_CHECKING, Any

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

_EXPORTS: dict[str, str] = {
    "CurveCheck": "armplan.trajectories.checker",
    "MotionBound": "armplan.trajectories.checker",
    "RowGroup": "armplan.trajectories.checker",
    "SegmentChecker": "armplan.trajectories.checker",
    "InvalidLimitError": "armplan.trajectories.exceptions",
    "InvalidPathError": "armplan.trajectories.exceptions",
    "TrajectoryError": "armplan.trajectories.exceptions",
    "UnsupportedRobotError": "armplan.trajectories.exceptions",
    "JointLimits": "armplan.trajectories.limits",
    "Shortcuts": "armplan.trajectories.shortcuts",
    "Simplified": "armplan.trajectories.shortcuts",
    "simplify": "armplan.trajectories.shortcuts",
    "Timings": "armplan.trajectories.timing",
    "TimingStatus": "armplan.trajectories.timing",
    "Trajectory": "armplan.trajectories.timing",
    "time_path": "armplan.trajectories.timing",
}
"""Public name → the module that defines it, imported when first read: importing the package
imports none of its modules."""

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


def __getattr__(name: str) -> Any:
    """Import a public name, or a submodule, on first use (PEP 562)."""
    module = _EXPORTS.get(name)
    if module is None:
        if find_spec(f"{__name__}.{name}") is None:
            raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
        return import_module(f"{__name__}.{name}")
    value = getattr(import_module(module), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted({*globals(), *_EXPORTS})
