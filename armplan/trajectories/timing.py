"""Time-optimal, certified-clear trajectories through a planned path.

:func:`time_path` simplifies the path (:mod:`armplan.trajectories.shortcuts`: certified chords and
shortcuts) and certifies the path's own segments that the simplification keeps (a path that is
not clear there is timed up to its last certified configuration, with status
``path_not_clear``), fits a cubic spline with zero end velocities through the kept
points over their normalized chord-length parameter (``scipy``'s ``CubicSpline``, the same
``toppra.SplineInterpolator`` builds with ``bc_type="clamped"``), certifies the spline as it
is (:meth:`~trajectories.checker.SegmentChecker.check_spline`; joint limits from its exact
extrema), and if a stretch is not clear inserts the midpoints of the certified polyline around
it and refits, a few times. TOPP-RA then gives the time-optimal parameterization under the
joint velocity and acceleration limits with zero start and end velocity. If no spline is
certified, or TOPP-RA fails, the certified polyline is timed instead, one straight segment at a
time from rest to rest (the time-optimal bang–coast–bang profile of a straight segment).

TOPP-RA enforces its constraints on a grid; between grid points an acceleration can come out
slightly above its limit. The trajectory is sampled densely and, if any joint exceeds a limit,
time is stretched uniformly by the smallest factor that brings it back (velocities scale by
``1/k``, accelerations by ``1/k²``).
"""

from __future__ import annotations

import functools
import itertools
import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from enum import StrEnum
from typing import Any

import numpy as np
import toppra
import toppra.algorithm
import toppra.constraint
from numpy.typing import ArrayLike, NDArray
from scipy.interpolate import CubicSpline

from armplan.trajectories.checker import CurveCheck, SegmentChecker, spline_extrema
from armplan.trajectories.exceptions import InvalidLimitError, InvalidPathError
from armplan.trajectories.limits import JointLimits
from armplan.trajectories.shortcuts import TOLERANCE, Shortcuts, simplify
from planners import Problem

FloatArray = NDArray[np.float64]
Sampler = Callable[[FloatArray], tuple[FloatArray, FloatArray, FloatArray]]

GRIDPOINTS = 100
"""Uniform TOPP-RA grid points over the path parameter (the spline's knots are added)."""
REFITS = 4
"""Times a spline that is not clear is refitted before the polyline is used."""
CHECK_SAMPLES = 4000.0
"""Rate of the dense limit check of the parameterized trajectory [Hz]."""
LIMIT_SAFETY = 1e-4
"""Relative room left under every limit by the uniform time stretch."""

toppra.setup_logging("WARNING")


class TimingStatus(StrEnum):
    """How a trajectory was timed."""

    OPTIMAL = "optimal"
    """TOPP-RA on the certified spline."""
    POLYLINE = "polyline"
    """No certified spline, or TOPP-RA failed: the certified polyline, rest to rest."""
    PATH_NOT_CLEAR = "path_not_clear"
    """The path itself is not certified clear: only its certified prefix is timed."""
    STILL = "still"
    """The path does not move: a single configuration."""


@dataclass(frozen=True)
class Timings:
    """Wall times of the stages [s].

    Attributes:
        check: Certifying the input path's segments the simplification keeps.
        simplify: Simplifying it.
        fit: Fitting and certifying the spline.
        parameterize: TOPP-RA and sampling.
    """

    check: float
    simplify: float
    fit: float
    parameterize: float

    @property
    def total(self) -> float:
        """All stages [s]."""
        return self.check + self.simplify + self.fit + self.parameterize


