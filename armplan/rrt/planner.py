"""RRT-Connect as a planner of the service: a :class:`planners.PlanResult` for a problem.

The search runs in the box of the joint limits, to the goal configuration or to several
inverse-kinematics solutions of a position or pose goal (:func:`rrt.targets.find_targets`).

With whole-body protection (spatial arms) everything runs in compiled code
(:func:`rrt.search.connect_compiled`): a configuration is valid when
:meth:`rrt.collision.CollisionChecker.valid` says so (every obstacle, whole-body and self row
beyond ``margin + resolution``), a motion when :meth:`~rrt.collision.CollisionChecker.motion`
certifies it; the path found is shortened by certified shortcuts in the same compiled code,
and every point of the returned path gets its tool position, clearance and repulsive potential
from the same checks.

With tool protection (the planar robots) the search is OMPL's (:func:`rrt.search.connect`)
over :class:`trajectories.SegmentChecker`'s certified checks, simplified by
:func:`armplan.trajectories.simplify`, every point evaluated like a descent's.

Either way the path is sampled every :attr:`RrtParams.step` along its straight certified
segments.
"""

from __future__ import annotations

import itertools
import math
import time
from dataclasses import replace

import numpy as np
from numpy.typing import NDArray

from armplan.goals import GoalKind, GoalTolerance, Residual, residual
from armplan.rrt.collision import CollisionChecker
from armplan.rrt.params import IK_SHARE, RrtParams
from armplan.rrt.search import SearchStatus, connect, connect_compiled
from armplan.rrt.targets import ConfigurationCheck, TargetStatus, find_targets
from armplan.trajectories import SegmentChecker, simplify
from planners import CancelFlag, PlanResult, Problem, Status
from planners.descent import evaluate_path
from planners.protection import BodyProtection
from robots.distance_text import apart_text

FloatArray = NDArray[np.float64]

_TARGET_STATUS = {
    TargetStatus.UNREACHABLE: Status.UNREACHABLE,
    TargetStatus.TIMED_OUT: Status.TIMED_OUT,
    TargetStatus.CANCELLED: Status.CANCELLED,
}
_SEARCH_STATUS = {
    SearchStatus.TIMED_OUT: Status.TIMED_OUT,
    SearchStatus.CANCELLED: Status.CANCELLED,
    SearchStatus.INVALID_START: Status.COLLISION,
    SearchStatus.INVALID_GOAL: Status.UNREACHABLE,
}


class RrtConnectPlanner:
    """OMPL's RRT-Connect with the problem's world, protection, self pairs and margin.

    Args:
        params: Seed, budget, goal configurations, range and output step.
        tolerance: When the goal counts as reached (also the IK's tolerance).
    """

    name = "rrtconnect"

    def __init__(
        self, params: RrtParams | None = None, tolerance: GoalTolerance | None = None
    ) -> None:
        self.params = params if params is not None else RrtParams()
        self.tolerance = tolerance if tolerance is not None else GoalTolerance()

    def plan(self, problem: Problem, cancel: CancelFlag | None = None) -> PlanResult:
        """A certified path from the problem's start to its goal, or why there is none."""
        params = self.params
        began = time.perf_counter()
        compiled = isinstance(problem.protection, BodyProtection)
        checker = CollisionChecker.of(problem) if compiled else SegmentChecker(problem)
        start = np.array(problem.start, dtype=float)
        if not checker.clear_at(start):
            return self._stopped(problem, Status.COLLISION, _not_clear(problem, checker, start))
        targets = find_targets(
            problem, checker, self.tolerance, count=params.goal_configurations,
            seed=params.seed, time_limit=IK_SHARE * params.time_limit, cancel=cancel,
        )  # fmt: skip
        if not targets.configurations:
            return self._stopped(problem, _TARGET_STATUS[targets.status], targets.reason)
        left = params.time_limit - (time.perf_counter() - began)
        if left <= 0.0:
            return self._stopped(
                problem, Status.TIMED_OUT, f"{targets.reason}; no time left for the search"
            )
        if isinstance(checker, CollisionChecker):
            search = connect_compiled(
                checker, start, targets.configurations, seed=params.seed + 1, time_limit=left,
                step=params.range or COMPILED_RANGE,
                cancel=cancel.array if cancel is not None else None,
            )  # fmt: skip
        else:
            robot = problem.robot
            search = connect(
                robot.lower_limits, robot.upper_limits, start, targets.configurations,
                checker.clear_at,
                lambda a, b: checker.check_segment(a, b, probe=True).clear,
                seed=params.seed + 1, time_limit=left, step=params.range,
                stop=(lambda: cancel.is_set) if cancel is not None else None,
            )  # fmt: skip
        tried = (
            f"{search.states_checked} states and {search.motions_checked} motions checked in "
            f"{search.seconds:.3g} s (seed {params.seed})"
        )
        n_goals = len(targets.configurations)
        if search.path is None:
            status = _SEARCH_STATUS[search.status]
            what = "the search was cancelled" if status is Status.CANCELLED else "no path found"
            reason = (
                f"RRT-Connect: {what} from the start to the {n_goals} goal configuration"
                f"{'s' if n_goals > 1 else ''} ({targets.reason}); {tried}"
            )
            return self._stopped(problem, status, reason)
        raw = search.raw_path if search.raw_path is not None else search.path
        if isinstance(checker, CollisionChecker):
            path = _sampled(search.path, params.step)
            evaluated = _evaluated_compiled(problem, checker, path)
            waypoints = len(search.path)
        else:
            kept = simplify(checker, search.path)
            path = _sampled(np.asarray(kept.points), params.step)
            evaluated = evaluate_path(problem, path)
            waypoints = len(kept.points)
        result = self._result(problem, path, waypoints, search.goal, n_goals, tried, evaluated)
        return replace(result, raw_path_length=_length(raw))

    def _result(
        self,
        problem: Problem,
        path: FloatArray,
        waypoints: int,
        goal: int | None,
        n_goals: int,
        tried: str,
        evaluated: tuple[FloatArray, FloatArray, FloatArray],
    ) -> PlanResult:
        """The plan along ``path`` with each point's tool position, potential and clearance."""
        robot = problem.robot
        tool_path, values, clearance = evaluated
        n = len(path)
        state = robot.kinematics(np.asarray(path[-1], dtype=float))
        res = residual(problem.goal_spec, robot, state)
        reached = self.tolerance.reached(res)
        final = (
            float(np.linalg.norm(state.position - problem.goal))
            if math.isnan(res.position_error)
            else res.position_error
        )
        where = f"goal configuration {(goal or 0) + 1} of {n_goals}"
        reason = (
            f"RRT-Connect reached {where} ({tried}); {waypoints} waypoints after certified "
            f"shortcuts, {n} points at most {self.params.step:g} apart; {_goal_text(res)}"
        )
        return PlanResult(
            status=Status.CONVERGED if reached else Status.UNREACHABLE,
            reason=reason if reached else f"{reason}: outside the goal tolerance",
            path=path,
            tool_path=tool_path,
            potential=values,
            clearance=clearance,
            steps=n - 1,
            min_clearance=float(clearance.min()),
            final_distance=final,
            goal_reached=bool(reached),
            final_orientation_error=res.orientation_error,
            final_joint_error=res.joint_error,
        )

    def _stopped(self, problem: Problem, status: Status, reason: str) -> PlanResult:
        """A plan that stays at the start, with why."""
        start = np.array([problem.start], dtype=float)
        result = self._result(problem, start, 1, None, 1, "", evaluate_path(problem, start))
        failed = 0 if status in (Status.COLLISION, Status.TIMED_OUT, Status.CANCELLED) else None
        return replace(result, status=status, reason=reason, goal_reached=False, failed_step=failed)


