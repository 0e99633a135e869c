"""Simplification of a planned path that never produces an uncertified segment.

Over a path whose own segments are taken as clear (:attr:`Simplified.raw_segments` says which
of them the result keeps, for the caller to certify):

- ``greedy`` (default): from each kept point, the farthest later point whose straight segment
  passes quick probes (a few evaluations, no certification) is certified, within a capped
  number of evaluations; where no shortcut is found, the farthest chord that passes within
  ``tolerance`` of the points it replaces is taken if certified (otherwise a nearer one);
- ``none``: only those chords, from the start;
- ``random``: those chords, then random pairs of kept points (a seeded
  ``np.random.default_rng``) joined where the segment is certified.

Every segment of the result is either a segment of the input or a certified chord: a shortcut
that would cut through an obstacle is refused, and the detour stays.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from enum import StrEnum

import numpy as np
from numpy.typing import ArrayLike, NDArray

from armplan.trajectories.checker import SegmentChecker

FloatArray = NDArray[np.float64]

TOLERANCE = 1e-3
"""Largest joint-space distance of a dropped point from its replacement chord [rad]."""
ATTEMPTS = 8
"""Probe checks of one bisection for the farthest greedy shortcut [-]."""
CERTIFICATIONS = 3
"""Certifications tried per anchor of the greedy shortcuts at most [-]."""
PROBE_CLEARANCE = 0.004
"""Smallest barrier value at every probe of a greedy shortcut worth certifying [m]."""
SHORTCUT_EVALUATIONS = 100
"""Evaluations a shortcut's certification may take before it is refused [-]."""


class Shortcuts(StrEnum):
    """How shortcuts are chosen."""

    GREEDY = "greedy"
    """From the start, the farthest later point a certified segment reaches."""
    RANDOM = "random"
    """Random pairs of points, seeded."""
    NONE = "none"
    """Redundant points only."""


@dataclass(frozen=True)
class Simplified:
    """A simplified path.

    Attributes:
        points: Kept configurations, (m, nq); the input's first and last among them.
        indices: Index in the input path of every kept point, (m,).
        raw_segments: Segments ``k → k + 1`` of the result that are the input's own segments
            (between neighbouring distinct input points): certified only if the input is;
            every other segment is a certified chord or shortcut.
        evaluations: Configurations the certified checks evaluated.
        seconds: Wall time [s].
    """

    points: FloatArray
    indices: tuple[int, ...]
    raw_segments: tuple[int, ...]
    evaluations: int
    seconds: float


def _chord_error(points: FloatArray, i: int, j: int) -> float:
    """Largest distance of ``points[i+1 : j]`` from the chord ``points[i] → points[j]`` [rad]."""
    if j - i < 2:
        return 0.0
    a, b = points[i], points[j]
    d = b - a
    inner = points[i + 1 : j] - a
    length2 = float(d @ d)
    s = np.clip(inner @ d / length2, 0.0, 1.0) if length2 > 0 else np.zeros(len(inner))
    return float(np.linalg.norm(inner - s[:, None] * d, axis=1).max())


def _farthest_within(points: FloatArray, i: int, tolerance: float) -> int:
    """The last ``j`` such that every chord ``i → i+1 … j`` passes within ``tolerance``.

    The chords are tested in growing blocks at once (8, 16, …), stopping at the first that
    does not pass: the same ``j`` as extending one point at a time.
    """
    n = len(points)
    a = points[i]
    j, block = i + 1, 8
    while j + 1 < n:
        ends = np.arange(j + 1, min(n, j + 1 + block))
        d = points[ends] - a  # (B, nq)
        inner = points[i + 1 : int(ends[-1])] - a  # (K, nq): every point before the last end
        length2 = np.einsum("bj,bj->b", d, d)
        with np.errstate(divide="ignore", invalid="ignore"):
            s = np.where(length2 > 0, (inner @ d.T) / length2, 0.0).clip(0.0, 1.0)  # (K, B)
        resid = inner[:, None, :] - s[:, :, None] * d[None, :, :]
        dist = np.sqrt(np.einsum("kbj,kbj->kb", resid, resid))
        inside = np.arange(i + 1, i + 1 + len(inner))[:, None] < ends[None, :]
        errors = np.where(inside, dist, 0.0).max(axis=0) if len(inner) else np.zeros(len(ends))
        bad = np.flatnonzero(errors > tolerance)
        if bad.size:
            return int(ends[bad[0]]) - 1
        j, block = int(ends[-1]), block * 2
    return j


