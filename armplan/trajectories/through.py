"""Timing a path through its own points: every point kept, with its time, velocity, acceleration.

:func:`trajectories.time_path` simplifies a plan's path and samples the timed curve at a fixed
rate; a path whose points are the answer (a Cartesian path's, each on its line) is timed
through them instead. The clamped cubic spline through the points over their normalized
chord-length parameter (the curve :func:`~trajectories.time_path` fits) must stay inside the
joint limits (its exact extrema) and, with a checker, be certified clear as it is
(:meth:`~trajectories.checker.SegmentChecker.check_spline`); TOPP-RA then times it under the
joint velocity and acceleration limits, at rest at both ends, with the points among its grid
points, so that each point's time, velocity and acceleration are read at its own grid point.
The trajectory is sampled densely and stretched uniformly if a limit is passed between grid
points, as :func:`~trajectories.time_path` does. Otherwise (the spline leaves the limits, is
not certified, or TOPP-RA fails) each straight segment between two points is timed on its
own, from rest to rest (the time-optimal bang–coast–bang profile): every point then has zero
velocity and acceleration (the acceleration jumps there).
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.interpolate import CubicSpline

from armplan.trajectories.checker import SegmentChecker, spline_extrema
from armplan.trajectories.exceptions import InvalidPathError, UnsupportedRobotError
from armplan.trajectories.limits import JointLimits
from armplan.trajectories.timing import (
    CHECK_SAMPLES,
    LIMIT_SAFETY,
    TimingStatus,
    _knots,
    _toppra,
    _toppra_sampler,
)
from robots import Robot

FloatArray = NDArray[np.float64]

_KNOT_TOLERANCE = 1e-12
"""How far TOPP-RA's grid point of a path point may lie from its knot."""


@dataclass(frozen=True)
class TimedPoints:
    """A path's own points, timed.

    Attributes:
        status: ``optimal`` (TOPP-RA through the points), ``polyline`` (rest to rest at each
            point) or ``still`` (a single point).
        reason: One sentence on how, with the numbers behind it.
        times: Time of each point from the start, (n,) [s], increasing.
        velocities: Joint velocities at each point, (n, nv) [rad/s] or [m/s].
        accelerations: Joint accelerations at each point, (n, nv) [rad/s²] or [m/s²].
        duration: Time of the last point [s].
        stretch: Uniform time stretch applied after TOPP-RA (1: none).
    """

    status: TimingStatus
    reason: str
    times: FloatArray
    velocities: FloatArray
    accelerations: FloatArray
    duration: float
    stretch: float = 1.0


def _ro(values: ArrayLike) -> FloatArray:
    out = np.array(values, dtype=float)
    out.setflags(write=False)
    return out


def _rest_to_rest(a: FloatArray, b: FloatArray, limits: JointLimits) -> float:
    """Duration of the time-optimal rest-to-rest motion along the straight segment ``a → b``."""
    d = np.abs(b - a)
    moving = d > 0.0
    if not np.any(moving):
        return 0.0
    vmax = float(np.min(limits.velocity[moving] / d[moving]))
    amax = float(np.min(limits.acceleration[moving] / d[moving]))
    ta = vmax / amax
    if amax * ta * ta >= 1.0:  # triangular: the path speed never reaches vmax
        return 2.0 * math.sqrt(1.0 / amax)
    return 2.0 * ta + (1.0 - amax * ta * ta) / vmax


def _polyline(points: FloatArray, limits: JointLimits, why: str) -> TimedPoints:
    """Each segment rest to rest: the points at rest, one after the other."""
    durations = [_rest_to_rest(a, b, limits) for a, b in itertools.pairwise(points)]
    times = np.concatenate([[0.0], np.cumsum(durations)])
    zeros = np.zeros((len(points), points.shape[1]))
    return TimedPoints(
        status=TimingStatus.POLYLINE,
        reason=f"{why}; each of the {len(durations)} segments is timed rest to rest; duration "
        f"{times[-1]:.4g} s",
        times=_ro(times),
        velocities=_ro(zeros),
        accelerations=_ro(zeros),
        duration=float(times[-1]),
    )