COMPILED_RANGE = 0.5
"""Longest tree extension of the compiled search when ``RrtParams.range`` is 0 [rad]: on the
cluttered scenes of the benchmark (``benchmarks/mbm.py``) 0.5 rad solves faster than longer
steps, whose certified motions cost more and fail more often."""


def _evaluated_compiled(
    problem: Problem, checker: CollisionChecker, path: FloatArray
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Tool positions, potential and clearance of every point, from the compiled checks.

    The same values as :func:`planners.descent.evaluate_path`: the attractive potential of the
    goal's error plus the repulsive weight times the rows' barrier potential.
    """
    values = checker.evaluate_path(path, problem.robot.tool_frame_id)
    potential = _attractive(problem, path, values.tool)
    potential += problem.potential.repulsive_weight * values.repulsive
    return values.tool[:, : problem.robot.task_dim], potential, values.clearance


def _attractive(problem: Problem, path: FloatArray, tool: FloatArray) -> FloatArray:
    """The attractive potential ``||e||^p`` of the goal's error at every point.

    A configuration goal's error and a tool position goal's are taken from the path and the tool
    positions; any other goal's from its residual at each point.
    """
    goal = problem.goal_spec
    power = problem.potential.shape.power
    if goal.kind is GoalKind.CONFIGURATION:
        errors = path - np.asarray(goal.configuration, dtype=float)
    elif goal.kind is GoalKind.POSITION and goal.frame_id == problem.robot.tool_frame_id:
        errors = tool - np.asarray(goal.position, dtype=float)
    else:
        robot = problem.robot
        errors = np.array([residual(goal, robot, robot.kinematics(q)).vector for q in path])
    norm = np.sqrt(np.sum(errors * errors, axis=1))
    out: FloatArray = norm * norm if power == 2 else norm
    return out


def _length(points: FloatArray) -> float:
    """Joint-space length of the polyline through ``points`` [rad]."""
    return float(np.linalg.norm(np.diff(points, axis=0), axis=1).sum())


def _sampled(points: FloatArray, step: float) -> FloatArray:
    """The polyline through ``points`` sampled at most ``step`` apart (every vertex kept)."""
    rows = [points[:1]]
    for a, b in itertools.pairwise(points):
        pieces = max(1, math.ceil(float(np.abs(b - a).max()) / step))
        s = np.arange(1, pieces + 1)[:, None] / pieces
        rows.append(a + s * (b - a))
        rows[-1][-1] = b
    out: FloatArray = np.concatenate(rows)
    return out


def _goal_text(res: Residual) -> str:
    """How far the goal is: position, orientation and joint errors that apply."""
    parts = []
    for value, unit in (
        (res.position_error, "m"),
        (res.orientation_error, "rad"),
        (res.joint_error, ""),
    ):
        if not math.isnan(value):
            parts.append(f"{value:.3g}{' ' + unit if unit else ''}")
    return " and ".join(parts) + " from the goal" if parts else "at the goal"


def _not_clear(problem: Problem, checker: ConfigurationCheck, q: FloatArray) -> str:
    """Why ``q`` is not a valid configuration."""
    robot = problem.robot
    if not (np.all(robot.lower_limits <= q) and np.all(q <= robot.upper_limits)):
        return "the start is outside the joint limits"
    h, d = checker.h(q)
    row = int(np.argmin(h))
    return (
        f"the start is {apart_text(d[row], problem.protection.label(row))} "
        f"(margin {problem.margin:g} m)"
    )