def _farthest_certified(
    checker: SegmentChecker, points: FloatArray, i: int, j: int, tolerance: float
) -> int:
    """The farthest ``k`` ≤ ``j`` whose chord ``i → k`` is within ``tolerance`` and certified.

    Halves ``k`` towards ``i`` until the chord is certified; ``i + 1`` (the path's own
    segment) if none is.
    """
    while j > i + 1 and (
        _chord_error(points, i, j) > tolerance
        or not checker.check_segment(points[i], points[j]).clear
    ):
        j = max(i + 1, (i + j) // 2)
    return j


def drop_redundant(
    checker: SegmentChecker, points: FloatArray, tolerance: float = TOLERANCE
) -> list[int]:
    """Indices of the points kept after dropping those within ``tolerance`` of a clear chord."""
    n = len(points)
    kept = [0]
    i = 0
    while i < n - 1:
        i = _farthest_certified(
            checker, points, i, _farthest_within(points, i, tolerance), tolerance
        )
        kept.append(i)
    return kept


def _farthest_probed(checker: SegmentChecker, points: FloatArray, i: int, lo: int, hi: int) -> int:
    """The farthest index in ``(lo, hi)`` whose segment from ``i`` passes the probes.

    A bisection of :data:`ATTEMPTS` probe checks at most, the farthest candidate first;
    ``lo`` if none passes.
    """
    candidate = hi - 1
    for _ in range(ATTEMPTS):
        if candidate <= lo:
            break
        if checker.probe_segment(points[i], points[candidate], PROBE_CLEARANCE):
            lo = candidate
        else:
            hi = candidate
        candidate = (lo + hi) // 2
    return lo


def shortcut_greedy(
    checker: SegmentChecker, points: FloatArray, tolerance: float = TOLERANCE
) -> list[int]:
    """From each kept point, the farthest later point a certified segment reaches.

    The farthest candidate whose probes are clear is found by bisection over every later
    point (probes only, see :meth:`~trajectories.checker.SegmentChecker.probe_segment`),
    then certified with at most :data:`SHORTCUT_EVALUATIONS` evaluations per row group; if
    that is refused, the search goes on below it, :data:`CERTIFICATIONS` certifications per
    anchor at most. Where no shortcut is found, the farthest chord within ``tolerance`` of the
    points it replaces is taken if certified (else a nearer one, else the path's own
    segment). A refused shortcut is only a lost simplification; a taken one is certified.
    """
    n = len(points)
    out = [0]
    k = 0
    while k < n - 1:
        reached, hi = k + 1, n
        for _ in range(CERTIFICATIONS):
            candidate = _farthest_probed(checker, points, k, reached, hi)
            if candidate <= reached:
                break
            check = checker.check_segment(
                points[k], points[candidate], probe=True, max_evaluations=SHORTCUT_EVALUATIONS
            )
            if check.clear:
                reached = candidate
                break
            hi = candidate
        if reached == k + 1:
            far = _farthest_within(points, k, tolerance)
            reached = _farthest_certified(checker, points, k, far, tolerance)
        out.append(reached)
        k = reached
    return out


def shortcut_random(
    checker: SegmentChecker, points: FloatArray, kept: list[int], attempts: int, seed: int
) -> list[int]:
    """Random certified shortcuts between kept points (``np.random.default_rng(seed)``)."""
    rng = np.random.default_rng(seed)
    out = list(kept)
    for _ in range(attempts):
        if len(out) < 3:
            break
        a, b = sorted(int(v) for v in rng.choice(len(out), size=2, replace=False))
        if b - a < 2:
            continue
        if checker.check_segment(points[out[a]], points[out[b]], probe=True).clear:
            out = out[: a + 1] + out[b:]
    return out


def simplify(
    checker: SegmentChecker,
    path: ArrayLike,
    *,
    tolerance: float = TOLERANCE,
    shortcuts: Shortcuts | str = Shortcuts.GREEDY,
    attempts: int = 100,
    seed: int = 0,
) -> Simplified:
    """Drop redundant points, then shortcut, keeping every segment certified.

    Args:
        checker: The problem's certified checker.
        path: Configurations (N, nq) whose own segments are taken as clear: the result's
            :attr:`Simplified.raw_segments` are those it keeps, for the caller to certify.
        tolerance: Largest distance of a dropped point from its chord [rad].
        shortcuts: ``greedy``, ``random`` or ``none``.
        attempts: Random pairs tried (``random`` only).
        seed: Seed of the random pairs.
    """
    began = time.perf_counter()
    start_evals = checker.evaluations
    pts = np.atleast_2d(np.asarray(path, dtype=float))
    moves = np.flatnonzero(np.any(pts[1:] != pts[:-1], axis=1)) + 1
    distinct = [0, *(int(i) for i in moves)]
    if len(distinct) > 1 and distinct[-1] != len(pts) - 1:
        distinct[-1] = len(pts) - 1
    base = pts[distinct]
    mode = Shortcuts(shortcuts)
    if len(base) < 2:
        kept = [0]
    elif mode is Shortcuts.GREEDY:
        kept = shortcut_greedy(checker, base, tolerance)
    else:
        kept = drop_redundant(checker, base, tolerance)
        if mode is Shortcuts.RANDOM:
            kept = shortcut_random(checker, base, kept, attempts, seed)
    out = base[kept].copy()
    out.setflags(write=False)
    return Simplified(
        out,
        tuple(distinct[k] for k in kept),
        tuple(k for k in range(len(kept) - 1) if kept[k + 1] - kept[k] == 1),
        checker.evaluations - start_evals,
        time.perf_counter() - began,
    )