@dataclass(frozen=True)
class Trajectory:
    """A timed trajectory, sampled at a fixed rate plus its exact end point.

    Attributes:
        status: How it was timed.
        reason: One sentence on how, with the numbers behind it.
        joint_names: Joints, in configuration order.
        times: Sample times, (k,) [s], from 0 to :attr:`duration`.
        positions: (k, nq) [rad].
        velocities: (k, nv) [rad/s].
        accelerations: (k, nv) [rad/s²].
        duration: [s].
        path_length: Joint-space length of the timed curve [rad] (of its dense samples).
        peak_velocity: Largest |velocity| per joint, (nv,) [rad/s].
        peak_acceleration: Largest |acceleration| per joint, (nv,) [rad/s²].
        min_clearance: Smallest true distance the certified check of the final curve met
            [m] (``inf`` without obstacles).
        limits: The limits used.
        timings: Wall time per stage.
        waypoints: The simplified points the curve goes through, (m, nq).
        knots: Their path parameter (normalized chord length, [0, 1]), (m,).
        rate: Sampling rate [Hz].
        stretch: Uniform time stretch applied after TOPP-RA (1: none).
    """

    status: TimingStatus
    reason: str
    joint_names: tuple[str, ...]
    times: FloatArray
    positions: FloatArray
    velocities: FloatArray
    accelerations: FloatArray
    duration: float
    path_length: float
    peak_velocity: FloatArray
    peak_acceleration: FloatArray
    min_clearance: float
    limits: JointLimits
    timings: Timings
    waypoints: FloatArray
    knots: FloatArray
    rate: float
    stretch: float = 1.0
    _sampler: Sampler | None = field(default=None, repr=False, compare=False)

    def sample(self, t: ArrayLike) -> tuple[FloatArray, FloatArray, FloatArray]:
        """Positions, velocities and accelerations at times ``t`` [s] (clipped to the span).

        Returns:
            Three arrays (len(t), nq) [rad], [rad/s], [rad/s²].
        """
        ts = np.clip(np.atleast_1d(np.asarray(t, dtype=float)), 0.0, self.duration)
        if self._sampler is None:
            n = len(ts)
            return (
                np.tile(self.positions[-1], (n, 1)),
                np.zeros((n, self.velocities.shape[1])),
                np.zeros((n, self.velocities.shape[1])),
            )
        return self._sampler(ts)


def _check_path(problem: Problem, path: ArrayLike) -> FloatArray:
    """The path as (N, nq) floats inside the joint limits.

    Raises:
        InvalidPathError: Wrong shape, a non-finite value or a point outside the limits.
    """
    robot = problem.robot
    pts = np.asarray(path, dtype=float)
    if pts.ndim == 1 and pts.size == robot.nq:
        pts = pts[None, :]
    if pts.ndim != 2 or pts.shape[1] != robot.nq or len(pts) == 0:
        raise InvalidPathError(
            f"path has shape {pts.shape}; it must be (N, {robot.nq}), N ≥ 1 [rad]"
        )
    inside = np.all(np.isfinite(pts), axis=1)
    inside &= np.all((robot.lower_limits <= pts) & (pts <= robot.upper_limits), axis=1)
    for i in np.flatnonzero(~inside):  # the robot's own check names the first bad value
        try:
            robot.check_configuration(pts[i], f"path[{i}]")
        except Exception as exc:
            raise InvalidPathError(str(exc)) from exc
    return pts


def _knots(points: FloatArray) -> FloatArray:
    """Normalized cumulative chord length of ``points`` (m,), from 0 to 1."""
    steps = np.linalg.norm(np.diff(points, axis=0), axis=1)
    total = float(steps.sum())
    out: FloatArray = np.concatenate([[0.0], np.cumsum(steps) / total])
    out[-1] = 1.0
    return out


def _spline(points: FloatArray) -> tuple[CubicSpline, FloatArray]:
    """The clamped cubic spline through ``points`` over their knots."""
    knots = _knots(points)
    return CubicSpline(knots, points, bc_type="clamped"), knots


def _fit(
    checker: SegmentChecker, polyline: FloatArray
) -> tuple[CubicSpline | None, FloatArray, CurveCheck | None, str]:
    """A certified spline through ``polyline`` (midpoints inserted where needed), if any."""
    robot = checker.robot
    points = polyline
    why = ""
    for attempt in range(REFITS + 1):
        spline, knots = _spline(points)
        lo, hi = spline_extrema(spline)
        bad = np.flatnonzero((lo < robot.lower_limits) | (hi > robot.upper_limits))
        if bad.size:
            failed_at = float("nan")
            why = f"the spline leaves the limits of joint {robot.joint_names[int(bad[0])]}"
            span = int(np.argmax(np.ptp(points[:, bad[0]]) >= 0))  # refine everywhere
            spans = list(range(len(points) - 1))
        else:
            check = checker.check_spline(spline)
            if check.clear:
                return spline, points, check, f"spline certified after {attempt} refits"
            failed_at = check.parameter
            why = check.reason
            span = int(np.clip(np.searchsorted(knots, failed_at) - 1, 0, len(points) - 2))
            spans = [k for k in (span - 1, span, span + 1) if 0 <= k < len(points) - 1]
        del failed_at
        mids = {k: (points[k] + points[k + 1]) / 2 for k in spans}
        rows = []
        for k in range(len(points)):
            rows.append(points[k])
            if k in mids:
                rows.append(mids[k])
        points = np.array(rows)
    return None, polyline, None, f"no certified spline after {REFITS} refits ({why})"


