"""Compiled step loops (the ``planners._native`` extension, built from ``planners/_native.cpp``).

:class:`ToolLoop` runs the gradient planner's steps for a plan that keeps the tool point clear:
the kinematics of :meth:`robots.Robot.kinematics` on the robot's own Pinocchio model and data,
the distance functors of the world's :class:`~planners.world.DistanceField` (the same coal
objects, not copies) and the formulas of :mod:`planners.potentials`, in C++. It advances while
no stopping rule of :func:`planners.descent.descend` can apply and hands the first point where
one might back to the Python loop, which evaluates that point and words the verdict, so a plan's
status and reason come from one place.

:func:`sweep_point_spheres` runs the point robot's sweep cells among spheres all at once.
"""

from __future__ import annotations

import math

import coal  # noqa: F401  (loads libcoal before the extension that links it)
import numpy as np
import pinocchio  # noqa: F401  (loads libpinocchio and Boost.Python, likewise)
from numpy.typing import NDArray

from planners import _native  # type: ignore[attr-defined]
from planners.problem import Problem

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]

_NO_DEADLINE = 1e18
"""Seconds the compiled loops read as "no deadline"."""


def seconds_left(deadline: float, now: float) -> float:
    """Seconds from ``now`` to ``deadline`` (``time.perf_counter()`` values) [s]."""
    return _NO_DEADLINE if math.isinf(deadline) else deadline - now


class ToolLoop:
    """The gradient steps of one plan whose tool point is kept clear, in compiled code.

    Args:
        problem: The plan's problem (its robot's model and data and its world's coal objects
            are used as they are).
        epsilon: Step size ``ε``.
        tolerance: The loop stops when ``||control|| < tolerance``.
    """

    def __init__(self, problem: Problem, epsilon: float, tolerance: float) -> None:
        robot, query = problem.robot, problem.world.distance_field.query
        self._loop = _native.ToolDescent(
            robot.model,
            robot.data,
            robot.tool_frame_id,
            query.point,
            list(query.shapes),
            list(query.transforms),
            np.ascontiguousarray(query.sign, dtype=np.float64),
            np.ascontiguousarray(query.centers, dtype=np.float64),
            np.ascontiguousarray(problem.world.influence, dtype=np.float64),
            query.request,
            query.result,
            np.ascontiguousarray(problem.goal, dtype=np.float64),
            problem.potential.shape.power,
            float(problem.potential.repulsive_weight),
            float(epsilon),
            float(tolerance),
            robot.task_dim,
        )

    def advance(
        self,
        q: FloatArray,
        k: int,
        nb_steps: int,
        seconds: float,
        path: FloatArray,
        tool_path: FloatArray,
        values: FloatArray,
        clearance: FloatArray,
    ) -> int:
        """Step from point ``k`` while no stopping rule can apply.

        Args:
            q: Configuration at point ``k``, (nq,); updated in place to the returned point's.
            k: Index of the first point.
            nb_steps: Largest number of points of the path.
            seconds: Time left before the compute deadline [s].
            path: Configurations, (nb_steps, nq); rows ``k`` to the returned index − 1 are
                written.
            tool_path: Tool positions, (nb_steps, task_dim) [m], likewise.
            values: Total potential per point, (nb_steps,), likewise.
            clearance: Smallest distance per point, (nb_steps,) [m], likewise.

        Returns:
            The index of the first point the Python loop evaluates.
        """
        found: int = self._loop.advance(q, k, nb_steps, seconds, path, tool_path, values, clearance)
        return found


def sweep_point_spheres(
    centers: FloatArray,
    radius: FloatArray,
    sign: FloatArray,
    influence: FloatArray,
    x: FloatArray,
    goal: FloatArray,
    alpha: FloatArray,
    epsilon: FloatArray,
    conic: FloatArray,
    nb_steps: int,
    tolerance: float,
    goal_tolerance: float,
    seconds: float,
) -> tuple[IntArray, IntArray, FloatArray]:
    """Every point-robot gradient cell among spheres, stepped together.

    Args:
        centers: Sphere centers, (s, 2) [m].
        radius: Sphere radii ``|r|``, (s,) [m].
        sign: ``-1`` for a hollow sphere, else ``1``, (s,).
        influence: Influence distances, (s,) [m].
        x: Start of every cell, (m, 2) [m]; overwritten with the last point of each.
        goal: Goal of every cell, (m, 2) [m].
        alpha: Repulsive weight of every cell, (m,).
        epsilon: Step size of every cell, (m,).
        conic: 1 for a conic attractive potential, 0 for quadratic, (m,).
        nb_steps: Largest number of points of every path.
        tolerance: A cell stops when ``||control|| < tolerance``.
        goal_tolerance: A stop this close to the goal converged [m].
        seconds: Time left before the compute deadline [s].

    Returns:
        Per cell: the stopping rule (1 non-finite point, 2 collision, 3 non-finite control,
        4 converged, 5 stalled, 6 out of steps, 7 deadline), the steps taken and the smallest
        clearance along the path [m].
    """
    m = x.shape[0]
    code = np.zeros(m, dtype=np.int64)
    steps = np.zeros(m, dtype=np.int64)
    min_clear = np.full(m, math.inf)
    _native.sweep_point_spheres(
        *(np.ascontiguousarray(a, dtype=np.float64) for a in (centers, radius, sign, influence)),
        x,
        *(np.ascontiguousarray(a, dtype=np.float64) for a in (goal, alpha, epsilon, conic)),
        nb_steps,
        tolerance,
        goal_tolerance,
        seconds,
        code,
        steps,
        min_clear,
    )
    return code, steps, min_clear
