"""RRT-Connect in a box of joint space: compiled over the compiled checks, or OMPL's.

:func:`connect_compiled` runs the project's own RRT-Connect (``include/armplan/connect.hpp``)
over a :class:`rrt.collision.CollisionChecker`: sampling, nearest neighbours, extension,
connection and the certified shortcuts all in compiled code, no Python per state or motion.
It is what the planner uses for whole-body protection, where the compiled checks apply.

:func:`connect` runs OMPL's RRT-Connect with any Python state and motion checks (the planar
robots' tool protection). One :func:`connect` call builds a fresh OMPL problem (a
``RealVectorStateSpace`` within the joint limits, a Python state validity checker, a Python
``MotionValidator``, ``GoalStates`` with every goal configuration) after seeding OMPL's random
number generator, so that the same seed gives the same path. OMPL's console output is silenced
once, on import (its messages go to no terminal; :func:`connect` logs its outcome through
Python logging, logger ``rrt``), and every OMPL object is local to the call, so that nothing of
it is left at interpreter exit (nanobind reports objects that outlive the interpreter).
"""

from __future__ import annotations

import logging
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from enum import StrEnum
from importlib import import_module
from typing import Any

import coal  # noqa: F401  (loads libcoal before the extension that links it)
import numpy as np
import pinocchio  # noqa: F401  (loads libpinocchio and Boost.Python, likewise)
from numpy.typing import ArrayLike, NDArray
from ompl import base as ob
from ompl import geometric as og
from ompl import util as ou

from armplan.rrt.collision import CollisionChecker

_sampling: Any = import_module("armplan.rrt._sampling")
"""The compiled extension (loaded after coal and Pinocchio, whose libraries it links)."""

FloatArray = NDArray[np.float64]
StateCheck = Callable[[FloatArray], bool]
MotionCheck = Callable[[FloatArray, FloatArray], bool]

LOG = logging.getLogger("rrt")

ou.noOutputHandler()
ou.setLogLevel(ou.LOG_NONE)


class SearchStatus(StrEnum):
    """How a search ended."""

    CONNECTED = "connected"
    """A path from the start to one of the goals, every state and motion checked."""
    TIMED_OUT = "timed_out"
    """The time limit passed with the trees unconnected."""
    CANCELLED = "cancelled"
    """The caller's stop asked for it."""
    INVALID_START = "invalid_start"
    """The start configuration fails the state check."""
    INVALID_GOAL = "invalid_goal"
    """Every goal configuration fails the state check."""


@dataclass(frozen=True)
class Search:
    """The outcome of :func:`connect` or :func:`connect_compiled`.

    Attributes:
        status: How it ended.
        path: Configurations from the start to a goal, (k, n) (``None`` unless connected);
            shortened if asked.
        goal: Index of the goal reached (``None`` unless connected).
        states_checked: Calls of the state check.
        motions_checked: Calls of the motion check.
        seconds: Wall time of the search [s] (shortcuts included).
        raw_path: The path as the trees joined it, before shortcuts (``None`` unless
            connected).
        iterations: Samples drawn.
    """

    status: SearchStatus
    path: FloatArray | None
    goal: int | None
    states_checked: int
    motions_checked: int
    seconds: float
    raw_path: FloatArray | None = None
    iterations: int = 0


SHORTCUT_ATTEMPTS = 20
"""Random certified shortcuts tried after the greedy ones, at most [-]."""
SHORTCUT_PATIENCE = 5
"""Random shortcuts that may fail in a row before the shortening stops [-]."""


def connect_compiled(
    checker: CollisionChecker,
    start: ArrayLike,
    goals: Sequence[ArrayLike],
    *,
    seed: int,
    time_limit: float,
    step: float,
    cancel: NDArray[np.int64] | None = None,
    shorten: bool = True,
) -> Search:
    """The compiled RRT-Connect from ``start`` to any of ``goals`` in the checker's scene.

    Each goal is first tried by one straight certified motion from the start; then the two
    trees grow toward uniform samples of the joint-limit box (a xoshiro256** generator seeded
    from ``seed``: the same seed gives the same path unless the budget or a cancel ends the
    search), each step at most ``step`` long, every state and motion checked by the compiled
    checks. The path found is shortened by certified shortcuts: greedy (from each point the
    farthest reachable later point), then :data:`SHORTCUT_ATTEMPTS` random ones (seed
    ``seed + 1``) until :data:`SHORTCUT_PATIENCE` fail in a row.

    Args:
        checker: The problem's compiled checks.
        start: Start configuration, (n,).
        goals: Goal configurations, each (n,); at least one.
        seed: Seed of the search, ≥ 0.
        time_limit: Wall-time budget of the search [s], > 0.
        step: Longest extension of a tree [rad], > 0.
        cancel: A :class:`planners.CancelFlag`'s array, read once per sample.
        shorten: Shorten the path found.

    Raises:
        ValueError: A seed below 0, a budget or step ≤ 0, no goal, or sizes that differ.
    """
    q0 = np.ascontiguousarray(start, dtype=np.float64)
    targets = np.ascontiguousarray(np.atleast_2d(np.asarray(goals, dtype=float)))
    checker.reset_counters()
    began = time.perf_counter()
    end, path, goal, iterations, _, _, raw = _sampling.connect(
        checker.compiled, q0, targets, float(step), int(seed), float(time_limit), cancel,
        bool(shorten), SHORTCUT_ATTEMPTS, SHORTCUT_PATIENCE,
    )  # fmt: skip
    seconds = time.perf_counter() - began
    counted = checker.counters
    status = SearchStatus(end)
    found = status is SearchStatus.CONNECTED
    shortened = np.array(path, dtype=float) if found else None
    LOG.debug(
        "compiled RRT-Connect %s in %.3f s: %d states, %d motions checked",
        status, seconds, counted.states, counted.motions,
    )  # fmt: skip
    return Search(
        status, shortened, int(goal) if found else None, counted.states, counted.motions,
        seconds, np.array(raw, dtype=float) if found else None, int(iterations),
    )  # fmt: skip


