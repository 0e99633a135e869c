"""Certified clearance of joint-space segments and curves, by conservative advancement.

A body point moves at most ``Σ_j r_j |Δq_j|`` for a joint change ``Δq`` [m], ``r_j`` a bound
on its distance from joint ``j``'s axis (1 for a prismatic joint). :class:`MotionBound` computes
these bounds once per problem from the collision geometry: for each body, its extent about its
own joint (the farthest point of its hull core plus the core's radius) plus the lengths of the
joint placements between joint ``j`` and the body's joint. A row of body ``b`` against an
obstacle moves at most ``w_b · |Δq|``; a self row ``(a, b)`` changes by at most
``(w_a + w_b) · |Δq|`` over the joints that move one body but not the other (a joint that moves
both moves them rigidly together and leaves their distance unchanged) — at most twice the
single-body bound.

Between two checked points ``u`` and ``v`` of a curve with barrier values ``h = d − margin``
and row motion bounds ``M`` from ``u`` to ``v``, every point at motion ``m`` from ``u`` has
``h ≥ max(h(u) − m, h(v) − (M − m)) ≥ (h(u) + h(v) − M) / 2``: the stretch is certified when
``h(u) + h(v) > M`` for every row. The next point to check is where the first row's bound
reaches a share of ``h(u)`` (0.9 at first, growing while steps are certified at once); a
stretch that is not certified is bisected. A check fails where ``h ≤ 0`` (inside the margin),
where ``h`` is below ``resolution`` (too close to the margin to advance by a useful step, so
that every check ends), or after ``max_evaluations``. The motion of a stretch of a curve is
bounded with each joint's largest speed ``|dq_j/ds|`` over that stretch, so a cubic curve is
certified as it is, not its chords. With whole-body protection the obstacle rows and the self
rows are advanced separately (:class:`RowGroup`): the obstacle rows, near the obstacles, on
many cheap evaluations of a scene without the self pairs; the self rows, mostly far, on few
evaluations of the whole scene.
"""

from __future__ import annotations

import math
import weakref
from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace
from importlib import import_module
from typing import Any

import coal  # noqa: F401  (loads libcoal before the extension that links it)
import numpy as np
import pinocchio  # noqa: F401  (loads libpinocchio and Boost.Python, likewise)
from numpy.typing import ArrayLike, NDArray
from scipy.interpolate import CubicSpline

from armplan.trajectories.exceptions import UnsupportedRobotError
from planners import Problem
from planners.protection import BodyProtection, ToolProtection
from robots import BodyScene, Robot

_advance: Any = import_module("armplan.trajectories._advance")
"""The compiled extension (loaded after coal and Pinocchio, whose libraries it links)."""

FloatArray = NDArray[np.float64]

SHARE = 0.9
"""Share of the barrier value ``h`` the first proposed step may use up [-]."""
GROWTH = 2.0
"""Factor on the step share after a step certified at once (down by 2 after a bisection)."""
MAX_SHARE = 8.0
"""Largest step share: a step's motion bound up to this many times ``h`` [-]."""
RESOLUTION = 1e-6
"""A point whose smallest barrier value is below this is not certified [m]."""
MAX_EVALUATIONS = 400
"""Evaluations one check may take before it gives up (not certified) [-]."""
PROBE_STEP = 0.1
"""Finest spacing of the quick probes of a shortcut, in its largest joint change [rad]."""
CACHE_SIZE = 20000
"""Configurations whose barrier values a checker keeps (exact configuration bytes) [-]."""