def time_through(
    robot: Robot,
    points: ArrayLike,
    limits: JointLimits,
    *,
    checker: SegmentChecker | None = None,
) -> TimedPoints:
    """Time a path through its own points (see the module).

    Args:
        robot: The robot (its joint limits bound the spline).
        points: Configurations, (n, nq) [rad] or [m], n >= 1, no two consecutive ones equal.
        limits: Joint velocity and acceleration limits.
        checker: Certifies the spline through the points; ``None`` to time it unchecked.

    Returns:
        Each point's time, velocity and acceleration.

    Raises:
        UnsupportedRobotError: A robot whose configuration has more values than velocities.
        InvalidPathError: A path of the wrong shape, non-finite, or with two consecutive
            equal points.
    """
    if robot.nq != robot.nv:
        raise UnsupportedRobotError(
            f"{robot.name} has {robot.nq} configuration values for {robot.nv} velocities; "
            "only robots whose joints have one value each are timed"
        )
    pts = np.atleast_2d(np.asarray(points, dtype=float))
    if pts.ndim != 2 or pts.shape[1] != robot.nq or len(pts) == 0:
        raise InvalidPathError(f"points have shape {pts.shape}; they must be (n, {robot.nq})")
    if not np.all(np.isfinite(pts)):
        raise InvalidPathError("points must be finite")
    if len(pts) == 1:
        zeros = np.zeros((1, robot.nv))
        return TimedPoints(
            TimingStatus.STILL, "the path does not move", _ro([0.0]), _ro(zeros), _ro(zeros), 0.0
        )
    if np.any(np.linalg.norm(np.diff(pts, axis=0), axis=1) == 0.0):
        raise InvalidPathError("two consecutive points are equal; drop one of them")
    knots = _knots(pts)
    spline = CubicSpline(knots, pts, bc_type="clamped")
    lo, hi = spline_extrema(spline)
    bad = np.flatnonzero((lo < robot.lower_limits) | (hi > robot.upper_limits))
    if bad.size:
        joint = robot.joint_names[int(bad[0])]
        return _polyline(pts, limits, f"the spline through the points leaves the limits of {joint}")
    certified = ""
    if checker is not None:
        check = checker.check_spline(spline)
        if not check.clear:
            return _polyline(pts, limits, f"the spline through the points is {check.reason}")
        certified = f", certified clear (min distance {check.min_distance:.4g} m)"
    try:
        traj = _toppra(knots, pts, limits)
    except Exception as exc:  # TOPP-RA's failures are of several kinds
        return _polyline(pts, limits, f"TOPP-RA failed ({exc})")
    grid = np.asarray(traj._ss, dtype=float)
    idx = np.clip(np.searchsorted(grid, knots - _KNOT_TOLERANCE), 0, len(grid) - 1)
    if not np.allclose(grid[idx], knots, rtol=0.0, atol=_KNOT_TOLERANCE):
        return _polyline(pts, limits, "TOPP-RA's grid does not hold every point")
    ts = np.asarray(traj._ts, dtype=float)
    sd = np.asarray(traj._velocities, dtype=float)
    us = np.asarray(traj._us, dtype=float)
    path = traj._path
    d1 = np.asarray(path(knots, 1), dtype=float)
    d2 = np.asarray(path(knots, 2), dtype=float)
    u = us[np.minimum(idx, len(us) - 1)]
    times = ts[idx]
    velocities = d1 * sd[idx][:, None]
    accelerations = d2 * (sd[idx] ** 2)[:, None] + d1 * u[:, None]
    duration = float(traj.duration)
    dense = np.linspace(0.0, duration, max(2, int(duration * CHECK_SAMPLES) + 1))
    _, vd, ad = _toppra_sampler(traj)(dense)
    ratio_v = float(np.max(np.abs(vd) / limits.velocity))
    ratio_a = float(np.max(np.abs(ad) / limits.acceleration))
    k = max(1.0, ratio_v * (1 + LIMIT_SAFETY), math.sqrt(ratio_a * (1 + LIMIT_SAFETY)))
    stretched = ""
    if k > 1.0:
        times, velocities, accelerations = times * k, velocities / k, accelerations / (k * k)
        duration *= k
        stretched = f", time stretched by {k:.5f} to keep the limits between grid points"
    times[0], times[-1] = 0.0, duration
    velocities[0] = velocities[-1] = 0.0
    return TimedPoints(
        status=TimingStatus.OPTIMAL,
        reason=f"TOPP-RA through the {len(pts)} points on their spline{certified}{stretched}; "
        f"duration {duration:.4g} s",
        times=_ro(times),
        velocities=_ro(velocities),
        accelerations=_ro(accelerations),
        duration=duration,
        stretch=k,
    )