@functools.lru_cache(maxsize=64)
def _constraints(velocity: bytes, acceleration: bytes) -> tuple[Any, Any]:
    """TOPP-RA's joint velocity and acceleration constraints of the limits' bytes.

    Kept per limits: the constraints depend on the limits only, and building them formats
    their descriptions (about a millisecond).
    """
    v = np.frombuffer(velocity, dtype=np.float64)
    a = np.frombuffer(acceleration, dtype=np.float64)
    return (
        toppra.constraint.JointVelocityConstraint(np.c_[-v, v]),
        toppra.constraint.JointAccelerationConstraint(np.c_[-a, a]),
    )


def _toppra(knots: FloatArray, points: FloatArray, limits: JointLimits) -> Any:
    """TOPP-RA's time-optimal trajectory along the spline, at rest at both ends.

    Raises:
        RuntimeError: TOPP-RA found no parameterization.
    """
    path = toppra.SplineInterpolator(knots, points, bc_type="clamped")
    vel, acc = _constraints(limits.velocity.tobytes(), limits.acceleration.tobytes())
    grid = np.unique(np.concatenate([np.linspace(0.0, 1.0, GRIDPOINTS), knots]))
    algo = toppra.algorithm.TOPPRA(
        [vel, acc], path, gridpoints=grid, parametrizer="ParametrizeConstAccel"
    )
    traj = algo.compute_trajectory(0.0, 0.0)
    if traj is None:
        raise RuntimeError(f"TOPP-RA found no parameterization ({algo.problem_data.return_code})")
    return traj


