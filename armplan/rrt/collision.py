"""Collision checks built for sampling: a problem's whole-body rows, in compiled code.

:class:`CollisionChecker` holds a compiled scene (``rrt._sampling.Scene``,
``include/armplan/sampling.hpp``) over the same Pinocchio model, coal shapes, self pairs,
enclosures and margin as the problem's :class:`planners.protection.BodyProtection`, with its own
Pinocchio data (the robot's is left alone). It answers:

- :meth:`~CollisionChecker.valid`: whether a configuration is inside the joint limits with every
  row's distance above ``margin + resolution``; it stops at the first contact, and a row whose
  bounding volumes (a sphere per body against the obstacle's box, the balls that hold the body,
  then the separating axes of the two boxes) clear the threshold costs no coal query;
- :meth:`~CollisionChecker.motion`: whether the straight motion between two configurations is
  certified clear: state checks at the midpoints of ever finer halvings first
  (:data:`PROBE_STEP`), then each row on its own, evaluated at the middle of what is left of it
  and certified as far on either side as its distance there exceeds the most it can change (the
  smaller of :class:`trajectories.checker.MotionBound`'s bound, the trajectories' checks' own, and
  the travel of the body about each joint's axis at that configuration), coal queried only for
  the rows the bounds cannot clear;
- :meth:`~CollisionChecker.nearest`: the smallest signed distance and its row, by branch and
  bound over the same bounds (the same value as :meth:`robots.BodyScene.distances`' minimum).

The scene's unchecked rows (:attr:`robots.BodyScene.unchecked_rows`, the allowed collisions of
the robot's :attr:`robots.Robot.collision_rules`) are left out of every check: never a contact,
never the nearest, and :meth:`~CollisionChecker.distances` reads them as
:data:`robots.UNCHECKED_DISTANCE`, as the scene does.

The compiled RRT-Connect of :mod:`rrt.search` calls the same checks with no Python in between.
"""

from __future__ import annotations

import weakref
from dataclasses import dataclass
from importlib import import_module
from typing import Any, Final

import coal  # noqa: F401  (loads libcoal before the extension that links it)
import numpy as np
import pinocchio  # noqa: F401  (loads libpinocchio and Boost.Python, likewise)
from numpy.typing import ArrayLike, NDArray

from armplan.rrt.exceptions import UnsupportedProtectionError
from armplan.trajectories.checker import RESOLUTION, MotionBound
from planners import Problem
from planners.protection import BodyProtection
from robots import BodyScene

_sampling: Any = import_module("armplan.rrt._sampling")
"""The compiled extension (loaded after coal and Pinocchio, whose libraries it links)."""

FloatArray = NDArray[np.float64]

MOTION_EVALUATIONS: Final = 2000
"""Configurations one motion check may evaluate before it gives up, not certified [-]."""
PROBE_STEP: Final = 0.25
"""Finest spacing of a motion's probes, in its largest joint change [rad]: whole state checks
at the midpoints of ever finer halvings, before the rows are certified (a long motion through
an obstacle is refused at the cost of a few state checks)."""


@dataclass(frozen=True)
class MotionCheck:
    """How a certified motion check ended.

    Attributes:
        clear: Whether the whole motion is certified clear by the margin.
        capped: Whether it gave up after :data:`MOTION_EVALUATIONS` (not certified).
        parameter: Where it stopped, ``s`` ∈ [0, 1] (1 when clear).
        row: The row found within ``margin + resolution`` (``None`` if clear or capped).
        distance: That row's distance there [m] (NaN if none).
        evaluations: Configurations evaluated.
    """

    clear: bool
    capped: bool
    parameter: float
    row: int | None
    distance: float
    evaluations: int


@dataclass(frozen=True)
class PathCheck:
    """The certified checks of a polyline's motions.

    Attributes:
        failed: The index of the first point of the first motion not certified (``None`` when
            every motion is).
        motion: That motion's check (the last motion's when all are certified).
    """

    failed: int | None
    motion: MotionCheck

    @property
    def clear(self) -> bool:
        """Whether every motion is certified clear."""
        return self.failed is None


@dataclass(frozen=True)
class Nearest:
    """The nearest row at a configuration.

    Attributes:
        distance: Its signed distance [m] (``inf`` without rows).
        row: Its row (``None`` without rows).
    """

    distance: float
    row: int | None


