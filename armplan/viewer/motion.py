"""A motion in time, for animations that play at a trajectory's own pace."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]

FRAME_RATE = 30.0
"""Frames per second of a timed animation [Hz]."""


@dataclass(frozen=True)
class TimedMotion:
    """Configurations at increasing times.

    Attributes:
        times: Sample times from 0, increasing, (k,) [s].
        positions: Configurations, (k, nq).

    Raises:
        ValueError: Sizes that differ, times that do not start at 0 or do not increase, or
            non-finite values.
    """

    times: FloatArray
    positions: FloatArray

    def __post_init__(self) -> None:
        times = np.asarray(self.times, dtype=float).reshape(-1)
        positions = np.atleast_2d(np.asarray(self.positions, dtype=float))
        if positions.shape[0] != times.size or times.size == 0:
            raise ValueError("times and positions must have one row per sample")
        if not (np.all(np.isfinite(times)) and np.all(np.isfinite(positions))):
            raise ValueError("times and positions must be finite")
        if times[0] != 0.0 or np.any(np.diff(times) <= 0.0):
            raise ValueError("times must start at 0 and increase")
        object.__setattr__(self, "times", times)
        object.__setattr__(self, "positions", positions)

    @property
    def duration(self) -> float:
        """Time of the last sample [s]."""
        return float(self.times[-1])

    def frames(self, rate: float = FRAME_RATE) -> FloatArray:
        """The configuration at every frame ``i / rate`` up to the end, (m, nq).

        Linearly interpolated between samples; the last frame is the last sample.
        """
        if not (math.isfinite(rate) and rate > 0.0):
            raise ValueError(f"rate must be a finite number > 0 [Hz], got {rate}")
        count = max(math.ceil(self.duration * rate), 0) + 1
        at = np.minimum(np.arange(count) / rate, self.duration)
        columns = [np.interp(at, self.times, column) for column in self.positions.T]
        return np.column_stack(columns)