def _toppra_sampler(traj: Any) -> Sampler:
    """Positions, velocities and accelerations of a TOPP-RA trajectory, all in one pass.

    The same arithmetic as ``toppra.parametrizer.ParametrizeConstAccel`` (constant path
    acceleration between grid points), vectorized over the sample times.
    """
    path = traj._path
    grid_t = np.asarray(traj._ts, dtype=float)
    grid_s = np.asarray(traj._ss, dtype=float)
    grid_v = np.asarray(traj._velocities, dtype=float)
    grid_u = np.asarray(traj._us, dtype=float)
    last = len(grid_u) - 1

    def sample(ts: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
        idx = np.minimum(np.searchsorted(grid_t, ts, side="right") - 1, last)
        idx = np.maximum(idx, 0)
        dt = ts - grid_t[idx]
        u = grid_u[idx]
        sd = grid_v[idx] + dt * u
        s = grid_s[idx] + dt * grid_v[idx] + 0.5 * dt**2 * u
        d1 = np.asarray(path(s, 1), dtype=np.float64)
        q = np.asarray(path(s), dtype=np.float64)
        v = d1 * sd[:, None]
        a = np.asarray(path(s, 2), dtype=np.float64) * (sd**2)[:, None] + d1 * u[:, None]
        return q, v, a

    return sample


def _stretched(base: Sampler, k: float) -> Sampler:
    """``base`` slowed uniformly by ``k`` ≥ 1."""

    def sample(ts: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
        q, v, a = base(ts / k)
        return q, v / k, a / (k * k)

    return sample


def _polyline_sampler(points: FloatArray, limits: JointLimits) -> tuple[Sampler, float]:
    """Rest-to-rest bang–coast–bang timing of each straight segment; (sampler, duration)."""
    segs = []
    t0 = 0.0
    for a, b in itertools.pairwise(points):
        d = b - a
        moving = np.abs(d) > 0
        if not np.any(moving):
            continue
        vmax = float(np.min(limits.velocity[moving] / np.abs(d[moving])))
        amax = float(np.min(limits.acceleration[moving] / np.abs(d[moving])))
        ta = vmax / amax
        if amax * ta * ta >= 1.0:  # triangular: never reaches vmax
            ta = math.sqrt(1.0 / amax)
            vpk, tc = amax * ta, 0.0
        else:
            vpk, tc = vmax, (1.0 - amax * ta * ta) / vmax
        segs.append((t0, a, d, ta, tc, vpk, amax))
        t0 += 2 * ta + tc
    duration = t0

    def sample(ts: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
        nq = points.shape[1]
        q = np.tile(points[-1], (len(ts), 1))
        v = np.zeros((len(ts), nq))
        acc = np.zeros((len(ts), nq))
        for start, a, d, ta, tc, vpk, amax in segs:
            end = start + 2 * ta + tc
            m = (ts >= start) & (ts < end)
            if not np.any(m):
                continue
            t = ts[m] - start
            s = np.where(
                t < ta,
                0.5 * amax * t**2,
                np.where(
                    t < ta + tc,
                    0.5 * amax * ta**2 + vpk * (t - ta),
                    1.0 - 0.5 * amax * np.maximum(2 * ta + tc - t, 0.0) ** 2,
                ),
            )
            sd = np.where(t < ta, amax * t, np.where(t < ta + tc, vpk, amax * (2 * ta + tc - t)))
            sdd = np.where(t < ta, amax, np.where(t < ta + tc, 0.0, -amax))
            q[m] = a + s[:, None] * d
            v[m] = sd[:, None] * d
            acc[m] = sdd[:, None] * d
        return q, v, acc

    return sample, duration


def time_path(
    problem: Problem,
    path: ArrayLike,
    limits: JointLimits,
    *,
    rate: float = 100.0,
    seed: int = 0,
    shortcuts: Shortcuts | str = Shortcuts.GREEDY,
    tolerance: float = TOLERANCE,
) -> Trajectory:
    """Simplify, smooth, certify and time a planned path.

    Args:
        problem: The problem the path was planned for (robot, obstacles, margin, self pairs).
        path: Configurations (N, nq) [rad], e.g. a plan's ``path``.
        limits: Joint velocity and acceleration limits.
        rate: Sampling rate of the returned samples [Hz], > 0.
        seed: Seed of random shortcuts.
        shortcuts: ``greedy`` (default), ``random`` or ``none``.
        tolerance: Largest distance of a dropped point from its chord [rad].

    Returns:
        The trajectory; its ``status`` and ``reason`` say how it was timed.

    Raises:
        InvalidPathError: A path of the wrong shape, non-finite or outside the limits.
        InvalidLimitError: Limits of another size than the robot's joints, or a bad rate.
    """
    robot = problem.robot
    if limits.nv != robot.nv:
        raise InvalidLimitError(
            "limits", f"{limits.nv} joints", f"{robot.nv} values, one per joint of {robot.name}"
        )
    if not (isinstance(rate, int | float) and math.isfinite(rate) and rate > 0):
        raise InvalidLimitError("rate", rate, "a finite number > 0 [Hz]")
    pts = _check_path(problem, path)
    checker = SegmentChecker(problem)
    status, notes = TimingStatus.OPTIMAL, []
    simple = simplify(checker, pts, tolerance=tolerance, shortcuts=shortcuts, seed=seed)
    began = time.perf_counter()
    kept = simple.points
    if not all(checker.check_segment(kept[k], kept[k + 1]).clear for k in simple.raw_segments):
        raw = checker.check_polyline(pts)  # where the path itself is not clear
        last = min(int(raw.certified), len(pts) - 1)
        s = raw.certified - last
        prefix = [*pts[: last + 1]]
        if s > 0 and last + 1 < len(pts):
            prefix.append(pts[last] + s * (pts[last + 1] - pts[last]))
        pts = np.array(prefix)
        status = TimingStatus.PATH_NOT_CLEAR
        notes.append(f"the path is {raw.reason}; its certified prefix is timed")
        simple = simplify(checker, pts, tolerance=tolerance, shortcuts=shortcuts, seed=seed)
    points = np.array(simple.points)
    t_check = time.perf_counter() - began
    t_simplify = simple.seconds
    began = time.perf_counter()
    if len(points) < 2:
        return _still(
            problem, points, limits, rate, status, notes, Timings(t_check, t_simplify, 0, 0)
        )
    spline, fitted, curve, note = _fit(checker, points)
    t_fit = time.perf_counter() - began
    began = time.perf_counter()
    sampler: Sampler
    knots = _knots(fitted)
    min_clear = math.inf
    if spline is not None and curve is not None:
        try:
            traj = _toppra(knots, fitted, limits)
            duration = float(traj.duration)

            sampler = _toppra_sampler(traj)
            notes.append(f"{note}; TOPP-RA on {len(fitted)} waypoints")
            min_clear = curve.min_distance
        except Exception as exc:
            spline = None
            notes.append(f"TOPP-RA failed ({exc}); the certified polyline is timed")
    else:
        notes.append(note + "; the certified polyline is timed")
    if spline is None:
        fitted = points
        knots = _knots(fitted)
        sampler, duration = _polyline_sampler(fitted, limits)
        min_clear = checker.check_polyline(fitted).min_distance
        if status is TimingStatus.OPTIMAL:
            status = TimingStatus.POLYLINE
    # Dense check of the limits; stretch time uniformly if TOPP-RA's grid let one pass. The
    # stretched trajectory's dense samples are the same samples, scaled (v / k, a / k²).
    dense = np.linspace(0.0, duration, max(2, int(duration * CHECK_SAMPLES) + 1))
    qd, vd, ad = sampler(dense)
    ratio_v = float(np.max(np.abs(vd) / limits.velocity))
    ratio_a = float(np.max(np.abs(ad) / limits.acceleration))
    k = max(1.0, ratio_v * (1 + LIMIT_SAFETY), math.sqrt(ratio_a * (1 + LIMIT_SAFETY)))
    if k > 1.0:
        sampler = _stretched(sampler, k)
        duration *= k
        vd, ad = vd / k, ad / (k * k)
        notes.append(f"time stretched by {k:.5f} to keep the limits between grid points")
    times = np.arange(0.0, duration, 1.0 / rate)
    times = np.append(times[times < duration - 1e-12], duration)
    q, v, a = sampler(times)
    q[0], q[-1] = pts[0], points[-1]
    v[0] = v[-1] = 0.0
    t_param = time.perf_counter() - began
    return Trajectory(
        status=status,
        reason="; ".join(notes) + f"; duration {duration:.4g} s",
        joint_names=tuple(robot.joint_names),
        times=_ro(times),
        positions=_ro(q),
        velocities=_ro(v),
        accelerations=_ro(a),
        duration=float(duration),
        path_length=float(np.linalg.norm(np.diff(qd, axis=0), axis=1).sum()),
        peak_velocity=_ro(np.abs(vd).max(axis=0)),
        peak_acceleration=_ro(np.abs(ad).max(axis=0)),
        min_clearance=float(min_clear),
        limits=limits,
        timings=Timings(t_check, t_simplify, t_fit, t_param),
        waypoints=_ro(fitted),
        knots=_ro(knots),
        rate=float(rate),
        stretch=k,
        _sampler=sampler,
    )


def _ro(arr: FloatArray) -> FloatArray:
    """A read-only float copy."""
    out = np.array(arr, dtype=float)
    out.setflags(write=False)
    return out


def _still(
    problem: Problem,
    points: FloatArray,
    limits: JointLimits,
    rate: float,
    status: TimingStatus,
    notes: list[str],
    timings: Timings,
) -> Trajectory:
    """The trajectory of a path that does not move."""
    nv = problem.robot.nv
    q = points[:1]
    _, d = SegmentChecker(problem).h(q[0])
    return Trajectory(
        status=TimingStatus.STILL if status is TimingStatus.OPTIMAL else status,
        reason="; ".join([*notes, "the path does not move"]),
        joint_names=tuple(problem.robot.joint_names),
        times=_ro(np.zeros(1)),
        positions=_ro(q),
        velocities=_ro(np.zeros((1, nv))),
        accelerations=_ro(np.zeros((1, nv))),
        duration=0.0,
        path_length=0.0,
        peak_velocity=_ro(np.zeros(nv)),
        peak_acceleration=_ro(np.zeros(nv)),
        min_clearance=float(d.min()) if d.size else math.inf,
        limits=limits,
        timings=timings,
        waypoints=_ro(q),
        knots=_ro(np.zeros(1)),
        rate=float(rate),
    )