@dataclass(frozen=True)
class PathValues:
    """What a plan reports at each point of a path.

    Attributes:
        tool: The tool frame's position at each point, (n, 3) [m].
        clearance: Smallest signed distance of each point, (n,) [m].
        rows: The row of that distance, (n,) (−1 without rows).
        repulsive: ``Σ ½ (1/h − 1/η)²`` over the rows with ``h = d − margin`` below their
            influence ``η`` (NaN where a row has ``h ≤ 0``), (n,).
    """

    tool: FloatArray
    clearance: FloatArray
    rows: NDArray[np.int64]
    repulsive: FloatArray


@dataclass(frozen=True)
class Counters:
    """What a checker checked since it was built or reset.

    Attributes:
        states: State checks.
        motions: Motion checks.
        evaluations: Configurations the motion checks evaluated.
        narrow: coal queries (the rows the bounds did not clear).
        capped: Motion checks that gave up after :data:`MOTION_EVALUATIONS` (not certified).
    """

    states: int
    motions: int
    evaluations: int
    narrow: int
    capped: int


def _f64(values: ArrayLike) -> FloatArray:
    return np.ascontiguousarray(values, dtype=np.float64)


class CollisionChecker:
    """The compiled state, motion and distance checks of a problem with whole-body protection.

    Args:
        problem: The problem: robot, whole-body scene, self pairs and margin.
        resolution: A configuration is valid when every row's distance exceeds
            ``margin + resolution`` [m].
        max_evaluations: Configurations one motion check may evaluate.
        probe_step: Finest spacing of a motion's probes, in its largest joint change [rad].

    Raises:
        UnsupportedProtectionError: The problem does not protect the whole body.
        trajectories.UnsupportedRobotError: A joint with more than one configuration value.
    """

    def __init__(
        self,
        problem: Problem,
        *,
        resolution: float = RESOLUTION,
        max_evaluations: int = MOTION_EVALUATIONS,
        probe_step: float = PROBE_STEP,
    ) -> None:
        protection = problem.protection
        if not isinstance(protection, BodyProtection):
            raise UnsupportedProtectionError(problem.protect.value)
        scene: BodyScene = protection.scene
        bound = MotionBound.of(problem)
        rows = scene.rows
        self.scene = scene
        self.robot = problem.robot
        self.margin = float(problem.margin)
        self.resolution = float(resolution)
        self._influence = _f64(protection.influence)
        self._compiled: Any = _sampling.Scene(
            self.robot.model, scene.geometry_model, scene.n_bodies,
            [_f64(p) for p in rows.core_points], _f64(rows.core_radius),
            _f64(rows.enclosure_center), _f64(rows.enclosure_radius),
            np.ascontiguousarray(np.array(scene.self_pairs, dtype=np.int64).reshape(-1, 2)),
            _f64(bound.weights), self.margin, self.resolution, int(max_evaluations),
            float(probe_step), np.ascontiguousarray(rows.unchecked, dtype=np.int64),
            float(scene.unchecked_distance),
        )  # fmt: skip

    @classmethod
    def of(cls, problem: Problem) -> CollisionChecker:
        """The checker of ``problem``'s barrier rows, built once per rows.

        Problems that share their rows (e.g. :meth:`planners.Problem.with_start`) share it.

        Raises:
            UnsupportedProtectionError: The problem does not protect the whole body.
        """
        protection = problem.protection
        key = id(protection)
        checker = _CHECKERS.get(key)
        if checker is None:
            checker = _CHECKERS[key] = cls(problem)
            weakref.finalize(protection, _CHECKERS.pop, key, None)
        return checker

    @property
    def compiled(self) -> Any:
        """The compiled scene (``rrt._sampling.Scene``), for the compiled search."""
        return self._compiled

    @property
    def n_rows(self) -> int:
        """Rows: the problem's protection's, in its order."""
        return int(self._compiled.n_rows)

    @property
    def counters(self) -> Counters:
        """What was checked since the checker was built or last reset."""
        return Counters(*(int(v) for v in self._compiled.counters))

    def reset_counters(self) -> None:
        """Start the counters again from zero."""
        self._compiled.reset_counters()

    def valid(self, q: ArrayLike) -> bool:
        """Whether ``q`` is inside the joint limits with every row above the margin."""
        return bool(self._compiled.valid(_f64(q)))

    def clear_at(self, q: ArrayLike) -> bool:
        """The same as :meth:`valid` (the certified checker's name for it)."""
        return self.valid(q)

    def motion(self, qa: ArrayLike, qb: ArrayLike) -> MotionCheck:
        """The certified check of the straight motion ``qa → qb``."""
        clear, capped, s, row, d, evals = self._compiled.motion(_f64(qa), _f64(qb))
        return MotionCheck(
            bool(clear), bool(capped), float(s), None if row < 0 else int(row), float(d),
            int(evals),
        )  # fmt: skip

    def path(self, points: ArrayLike) -> PathCheck:
        """The certified checks of the straight motions between consecutive ``points``.

        Args:
            points: Configurations, (n, nq); the motions are checked in order, up to the first
                that is not certified.
        """
        pts = np.ascontiguousarray(np.atleast_2d(points), dtype=np.float64)
        failed, clear, capped, s, row, d, evals = self._compiled.path(pts)
        motion = MotionCheck(
            bool(clear), bool(capped), float(s), None if row < 0 else int(row), float(d),
            int(evals),
        )  # fmt: skip
        return PathCheck(None if failed < 0 else int(failed), motion)

    def nearest(self, q: ArrayLike) -> Nearest:
        """The smallest signed distance at ``q`` and its row."""
        d, row = self._compiled.nearest(_f64(q))
        return Nearest(float(d), None if row < 0 else int(row))

    def distances(self, q: ArrayLike) -> FloatArray:
        """Every row's signed distance at ``q`` [m], computed one by one."""
        out = np.empty(self.n_rows)
        self._compiled.distances(_f64(q), out)
        return out

    def h(self, q: ArrayLike) -> tuple[FloatArray, FloatArray]:
        """Barrier values ``d − margin`` and distances of every row at ``q`` [m]."""
        d = self.distances(q)
        return d - self.margin, d

    def time_states(self, points: ArrayLike) -> tuple[FloatArray, NDArray[np.bool_]]:
        """Each state check of ``points`` (n, nq) timed on its own, in compiled code.

        Returns:
            Seconds per check, (n,) [s], and its answers, (n,).
        """
        pts = np.ascontiguousarray(np.atleast_2d(points), dtype=np.float64)
        seconds, valid = np.empty(len(pts)), np.empty(len(pts), dtype=np.int64)
        self._compiled.time_states(pts, seconds, valid)
        return seconds, valid.astype(bool)

    def time_motions(
        self, starts: ArrayLike, ends: ArrayLike
    ) -> tuple[FloatArray, NDArray[np.bool_]]:
        """Each motion check ``starts[i] → ends[i]`` timed on its own, in compiled code.

        Returns:
            Seconds per check, (n,) [s], and whether each is certified clear, (n,).
        """
        a = np.ascontiguousarray(np.atleast_2d(starts), dtype=np.float64)
        b = np.ascontiguousarray(np.atleast_2d(ends), dtype=np.float64)
        seconds, clear = np.empty(len(a)), np.empty(len(a), dtype=np.int64)
        self._compiled.time_motions(a, b, seconds, clear)
        return seconds, clear.astype(bool)

    def label(self, row: int) -> str:
        """How reasons name a row (``body / obstacle`` or ``body / body``)."""
        return self.scene.pair_name(row)

    def evaluate_path(self, points: ArrayLike, frame: int) -> PathValues:
        """Tool positions, clearances and repulsive sums along ``points`` (n, nq).

        Args:
            points: Configurations, (n, nq).
            frame: The frame whose position is the tool's (a frame id of the robot's model).
        """
        pts = np.ascontiguousarray(np.atleast_2d(points), dtype=np.float64)
        n = len(pts)
        tool, clearance = np.empty((n, 3)), np.empty(n)
        rows, repulsive = np.empty(n, dtype=np.int64), np.empty(n)
        self._compiled.evaluate_path(
            pts, int(frame), self._influence, tool, clearance, rows, repulsive
        )
        return PathValues(tool, clearance, rows, repulsive)


_CHECKERS: dict[int, CollisionChecker] = {}
"""The checkers of the barrier rows in use, by the rows' id (dropped with the rows: a checker
holds their scene, not the rows)."""
