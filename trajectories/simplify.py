"""Simplification of a planned path that never produces an uncertified segment.

Two passes over a path whose own segments are certified clear:

1. redundant points: from each kept point, the farthest later point whose chord passes within
   ``tolerance`` of every point in between is a candidate; its chord is kept only if
   :class:`trajectories.checker.SegmentChecker` certifies it (otherwise a nearer one);
2. shortcuts: greedy from the start (the farthest later point reachable by a certified-clear
   straight segment), or random pairs drawn with a seeded ``np.random.default_rng``.

Greedy shortcuts look for the farthest candidate by probes (a few evaluations, no
certification) and certify only the one they take, within a capped number of evaluations; the
chords of pass 1 are then certified only where no shortcut replaces them.

Every segment of the result is either a segment of the input or a certified chord: a shortcut
that would cut through an obstacle is refused, and the detour stays.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from enum import StrEnum

import numpy as np
from numpy.typing import ArrayLike, NDArray

from trajectories.checker import SegmentChecker

FloatArray = NDArray[np.float64]

TOLERANCE = 1e-3
"""Largest joint-space distance of a dropped point from its replacement chord [rad]."""
ATTEMPTS = 8
"""Probe checks of one bisection for the farthest greedy shortcut [-]."""
CERTIFICATIONS = 3
"""Certifications tried per anchor of the greedy shortcuts at most [-]."""
PROBE_CLEARANCE = 0.004
"""Smallest barrier value at every probe of a greedy shortcut worth certifying [m]."""
"""Certifications tried per anchor of the greedy shortcuts at most [-]."""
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
        evaluations: Configurations the certified checks evaluated.
        seconds: Wall time [s].
    """

    points: FloatArray
    indices: tuple[int, ...]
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


def drop_redundant(
    checker: SegmentChecker,
    points: FloatArray,
    tolerance: float = TOLERANCE,
    *,
    certify: bool = True,
) -> list[int]:
    """Indices of the points kept after dropping those within ``tolerance`` of a clear chord.

    With ``certify=False`` the chords are only within ``tolerance``, not yet certified (the
    greedy shortcuts certify the few they keep).
    """
    n = len(points)
    kept = [0]
    i = 0
    while i < n - 1:
        j = i + 1
        while j + 1 < n and _chord_error(points, i, j + 1) <= tolerance:
            j += 1
        while j > i + 1 and (
            _chord_error(points, i, j) > tolerance
            or (certify and not checker.check_segment(points[i], points[j]).clear)
        ):
            j = max(i + 1, (i + j) // 2)
        kept.append(j)
        i = j
    return kept


def _farthest_probed(
    checker: SegmentChecker, points: FloatArray, kept: list[int], k: int, lo: int, hi: int
) -> int:
    """The farthest index in ``(lo, hi)`` whose segment from ``kept[k]`` passes the probes.

    A bisection of :data:`ATTEMPTS` probe checks at most, the farthest candidate first;
    ``lo`` if none passes.
    """
    candidate = hi - 1
    for _ in range(ATTEMPTS):
        if candidate <= lo:
            break
        if checker.probe_segment(points[kept[k]], points[kept[candidate]], PROBE_CLEARANCE):
            lo = candidate
        else:
            hi = candidate
        candidate = (lo + hi) // 2
    return lo


def shortcut_greedy(
    checker: SegmentChecker,
    points: FloatArray,
    kept: list[int],
    *,
    tolerance: float | None = None,
) -> list[int]:
    """From each kept point, the farthest later kept point a certified segment reaches.

    ``tolerance`` given: the chords between consecutive kept points are not certified yet
    (:func:`drop_redundant` with ``certify=False``); one taken for want of a shortcut is
    certified then, and if refused, replaced by the certified chords of
    :func:`drop_redundant` over the points it spans (``points``' own segments are certified).

    The farthest candidate whose probes are clear is found by bisection (probes only, see
    :meth:`~trajectories.checker.SegmentChecker.probe_segment`), then certified with at most
    :data:`SHORTCUT_EVALUATIONS` evaluations per row group; if that is refused, the search
    goes on below it, :data:`CERTIFICATIONS` certifications per anchor at most. A refused
    shortcut is only a lost simplification; a taken one is certified.
    """
    out = [kept[0]]
    k = 0
    while k < len(kept) - 1:
        reached, hi = k + 1, len(kept)
        for _ in range(CERTIFICATIONS):
            candidate = _farthest_probed(checker, points, kept, k, reached, hi)
            if candidate <= reached:
                break
            check = checker.check_segment(
                points[kept[k]],
                points[kept[candidate]],
                probe=True,
                max_evaluations=SHORTCUT_EVALUATIONS,
            )
            if check.clear:
                reached = candidate
                break
            hi = candidate
        if tolerance is not None and reached == k + 1:
            a, b = kept[k], kept[k + 1]
            if b - a > 1 and not checker.check_segment(points[a], points[b]).clear:
                inner = drop_redundant(checker, points[a : b + 1], tolerance)
                kept = kept[: k + 1] + [a + i for i in inner[1:-1]] + kept[k + 1 :]
        out.append(kept[reached])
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
        path: Configurations (N, nq) whose own segments are certified clear.
        tolerance: Largest distance of a dropped point from its chord [rad].
        shortcuts: ``greedy``, ``random`` or ``none``.
        attempts: Random pairs tried (``random`` only).
        seed: Seed of the random pairs.
    """
    began = time.perf_counter()
    start_evals = checker.evaluations
    pts = np.atleast_2d(np.asarray(path, dtype=float))
    distinct = [0] + [i for i in range(1, len(pts)) if np.any(pts[i] != pts[i - 1])]
    if len(distinct) > 1 and distinct[-1] != len(pts) - 1:
        distinct[-1] = len(pts) - 1
    base = pts[distinct]
    mode = Shortcuts(shortcuts)
    greedy = mode is Shortcuts.GREEDY
    kept = drop_redundant(checker, base, tolerance, certify=not greedy) if len(base) > 1 else [0]
    if greedy:
        kept = shortcut_greedy(checker, base, kept, tolerance=tolerance)
    elif mode is Shortcuts.RANDOM:
        kept = shortcut_random(checker, base, kept, attempts, seed)
    out = base[kept].copy()
    out.setflags(write=False)
    return Simplified(
        out,
        tuple(distinct[k] for k in kept),
        checker.evaluations - start_evals,
        time.perf_counter() - began,
    )