def _joint_kinds(robot: Robot) -> tuple[list[bool], list[float]]:
    """Per joint (1 … njoints − 1): whether it is prismatic, and its largest |q| [m] if so.

    Raises:
        UnsupportedRobotError: A joint with more than one configuration value or velocity.
    """
    model = robot.model
    prismatic: list[bool] = [False]
    reach: list[float] = [0.0]
    for j in range(1, model.njoints):
        joint = model.joints[j]
        name = str(joint.shortname())
        if joint.nq != 1 or joint.nv != 1:
            raise UnsupportedRobotError(
                f"joint {model.names[j]!r} ({name}) has nq = {joint.nq}, nv = {joint.nv}; "
                "the motion bound covers 1-dof revolute and prismatic joints only"
            )
        is_p = "Prismatic" in name or name in ("JointModelPX", "JointModelPY", "JointModelPZ")
        prismatic.append(is_p)
        q = joint.idx_q
        if is_p:
            lo, hi = float(model.lowerPositionLimit[q]), float(model.upperPositionLimit[q])
            span = max(abs(lo), abs(hi))
            reach.append(span if math.isfinite(span) else math.inf)
        else:
            reach.append(0.0)
    return prismatic, reach


def _weights(
    robot: Robot, joint: int, extent: float, kinds: tuple[list[bool], list[float]] | None = None
) -> FloatArray:
    """``r_j`` of a rigid set of points of ``extent`` [m] about ``joint``'s origin, (nv,).

    ``kinds`` is :func:`_joint_kinds` of ``robot`` if already known.
    """
    model = robot.model
    prismatic, reach = kinds if kinds is not None else _joint_kinds(robot)
    w = np.zeros(robot.nv)
    offset = extent
    k = joint
    while k > 0:
        v = model.joints[k].idx_v
        w[v] = 1.0 if prismatic[k] else offset
        offset += float(np.linalg.norm(model.jointPlacements[k].translation)) + reach[k]
        k = int(model.parents[k])
    return w


def spline_speed(spline: CubicSpline) -> FloatArray:
    """Largest ``|dq_j/du|`` of a cubic spline over each of its pieces, (m, nq)."""
    c = np.asarray(spline.c, dtype=float)  # (4, m, nq): c0 t³ + c1 t² + c2 t + c3
    length = np.diff(np.asarray(spline.x, dtype=float))[:, None]
    a, b, c1 = 3.0 * c[0], 2.0 * c[1], c[2]
    ends = np.maximum(np.abs(c1), np.abs(a * length**2 + b * length + c1))
    with np.errstate(divide="ignore", invalid="ignore"):
        vertex = np.where(a != 0.0, -b / (2.0 * a), 0.0)
    inside = (vertex > 0.0) & (vertex < length)
    at_vertex = np.abs(a * vertex**2 + b * vertex + c1)
    speed: FloatArray = np.where(inside, np.maximum(ends, at_vertex), ends)
    return speed


def spline_extrema(spline: CubicSpline) -> tuple[FloatArray, FloatArray]:
    """Smallest and largest value of each coordinate of a cubic spline, (nq,) each."""
    c = np.asarray(spline.c, dtype=float)
    x = np.asarray(spline.x, dtype=float)
    length = np.diff(x)[:, None]
    a, b, c1 = 3.0 * c[0], 2.0 * c[1], c[2]
    candidates = [np.zeros_like(c1), np.broadcast_to(length, c1.shape)]
    disc = b**2 - 4.0 * a * c1
    root = np.sqrt(np.maximum(disc, 0.0))
    with np.errstate(divide="ignore", invalid="ignore"):
        for sign in (-1.0, 1.0):
            t = np.where(a != 0.0, (-b + sign * root) / (2.0 * a), np.where(b != 0, -c1 / b, 0.0))
            t = np.where((disc >= 0.0) & np.isfinite(t), np.clip(t, 0.0, length), 0.0)
            candidates.append(t)
    values = [((c[0] * t + c[1]) * t + c[2]) * t + c[3] for t in candidates]
    stacked = np.stack(values)  # (k, m, nq)
    return stacked.min(axis=(0, 1)), stacked.max(axis=(0, 1))