class _Motions(ob.MotionValidator):  # type: ignore[misc]
    """OMPL's motion validator, asking the caller's motion check (two-state form)."""

    def __init__(self, si: ob.SpaceInformation, n: int, check: MotionCheck, count: list[int]):
        super().__init__(si)
        self._n = n
        self._check = check
        self._count = count

    def checkMotion(self, s1: ob.State, s2: ob.State) -> bool:  # noqa: N802 - OMPL's name
        self._count[0] += 1
        a = np.array(s1[0 : self._n], dtype=float)
        b = np.array(s2[0 : self._n], dtype=float)
        return bool(self._check(a, b))


def connect(
    lower: ArrayLike,
    upper: ArrayLike,
    start: ArrayLike,
    goals: Sequence[ArrayLike],
    valid_state: StateCheck,
    valid_motion: MotionCheck,
    *,
    seed: int,
    time_limit: float,
    step: float = 0.0,
    stop: Callable[[], bool] | None = None,
    shorten: bool = True,
) -> Search:
    """RRT-Connect from ``start`` to any of ``goals`` inside ``[lower, upper]``.

    Args:
        lower: Lower joint limits, (n,).
        upper: Upper joint limits, (n,).
        start: Start configuration, (n,).
        goals: Goal configurations, each (n,); at least one.
        valid_state: Whether a configuration is valid.
        valid_motion: Whether the straight motion between two valid configurations is.
        seed: Seed of OMPL's random number generator, ≥ 1.
        time_limit: Wall-time budget [s], > 0.
        step: Longest extension of a tree [rad] (RRT-Connect's range); 0 for OMPL's default
            (a fifth of the box's diagonal).
        stop: Asked between extensions; ``True`` ends the search cancelled.
        shorten: Shorten the path found with OMPL's ``PathSimplifier`` (``reduceVertices``,
            ``partialShortcutPath``, ``reduceVertices``): every new motion goes through
            ``valid_motion``.

    Raises:
        ValueError: A seed below 1, a budget ≤ 0, no goal, or sizes that differ.
    """
    lo = np.asarray(lower, dtype=float)
    hi = np.asarray(upper, dtype=float)
    n = lo.size
    q0 = np.asarray(start, dtype=float)
    targets = [np.asarray(g, dtype=float) for g in goals]
    if seed < 1 or not time_limit > 0.0 or not targets:
        raise ValueError(f"need seed >= 1, time_limit > 0 and a goal; got {seed}, {time_limit}")
    if hi.size != n or q0.size != n or any(g.size != n for g in targets):
        raise ValueError(f"limits, start and goals must all have {n} values")
    began = time.perf_counter()
    ou.RNG.setSeed(int(seed))  # before any OMPL object: they take their seeds when built
    space = ob.RealVectorStateSpace(n)
    bounds = ob.RealVectorBounds(n)
    for j in range(n):
        bounds.setLow(j, float(lo[j]))
        bounds.setHigh(j, float(hi[j]))
    space.setBounds(bounds)
    si = ob.SpaceInformation(space)
    states = [0]
    motions = [0]

    def state_ok(state: ob.State) -> bool:
        states[0] += 1
        return bool(valid_state(np.array(state[0:n], dtype=float)))

    si.setStateValidityChecker(state_ok)
    si.setMotionValidator(_Motions(si, n, valid_motion, motions))
    si.setup()
    problem = ob.ProblemDefinition(si)
    first = si.allocState()
    first[0:n] = [float(v) for v in q0]
    problem.addStartState(first)
    goal_set = ob.GoalStates(si)
    for g in targets:
        state = si.allocState()
        state[0:n] = [float(v) for v in g]
        goal_set.addState(state)
    problem.setGoal(goal_set)
    planner = og.RRTConnect(si)
    if step > 0.0:
        planner.setRange(float(step))
    planner.setProblemDefinition(problem)
    planner.setup()
    deadline = began + time_limit
    cancelled = [False]

    def done() -> bool:
        if stop is not None and stop():
            cancelled[0] = True
            return True
        return time.perf_counter() >= deadline

    outcome = planner.solve(ob.PlannerTerminationCondition(done))
    path: FloatArray | None = None
    reached: int | None = None
    if outcome == ob.PlannerStatus.EXACT_SOLUTION:
        found = problem.getSolutionPath()
        if shorten:
            shortcuts = og.PathSimplifier(si)
            shortcuts.reduceVertices(found)
            shortcuts.partialShortcutPath(found)
            shortcuts.reduceVertices(found)
        states_out = found.getStates()
        path = np.array([s[0:n] for s in states_out], dtype=float)
        reached = int(np.argmin([np.abs(path[-1] - g).max() for g in targets]))
        status = SearchStatus.CONNECTED
    elif outcome == ob.PlannerStatus.INVALID_START:
        status = SearchStatus.INVALID_START
    elif outcome == ob.PlannerStatus.INVALID_GOAL:
        status = SearchStatus.INVALID_GOAL
    else:
        status = SearchStatus.CANCELLED if cancelled[0] else SearchStatus.TIMED_OUT
    seconds = time.perf_counter() - began
    LOG.debug(
        "RRT-Connect %s in %.3f s: %d states, %d motions checked",
        status,
        seconds,
        states[0],
        motions[0],
    )
    return Search(status, path, reached, states[0], motions[0], seconds)
