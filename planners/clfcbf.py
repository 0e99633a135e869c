"""The CLF-CBF planner: a minimum-effort QP per step, solved by OSQP.

With decision variable ``z = (u, δ)``, ``u`` the joint velocity::

    min  ||u||² + m δ²
    s.t. (Jᵀ∇U_attr)ᵀ u − δ ≤ −c_V U_attr          (CLF, with slack δ)
         (Jᵀ∇d_i)ᵀ u        ≥ −c_h d_i   for each obstacle i   (CBF)

The QP is built once per plan (:func:`build_qp` gives its data without solving it) and updated
in place at every step (:class:`QpSolver`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import osqp
import scipy.sparse as sp
from numpy.typing import NDArray

from planners.descent import Control, Controller, StepState, descend
from planners.params import CLFCBF_DEFAULTS, ClfCbfParams, DescentParams
from planners.problem import Problem
from planners.result import PlanResult

FloatArray = NDArray[np.float64]

OSQP_SETTINGS: dict[str, object] = {
    "verbose": False,
    "eps_abs": 1e-9,
    "eps_rel": 1e-9,
    "polishing": True,
    "warm_starting": True,
    "max_iter": 20000,
}
"""OSQP settings of every CLF-CBF QP: tight tolerances and polishing for exact active sets."""


@dataclass(frozen=True)
class QpData:
    """One step's QP ``min ½ zᵀPz + qᵀz  s.t.  l ≤ Az ≤ u`` in OSQP's form.

    Attributes:
        P: Cost matrix, ``diag(2, …, 2, 2m)``, (nv+1, nv+1) CSC.
        q: Linear cost (zero), (nv+1,).
        A: Constraint matrix, every entry stored (dense pattern), (1+n, nv+1) CSC; row 0 is
            the CLF, rows 1… the CBFs.
        lower: Lower bounds ``l``, (1+n,).
        upper: Upper bounds ``u``, (1+n,).
    """

    P: sp.csc_matrix
    q: FloatArray
    A: sp.csc_matrix
    lower: FloatArray
    upper: FloatArray


def build_qp(
    clf_gradient: FloatArray,
    clf_value: float,
    barrier_gradients: FloatArray,
    barrier_values: FloatArray,
    params: ClfCbfParams,
    slack_weight: float,
) -> QpData:
    """The CLF-CBF QP of one step, without solving it.

    Args:
        clf_gradient: Joint-space gradient of ``U_attr``, (nv,).
        clf_value: ``U_attr``.
        barrier_gradients: Joint-space gradient of each ``d_i``, (n, nv).
        barrier_values: Each ``d_i`` [m], (n,).
        params: ``c_V`` and ``c_h``.
        slack_weight: ``m``.
    """
    nv = clf_gradient.size
    n = barrier_values.size
    dense = np.zeros((1 + n, nv + 1))
    dense[0, :nv] = clf_gradient
    dense[0, nv] = -1.0
    dense[1:, :nv] = barrier_gradients
    rows, cols = dense.shape
    A = sp.csc_matrix(
        (
            dense.ravel(order="F"),
            np.tile(np.arange(rows), cols),
            np.arange(0, rows * cols + 1, rows),
        ),
        shape=dense.shape,
    )
    cost = np.full(nv + 1, 2.0)
    cost[nv] = 2.0 * slack_weight
    lower = np.concatenate([[-np.inf], -params.c_h * barrier_values])
    upper = np.concatenate([[-params.c_v * clf_value], np.full(n, np.inf)])
    return QpData(sp.csc_matrix(sp.diags(cost)), np.zeros(nv + 1), A, lower, upper)


@dataclass(frozen=True)
class QpSolution:
    """The outcome of one QP solve.

    Attributes:
        found: Whether OSQP reports the problem solved.
        status: OSQP's status text (e.g. ``solved``, ``primal infeasible``).
        velocity: Optimal joint velocity, (nv,); NaN when not found.
        slack: Optimal CLF slack ``δ``; NaN when not found.
        iterations: ADMM iterations used.
    """

    found: bool
    status: str
    velocity: FloatArray
    slack: float
    iterations: int


class QpSolver:
    """An OSQP problem set up once and updated in place for every step.

    Args:
        initial: The QP of the first step; it fixes the sizes and the sparsity pattern.
    """

    def __init__(self, initial: QpData) -> None:
        self._nv = initial.q.size - 1
        self._solver = osqp.OSQP()
        self._solver.setup(
            initial.P, initial.q, initial.A, initial.lower, initial.upper, **OSQP_SETTINGS
        )
        self._fresh = True

    def solve(self, data: QpData | None = None) -> QpSolution:
        """Solve the current QP, after replacing its ``A``, ``l`` and ``u`` by ``data``'s.

        Args:
            data: The new step's QP (same sizes and pattern), or ``None`` to solve as is.
        """
        if data is not None and not self._fresh:
            self._solver.update(Ax=data.A.data, l=data.lower, u=data.upper)
        self._fresh = False
        res = self._solver.solve(raise_error=False)
        found = res.info.status_val == osqp.SolverStatus.OSQP_SOLVED
        if not found:
            return QpSolution(
                False, str(res.info.status), np.full(self._nv, np.nan), np.nan, int(res.info.iter)
            )
        return QpSolution(
            True,
            str(res.info.status),
            res.x[: self._nv].copy(),
            float(res.x[self._nv]),
            int(res.info.iter),
        )


class ClfCbfController(Controller):
    """The CLF-CBF QP's velocity, one QP per plan updated every step.

    Args:
        params: ``c_V``, ``c_h`` and ``m``.
        slack_weight: ``m`` in force.
    """

    def __init__(self, params: ClfCbfParams, slack_weight: float) -> None:
        self.params = params
        self.slack_weight = slack_weight
        self._solver: QpSolver | None = None

    def build(self, state: StepState) -> QpData:
        """The QP at ``state``, rows pulled back through the tool Jacobian."""
        jt = state.tool.jacobian.T
        return build_qp(
            jt @ state.attractive.gradient,
            state.attractive.value,
            state.clearance.gradient @ jt.T,
            state.clearance.distance,
            self.params,
            self.slack_weight,
        )

    def compute_control(self, state: StepState) -> Control:
        """Solve this step's QP; a failed solve yields a control with ``failure`` set."""
        data = self.build(state)
        if self._solver is None:
            self._solver = QpSolver(data)
        sol = self._solver.solve(data)
        if not sol.found:
            return Control(sol.velocity, failure=f"OSQP status {sol.status!r}")
        return Control(sol.velocity, slack=sol.slack)


class ClfCbfPlanner:
    """The descent loop driven by the CLF-CBF QP.

    Args:
        params: Step size, step budget and tolerances.
        clfcbf: QP weights.
    """

    name = "clfcbf"

    def __init__(
        self, params: DescentParams = CLFCBF_DEFAULTS, clfcbf: ClfCbfParams | None = None
    ) -> None:
        self.params = params
        self.clfcbf = clfcbf or ClfCbfParams()

    def plan(self, problem: Problem) -> PlanResult:
        """Plan from ``problem.start`` toward ``problem.goal``."""
        m = self.clfcbf.slack_weight(problem.potential.repulsive_weight)
        return descend(problem, ClfCbfController(self.clfcbf, m), self.params)