@dataclass(frozen=True)
class MotionBound:
    """How far each barrier row can move per joint motion.

    Attributes:
        weights: ``w[row, j]``: bound on the change of row ``row``'s distance per unit
            ``|Δq_j|``, (n_rows, nv) [m/rad] or [m/m].
        radius: ``r_j``: largest distance of any protected point from joint ``j``'s axis,
            (nv,) [m] (1 for prismatic joints).
    """

    weights: FloatArray
    radius: FloatArray

    @classmethod
    def of(cls, problem: Problem) -> MotionBound:
        """The bound of every row of ``problem``'s protection (kept per whole-body scene).

        Raises:
            UnsupportedRobotError: A joint the bound does not cover.
        """
        protection = problem.protection
        if isinstance(protection, BodyProtection):
            known = _BOUNDS.get(protection.scene)
            if known is None:
                known = _BOUNDS[protection.scene] = cls._of(problem)
            return known
        return cls._of(problem)

    @classmethod
    def _of(cls, problem: Problem) -> MotionBound:
        robot = problem.robot
        protection = problem.protection
        if isinstance(protection, BodyProtection):
            scene = protection.scene
            wb = _body_weights(robot, scene)
            nb, nf, ns = scene.n_bodies, scene.n_obstacle_pairs, scene.n_self_pairs
            first = np.array([a for a, _ in scene.self_pairs], dtype=np.int64)
            second = np.array([b for _, b in scene.self_pairs], dtype=np.int64)
            wa, wb2 = wb[first].reshape(ns, robot.nv), wb[second].reshape(ns, robot.nv)
            self_rows = np.where((wa > 0) & (wb2 > 0), 0.0, wa + wb2)
            ne_rows = scene.n_pairs - nf - ns
            weights = np.concatenate(
                [wb[np.arange(nf) % nb], self_rows, wb[np.arange(ne_rows) % nb]]
            ).reshape(nf + ns + ne_rows, robot.nv)
        elif isinstance(protection, ToolProtection):
            frame = robot.model.frames[robot.tool_frame_id]
            extent = float(np.linalg.norm(frame.placement.translation))
            w = _weights(robot, int(frame.parentJoint), extent)
            weights = np.tile(w, (protection.n_rows, 1))
        else:  # pragma: no cover - the two protections of the project
            raise UnsupportedRobotError(f"unknown protection {type(protection).__name__}")
        radius = weights.max(axis=0) if weights.size else np.zeros(robot.nv)
        weights.setflags(write=False)
        radius.setflags(write=False)
        return cls(weights, radius)


_BOUNDS: weakref.WeakKeyDictionary[BodyScene, MotionBound] = weakref.WeakKeyDictionary()
"""The bounds of the whole-body scenes in use (a scene's bodies, obstacles and pairs are fixed)."""


def _body_weights(robot: Robot, scene: BodyScene) -> FloatArray:
    """``r_j`` of every collision body of ``robot``, (nb, nv), kept per robot.

    A body's points lie within its extent about its joint: the farthest of its core points
    (in the joint's frame) plus their swept radius, the same for every scene of the robot.
    """
    known = _BODY_WEIGHTS.get(robot)
    if known is not None:
        return known
    bodies = list(robot.collision_model.geometryObjects)
    kinds = _joint_kinds(robot)
    per_body = []
    for b, (pts, rad) in enumerate(
        zip(scene.rows.core_points, scene.rows.core_radius, strict=True)
    ):
        extent = float(np.linalg.norm(pts, axis=1).max()) + float(rad)
        per_body.append(_weights(robot, int(bodies[b].parentJoint), extent, kinds))
    weights = np.array(per_body).reshape(len(bodies), robot.nv)
    weights.setflags(write=False)
    _BODY_WEIGHTS[robot] = weights
    return weights


_BODY_WEIGHTS: weakref.WeakKeyDictionary[Robot, FloatArray] = weakref.WeakKeyDictionary()
"""The per-body bounds of the robots in use."""


@dataclass(frozen=True)
class CurveCheck:
    """The outcome of a certified check.

    Attributes:
        clear: Whether the whole segment or curve is certified clear by the margin.
        parameter: Where the check stopped, in the checked parameter (``s`` ∈ [0, 1] for a
            segment, the curve's own parameter for a curve): its end if clear.
        certified: Up to where the path is certified clear (``parameter`` if clear).
        row: Row of the failure (smallest ``h`` there), or ``None`` if clear.
        label: The row's label, ``""`` if clear.
        distance: True signed distance of that row at the failure [m] (``nan`` if clear).
        min_distance: Smallest true distance over every checked configuration [m].
        evaluations: Configurations evaluated.
        reason: One sentence on the outcome.
    """

    clear: bool
    parameter: float
    certified: float
    row: int | None
    label: str
    distance: float
    min_distance: float
    evaluations: int
    reason: str


