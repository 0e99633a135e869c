"""Compiled step loops (the ``planners._native`` extension, built from ``planners/_native.cpp``).

:class:`ToolLoop` runs the gradient or CLF-CBF planner's steps for a plan that keeps the tool
point clear: the kinematics of :meth:`robots.Robot.kinematics` on the robot's own Pinocchio
model and data, the distance functors of the world's :class:`~planners.world.DistanceField`
(the same coal objects, not copies), the formulas of :mod:`planners.potentials` and, for
CLF-CBF, the QP of :mod:`planners.clfcbf` solved by OSQP's C API (the library the ``osqp``
package loaded) with the same solve scheme, in C++. It advances while no stopping rule of
:func:`planners.descent.descend` can apply and hands the first point where one might back to
the Python loop, which evaluates that point and words the verdict, so a plan's status and
reason come from one place.

:func:`sweep_point_spheres` runs the point robot's sweep cells among spheres all at once.

The compiled loops release the GIL while they step and write into the robot's Pinocchio data and
the world's coal result: like the Python loop, a plan needs its ``Robot`` and ``World`` to itself
(one plan at a time per robot and world; the service plans on one thread per worker).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import coal  # noqa: F401  (loads libcoal before the extension that links it)
import numpy as np
import osqp.ext_builtin as osqp_ext
import pinocchio  # noqa: F401  (loads libpinocchio and Boost.Python, likewise)
from numpy.typing import NDArray

from planners import _native  # type: ignore[attr-defined]
from planners.problem import Problem
from planners.protection import Protect

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]

_NO_DEADLINE = 1e18
"""Seconds the compiled loops read as "no deadline"."""


def seconds_left(deadline: float, now: float) -> float:
    """Seconds from ``now`` to ``deadline`` (``time.perf_counter()`` values) [s]."""
    return _NO_DEADLINE if math.isinf(deadline) else deadline - now


def _tool_field(problem: Problem) -> Any:
    """The compiled tool field of ``problem`` (its robot, world and potential as they are)."""
    robot, query = problem.robot, problem.world.distance_field.query
    return _native.ToolField(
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
        robot.task_dim,
    )


class ToolLoop:
    """The steps of one plan whose tool point is kept clear, in compiled code.

    Build it with :meth:`gradient` or :meth:`clfcbf`.

    Args:
        native: The compiled loop.
    """

    def __init__(self, native: Any) -> None:
        self._native = native

    @staticmethod
    def applies(problem: Problem) -> bool:
        """Whether a compiled loop can take ``problem``'s steps (tool protection, nq == nv)."""
        robot = problem.robot
        return problem.protect is Protect.TOOL and robot.nq == robot.nv

    @classmethod
    def gradient(cls, problem: Problem, epsilon: float, tolerance: float) -> ToolLoop:
        """The gradient planner's steps ``v = −Jᵀ ∇U`` on ``problem``.

        Args:
            problem: The plan's problem.
            epsilon: Step size ``ε``.
            tolerance: The loop stops when ``||control|| < tolerance``.
        """
        return cls(_native.ToolDescent(_tool_field(problem), float(epsilon), float(tolerance)))

    @classmethod
    def clfcbf(
        cls, problem: Problem, epsilon: float, tolerance: float, qp: ClfCbfSolve
    ) -> ToolLoop | None:
        """The CLF-CBF planner's steps on ``problem`` (no limit or velocity rows).

        ``None`` when the loaded OSQP is not built with doubles and int indices, the layout
        the compiled loop reads.

        Args:
            problem: The plan's problem.
            epsilon: Step size ``ε``.
            tolerance: The loop stops when ``||control|| < tolerance``.
            qp: The QP's weights and the solve scheme.
        """
        if osqp_ext.OSQP_USE_FLOAT or osqp_ext.OSQP_USE_LONG:
            return None
        native = _native.ClfCbfToolLoop(
            _tool_field(problem),
            float(epsilon),
            float(tolerance),
            qp.c_v,
            qp.c_h,
            qp.slack_weight,
            str(osqp_ext.__file__),
            float(osqp_ext.OSQP_INFTY),
            qp.fast_eps,
            qp.check_termination,
            np.asarray(qp.retry_eps, dtype=np.float64),
            qp.tight_eps,
            qp.max_iter,
            qp.exact_residual,
        )
        return cls(native)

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
        slack: FloatArray,
    ) -> Advance:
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
            slack: CLF slack per point, (nb_steps,), likewise (NaN for the gradient planner).

        Returns:
            The first point the Python loop evaluates, with the control computed there if a
            stopping rule on the control stopped the compiled loop.
        """
        found, velocity, delta = self._native.advance(
            q, k, nb_steps, seconds, path, tool_path, values, clearance, slack
        )
        control = None if velocity is None else np.array(velocity, dtype=np.float64)
        return Advance(int(found), control, None if math.isnan(delta) else float(delta))


@dataclass(frozen=True)
class Advance:
    """Where a compiled loop stopped.

    Attributes:
        step: Index of the first point the Python loop evaluates.
        velocity: The control computed at that point, (nv,), when a stopping rule on the
            control (tolerance, step budget, non-finite control) stopped the loop; else
            ``None`` and the Python loop computes it.
        slack: The CLF slack ``δ`` of that control, or ``None``.
    """

    step: int
    velocity: FloatArray | None
    slack: float | None


@dataclass(frozen=True)
class ClfCbfSolve:
    """The CLF-CBF QP's weights and OSQP solve scheme, as :mod:`planners.clfcbf` sets them.

    Attributes:
        c_v: CLF rate ``c_V``.
        c_h: CBF rate ``c_h``.
        slack_weight: ``m``.
        fast_eps: ``eps_abs`` = ``eps_rel`` of every step's first, polished solve.
        check_termination: OSQP's termination check interval of the loose solves.
        retry_eps: Tolerances of the warm retries after a rejected polished point.
        tight_eps: Tolerance of the fresh problem solved when no retry is exact.
        max_iter: OSQP's iteration cap.
        exact_residual: Largest primal and dual residual of an accepted polished point.
    """

    c_v: float
    c_h: float
    slack_weight: float
    fast_eps: float
    check_termination: int
    retry_eps: tuple[float, ...]
    tight_eps: float
    max_iter: int
    exact_residual: float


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