def _probes(delta: FloatArray) -> list[float]:
    """Probe parameters of a segment of joint change ``delta``, coarse to fine.

    Midpoints of ever finer halvings, down to :data:`PROBE_STEP` of the largest joint change.
    """
    largest = float(np.abs(delta).max()) if delta.size else 0.0
    depth = max(1, math.ceil(math.log2(max(largest / PROBE_STEP, 1.0))))
    return [k / 2**level for level in range(1, depth + 1) for k in range(1, 2**level, 2)]


Evaluator = Callable[[FloatArray], tuple[FloatArray, FloatArray]]


def segment_curve(qa: FloatArray, qb: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
    """The straight segment ``qa → qb`` over ``s`` ∈ [0, 1]: coefficients, breaks and speed.

    Returns:
        ``coef`` (4, 1, nq) of ``qa + s (qb − qa)`` in the layout of a cubic piecewise
        polynomial (``c0 s³ + c1 s² + c2 s + c3``), ``breaks`` (2,) and ``speed`` (1, nq).
    """
    delta = qb - qa
    coef = np.zeros((4, 1, qa.size))
    coef[2, 0], coef[3, 0] = delta, qa
    return coef, np.array([0.0, 1.0]), np.abs(delta)[None, :]


def polyline_curve(points: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
    """The polyline through ``points`` (m, nq) over ``index + s``: coefficients, breaks, speed."""
    delta = np.diff(points, axis=0)
    coef = np.zeros((4, len(delta), points.shape[1]))
    coef[2], coef[3] = delta, points[:-1]
    return coef, np.arange(len(points), dtype=float), np.abs(delta)


@dataclass(frozen=True)
class RowGroup:
    """Rows certified together, by one compiled advancement over evaluations of only them.

    Attributes:
        rows: The group's rows among the protection's, (k,).
        weights: Their motion bounds, (k, nv).
        advancer: The compiled advancement (``trajectories._advance.Advancer``) of the rows.
        robot: The robot whose data a scene's evaluations move (``None`` for a function).
    """

    rows: NDArray[np.int64]
    weights: FloatArray
    advancer: Any
    robot: Robot | None = None

    @classmethod
    def of_scene(
        cls,
        scene: BodyScene,
        scene_rows: NDArray[np.int64],
        rows: NDArray[np.int64],
        weights: FloatArray,
        margin: float,
        share: float,
        resolution: float,
    ) -> RowGroup:
        """Rows ``scene_rows`` of a whole-body scene (``rows`` among the protection's)."""
        advancer = _advance.Advancer(
            scene, np.ascontiguousarray(scene_rows, dtype=np.int64),
            np.ascontiguousarray(weights, dtype=float), scene.robot.nq, float(margin), share,
            GROWTH, MAX_SHARE, resolution, CACHE_SIZE,
        )  # fmt: skip
        return cls(np.asarray(rows, dtype=np.int64), weights, advancer, scene.robot)

    @classmethod
    def of_function(
        cls,
        rows: NDArray[np.int64],
        weights: FloatArray,
        evaluate: Evaluator,
        share: float = SHARE,
        resolution: float = RESOLUTION,
    ) -> RowGroup:
        """Rows whose ``h`` and true distances a Python function gives at a configuration."""
        n = len(rows)

        def call(q: list[float]) -> tuple[FloatArray, FloatArray]:
            h, d = evaluate(np.array(q, dtype=float))
            return np.ascontiguousarray(h, dtype=float), np.ascontiguousarray(d, dtype=float)

        advancer = _advance.Advancer(
            call, np.arange(n, dtype=np.int64), np.ascontiguousarray(weights, dtype=float),
            int(np.shape(weights)[1]), 0.0, share, GROWTH, MAX_SHARE, resolution, CACHE_SIZE,
        )  # fmt: skip
        return cls(np.asarray(rows, dtype=np.int64), weights, advancer)

    def evaluate(self, q: FloatArray) -> tuple[FloatArray, FloatArray]:
        """``h`` and true distances of the group's rows at ``q`` [m] (kept per configuration)."""
        n = len(self.rows)
        h, d = np.empty(n), np.empty(n)
        self.advancer.evaluate(np.ascontiguousarray(q, dtype=float), h, d)
        self._moved()
        return h, d

    def advance(
        self,
        curve: tuple[FloatArray, FloatArray, FloatArray],
        seeds: Sequence[float],
        max_evaluations: int,
    ) -> tuple[Any, ...]:
        """The compiled advancement along ``curve`` (coefficients, breaks, speed)."""
        coef, breaks, speed = (np.ascontiguousarray(a, dtype=float) for a in curve)
        out = self.advancer.advance(
            coef, breaks, speed, np.asarray(seeds, dtype=float), int(max_evaluations)
        )
        self._moved()
        return tuple(out)

    def probe(
        self,
        curve: tuple[FloatArray, FloatArray, FloatArray],
        params: Sequence[float],
        clear: float,
    ) -> tuple[Any, ...]:
        """The first of ``params`` along ``curve`` whose smallest ``h`` is ≤ ``clear``."""
        coef, breaks, _ = (np.ascontiguousarray(a, dtype=float) for a in curve)
        out = self.advancer.probe(coef, breaks, np.asarray(params, dtype=float), float(clear))
        self._moved()
        return tuple(out)

    @property
    def evaluations(self) -> int:
        """Configurations this group evaluated."""
        return int(self.advancer.evaluations)

    def _moved(self) -> None:
        if self.robot is not None:  # the compiled evaluations moved the robot's data
            self.robot.data_changed()


class SegmentChecker:
    """Certified checks of joint-space segments and curves for one problem.

    Barrier values are kept per configuration (by its exact bytes), so that checks sharing
    end points, probes or waypoints evaluate each configuration once. With whole-body
    protection and self pairs, the obstacle rows and the self rows are certified separately:
    the obstacle rows by a scene of the same bodies and obstacles without the self pairs (a
    fraction of the cost of an evaluation), the self rows (mostly far, so on long steps) by the
    whole scene. Whole-body rows are advanced in compiled code (``trajectories._advance``);
    other protections' rows by the same compiled advancement over their Python barrier.

    Args:
        problem: The problem: robot, obstacles, margin and self pairs of its protection.
        share: Share of ``h`` the first proposed step may use, > 0.
        resolution: Smallest barrier value a certified point may have [m].
        max_evaluations: Evaluations after which a check stops, not certified.
    """

    def __init__(
        self,
        problem: Problem,
        *,
        share: float = SHARE,
        resolution: float = RESOLUTION,
        max_evaluations: int = MAX_EVALUATIONS,
    ) -> None:
        self.max_evaluations = max_evaluations
        self.problem = problem
        self.robot = problem.robot
        self.bound = MotionBound.of(problem)
        self.share = share
        self.resolution = resolution
        self._own_evaluations = 0
        self._cache: dict[bytes, tuple[FloatArray, FloatArray]] = {}
        self.groups = self._row_groups()

    @property
    def evaluations(self) -> int:
        """Configurations evaluated so far, by every group and by :meth:`h`."""
        return self._own_evaluations + sum(g.evaluations for g in self.groups)

    def _row_groups(self) -> tuple[RowGroup, ...]:
        """The obstacle rows and the self rows, or all rows as one group."""
        protection = self.problem.protection
        weights = self.bound.weights
        every = np.arange(weights.shape[0], dtype=np.int64)
        margin, share, res = self.problem.margin, self.share, self.resolution
        if not isinstance(protection, BodyProtection):
            return (RowGroup.of_function(every, weights, self._barrier, share, res),)
        scene = protection.scene
        whole = (RowGroup.of_scene(scene, every, every, weights, margin, share, res),)
        if not scene.n_self_pairs:
            return whole
        self_rows = every[scene.self_rows]
        others = np.setdiff1d(every, self_rows)
        if not others.size:
            return whole
        reduced = BodyProtection(self.robot, protection.world, protection.margin).scene
        if reduced.n_pairs != others.size:  # pragma: no cover - the same bodies and obstacles
            return whole
        return (
            RowGroup.of_scene(
                reduced, np.arange(others.size), others, weights[others], margin, share, res
            ),
            RowGroup.of_scene(scene, self_rows, self_rows, weights[self_rows], margin, share, res),
        )

    def _barrier(self, q: FloatArray) -> tuple[FloatArray, FloatArray]:
        """Barrier values and true distances of every row at ``q``, evaluated [m]."""
        barrier = self.problem.protection.barrier(self.robot.kinematics(q))
        return np.asarray(barrier.h, dtype=float), np.asarray(barrier.distance, dtype=float)

    def h(self, q: FloatArray) -> tuple[FloatArray, FloatArray]:
        """Barrier values ``d − margin`` and true distances of every row at ``q`` [m]."""
        key = np.ascontiguousarray(q, dtype=np.float64).tobytes()
        hit = self._cache.get(key)
        if hit is not None:
            return hit
        self._own_evaluations += 1
        out = self._barrier(q)
        if len(self._cache) >= CACHE_SIZE:
            self._cache.clear()
        self._cache[key] = out
        return out

    def clear_at(self, q: ArrayLike) -> bool:
        """Whether ``q`` is inside the joint limits with every barrier value ≥ the resolution.

        The configurations a certified segment may start or end at; each group is evaluated
        once (kept for the checks that meet ``q`` again), the next only if the first passes.
        """
        x = np.asarray(q, dtype=float)
        robot = self.robot
        if not (np.all(np.isfinite(x)) and np.all(robot.lower_limits <= x)):
            return False
        if not np.all(x <= robot.upper_limits):
            return False
        for group in self.groups:
            h, _ = group.evaluate(x)
            if h.size and not float(h.min()) >= self.resolution:
                return False
        return True

    def probe_segment(self, qa: ArrayLike, qb: ArrayLike, clearance: float = 0.0) -> bool:
        """Whether the probes of ``qa → qb`` all have ``h > clearance`` [m] (no certification).

        The probes are those of :meth:`check_segment` with ``probe=True`` (the first row
        group, coarse to fine down to :data:`PROBE_STEP`), which then finds them evaluated.
        """
        a = np.asarray(qa, dtype=float)
        b = np.asarray(qb, dtype=float)
        clear = self.groups[0].probe(segment_curve(a, b), _probes(b - a), clearance)[0]
        return bool(clear)

    def check_segment(
        self,
        qa: ArrayLike,
        qb: ArrayLike,
        *,
        probe: bool = False,
        max_evaluations: int | None = None,
    ) -> CurveCheck:
        """Whether the straight segment ``qa → qb`` is clear by the margin.

        Args:
            qa: Start configuration, (nq,).
            qb: End configuration, (nq,).
            probe: Look for ``h ≤ 0`` of the first row group first, coarse to fine down to
                :data:`PROBE_STEP` of the largest joint change (fast refusal of shortcuts);
                the probes then serve the certification.
            max_evaluations: Evaluations after which this check stops, not certified
                (default: the checker's).
        """
        a = np.asarray(qa, dtype=float)
        b = np.asarray(qb, dtype=float)
        curve = segment_curve(a, b)
        seeds: list[float] = []
        before = self.evaluations
        if probe:
            group = self.groups[0]
            seeds = _probes(b - a)
            clear, s, _, row, d, min_d, _, _ = group.probe(curve, seeds, 0.0)
            if not clear:
                return self._fail(s, 0.0, int(group.rows[row]), d, min_d, self.evaluations - before)
        check = self.check_curve(curve, seeds=seeds, max_evaluations=max_evaluations)
        return replace(check, evaluations=self.evaluations - before)

    def check_polyline(self, points: ArrayLike) -> CurveCheck:
        """Whether the polyline through ``points`` (m, nq) is clear; parameter = index + s."""
        pts = np.atleast_2d(np.asarray(points, dtype=float))
        if len(pts) == 1:
            pts = np.vstack([pts, pts])
            coef, _, speed = polyline_curve(pts)
            return self.check_curve((coef, np.array([0.0, 0.0]), speed))
        return self.check_curve(polyline_curve(pts))

    def check_spline(self, spline: CubicSpline) -> CurveCheck:
        """Whether a cubic spline (scipy's, over its own knots) is clear, as it is."""
        coef = np.asarray(spline.c, dtype=float)  # (4, m, nq): c0 t³ + c1 t² + c2 t + c3
        return self.check_curve((coef, np.asarray(spline.x, dtype=float), spline_speed(spline)))

    def check_curve(
        self,
        curve: tuple[FloatArray, FloatArray, FloatArray],
        *,
        seeds: Sequence[float] = (),
        max_evaluations: int | None = None,
    ) -> CurveCheck:
        """Conservative advancement along a curve, each row group on its own.

        The curve is clear if every group certifies all of it; otherwise the outcome is the
        failure nearest the start, certified up to the smallest certified parameter.

        Each joint's path length from the curve's start is bounded with ``speed``. A stretch
        ``[u, v]`` whose rows' motion bounds are ``M`` is certified clear when
        ``h(u) + h(v) > M`` for every row; steps are proposed where the motion bound reaches a
        share of ``h(u)`` (the share grows after a step certified at once, see :data:`GROWTH`);
        a stretch that is not certified is bisected.

        Args:
            curve: Piecewise cubic ``coef`` (4, m, nq) (``c0 t³ + c1 t² + c2 t + c3`` over each
                piece, ``t`` from the piece's start), ``breaks`` (m + 1,) increasing, and
                ``speed`` (m, nv): a bound on ``|dq_j/du|`` over each piece.
            seeds: Parameter values the first group evaluates on the way (e.g. probes).
            max_evaluations: Evaluations after which a group's check stops, not certified
                (default: the checker's).
        """
        cap = self.max_evaluations if max_evaluations is None else max_evaluations
        before = self.evaluations
        checks = []
        for g, group in enumerate(self.groups):
            clear, u, certified, row, d, min_d, evals, capped = group.advance(
                curve, seeds if g == 0 else (), cap
            )
            if clear:
                checks.append(
                    CurveCheck(True, u, certified, None, "", math.nan, min_d, evals, "clear")
                )
                continue
            check = self._fail(u, certified, int(group.rows[row]), d, min_d, evals, capped=capped)
            checks.append(check)
            break  # the rest of the curve is not certified anyway
        evals = self.evaluations - before
        min_d = min(c.min_distance for c in checks)
        failed = [c for c in checks if not c.clear]
        if not failed:
            return replace(
                checks[0], min_distance=min_d, evaluations=evals,
                reason=f"certified clear in {evals} evaluations; smallest distance {min_d:.4g} m",
            )  # fmt: skip
        first = min(failed, key=lambda c: c.parameter)
        certified = min(c.certified for c in checks)
        return replace(first, certified=certified, min_distance=min_d, evaluations=evals)

    def _fail(
        self,
        u: float,
        certified: float,
        row: int,
        distance: float,
        min_d: float,
        evals: int,
        *,
        capped: bool = False,
    ) -> CurveCheck:
        label = self.problem.protection.label(row)
        margin = self.problem.margin
        if distance - margin <= 0.0:
            why = "inside the margin"
        elif capped:
            why = "not certified within the evaluation limit"
        else:
            why = "within the resolution of the margin"
        return CurveCheck(
            False, u, certified, row, label, distance, min(min_d, distance), evals,
            f"not clear at parameter {u:.6g}: {label} at d = {distance:.6g} m, {why} "
            f"(margin {margin:g} m)",
        )  # fmt: skip
