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
from planners.params import (
    CLFCBF_DEFAULTS,
    SPATIAL_CLFCBF_DEFAULTS,
    ClfCbfParams,
    DescentParams,
)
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
class QpPattern:
    """What stays fixed in a plan's QPs: sizes, the cost and the dense sparsity pattern of A.

    Built once per plan, so that a step only fills numbers into arrays.

    Attributes:
        P: Cost matrix, ``diag(2, …, 2, 2m)``, (nv+1, nv+1) CSC.
        q: Linear cost (zero), (nv+1,).
        indices: CSC row indices of A, every entry stored.
        indptr: CSC column pointers of A.
        shape: Shape of A, (rows, nv+1).
    """

    P: sp.csc_matrix
    q: FloatArray
    indices: NDArray[np.int32]
    indptr: NDArray[np.int32]
    shape: tuple[int, int]

    @classmethod
    def create(cls, rows: int, nv: int, slack_weight: float) -> QpPattern:
        """The pattern of a QP with ``rows`` constraints over ``nv`` velocities and a slack."""
        cols = nv + 1
        cost = np.full(cols, 2.0)
        cost[nv] = 2.0 * slack_weight
        return cls(
            sp.csc_matrix(sp.diags(cost)),
            np.zeros(cols),
            np.tile(np.arange(rows, dtype=np.int32), cols),
            np.arange(0, rows * cols + 1, rows, dtype=np.int32),
            (rows, cols),
        )


@dataclass(frozen=True)
class QpData:
    """One step's QP ``min ½ zᵀPz + qᵀz  s.t.  l ≤ Az ≤ u`` in OSQP's form.

    Attributes:
        pattern: The plan's fixed sizes, cost and sparsity pattern.
        A_data: Entries of A, column by column (every entry stored); row 0 is the CLF,
            rows 1… the CBFs, then the limit and velocity rows.
        lower: Lower bounds ``l``, (rows,).
        upper: Upper bounds ``u``, (rows,).
    """

    pattern: QpPattern
    A_data: FloatArray
    lower: FloatArray
    upper: FloatArray

    @property
    def P(self) -> sp.csc_matrix:  # noqa: N802 (OSQP's notation)
        """Cost matrix, (nv+1, nv+1) CSC."""
        return self.pattern.P

    @property
    def q(self) -> FloatArray:
        """Linear cost (zero), (nv+1,)."""
        return self.pattern.q

    @property
    def A(self) -> sp.csc_matrix:  # noqa: N802 (OSQP's notation)
        """Constraint matrix as CSC, every entry stored (dense pattern)."""
        p = self.pattern
        return sp.csc_matrix((self.A_data, p.indices, p.indptr), shape=p.shape)


def build_qp(
    clf_gradient: FloatArray,
    clf_value: float,
    barrier_gradients: FloatArray,
    barrier_values: FloatArray,
    params: ClfCbfParams,
    slack_weight: float,
    *,
    active: NDArray[np.bool_] | None = None,
    limits: tuple[FloatArray, FloatArray, FloatArray] | None = None,
    velocity_bound: float | None = None,
    pattern: QpPattern | None = None,
) -> QpData:
    """The CLF-CBF QP of one step, without solving it.

    Args:
        clf_gradient: Joint-space gradient of ``U_attr``, (nv,).
        clf_value: ``U_attr``.
        barrier_gradients: Joint-space gradient of each ``d_i``, (n, nv).
        barrier_values: Each ``d_i`` [m], (n,).
        params: ``c_V`` and ``c_h``.
        slack_weight: ``m``.
        active: Barrier rows to enforce; the others get infinite bounds (the row count stays
            fixed). All rows if ``None``.
        limits: ``(q, lower, upper)``: adds one row per joint after the barriers,
            ``−c_h (q − lower) ≤ u ≤ c_h (upper − q)`` (a CBF on each position limit).
        velocity_bound: Adds one row per joint last, ``|u_i| ≤ velocity_bound`` [rad/s].
        pattern: The plan's pattern from an earlier step (same sizes and slack weight);
            built if omitted.
    """
    nv = clf_gradient.size
    n = barrier_values.size
    eye = np.eye(nv)
    blocks = [eye] * ((limits is not None) + (velocity_bound is not None))
    dense = np.zeros((1 + n + nv * len(blocks), nv + 1), order="F")
    dense[0, :nv] = clf_gradient
    dense[0, nv] = -1.0
    dense[1 : 1 + n, :nv] = barrier_gradients
    for b, block in enumerate(blocks):
        dense[1 + n + b * nv : 1 + n + (b + 1) * nv, :nv] = block
    if pattern is None:
        pattern = QpPattern.create(dense.shape[0], nv, slack_weight)
    cbf_lower = -params.c_h * barrier_values
    if active is not None:
        cbf_lower = np.where(active, cbf_lower, -np.inf)
    lowers = [np.array([-np.inf]), cbf_lower]
    uppers = [np.array([-params.c_v * clf_value]), np.full(n, np.inf)]
    if limits is not None:
        q, lo, up = limits
        with np.errstate(over="ignore", invalid="ignore"):
            lowers.append(-params.c_h * (q - lo))
            uppers.append(params.c_h * (up - q))
    if velocity_bound is not None:
        lowers.append(np.full(nv, -velocity_bound))
        uppers.append(np.full(nv, velocity_bound))
    lower = np.concatenate(lowers)
    upper = np.concatenate(uppers)
    return QpData(pattern, dense.ravel(order="F"), lower, upper)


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
        self._data = initial
        self._solver: osqp.OSQP | None = None

    def _failed(self, status: str) -> QpSolution:
        return QpSolution(False, status, np.full(self._nv, np.nan), np.nan, 0)

    def solve(self, data: QpData | None = None) -> QpSolution:
        """Solve the current QP, after replacing its ``A``, ``l`` and ``u`` by ``data``'s.

        OSQP is set up on the first solve and only updated afterwards. Data that OSQP would
        reject (non-finite entries, a lower bound above its upper bound) is reported as a
        failed solve, never passed on.

        Args:
            data: The new step's QP (same sizes and pattern), or ``None`` to solve as is.
        """
        if data is not None:
            self._data = data
        problem = invalid_data(self._data)
        if problem is not None:
            return self._failed(problem)
        d = self._data
        try:
            if self._solver is None:
                self._solver = osqp.OSQP()
                self._solver.setup(d.P, d.q, d.A, d.lower, d.upper, **OSQP_SETTINGS)
            else:
                self._solver.update(Ax=d.A_data, l=d.lower, u=d.upper)
            res = self._solver.solve(raise_error=False)
        except (osqp.OSQPException, ValueError) as exc:
            self._solver = None
            return self._failed(f"OSQP error {exc!r}")
        if res.info.status_val != osqp.SolverStatus.OSQP_SOLVED:
            failed = self._failed(str(res.info.status))
            return QpSolution(False, failed.status, failed.velocity, np.nan, int(res.info.iter))
        return QpSolution(
            True,
            str(res.info.status),
            res.x[: self._nv].copy(),
            float(res.x[self._nv]),
            int(res.info.iter),
        )


def invalid_data(data: QpData) -> str | None:
    """Why OSQP would reject ``data``, or ``None`` if it is well formed."""
    if not np.all(np.isfinite(data.A_data)):
        return "non-finite constraint matrix"
    lower, upper = data.lower, data.upper
    if np.any(np.isnan(lower)) or np.any(np.isnan(upper)):
        return "NaN bound"
    bad = np.flatnonzero((lower > upper) | (lower == np.inf) | (upper == -np.inf))
    if bad.size:
        i = int(bad[0])
        return f"row {i} has no feasible value (l = {lower[i]:.4g}, u = {upper[i]:.4g})"
    return None


class ClfCbfController(Controller):
    """The CLF-CBF QP's velocity, one QP per plan updated every step.

    Args:
        params: ``c_V``, ``c_h``, ``m``, the velocity bound.
        slack_weight: ``m`` in force.
        limits: Joint position limits ``(lower, upper)`` to add as barrier rows, or ``None``.
    """

    def __init__(
        self,
        params: ClfCbfParams,
        slack_weight: float,
        limits: tuple[FloatArray, FloatArray] | None = None,
    ) -> None:
        self.params = params
        self.slack_weight = slack_weight
        self.limits = limits
        self._solver: QpSolver | None = None
        self._pattern: QpPattern | None = None

    def build(self, state: StepState) -> QpData:
        """The QP at ``state``.

        Rows: the CLF pulled back through the tool Jacobian, one per barrier (inactive ones
        unbounded), then the limit rows and the velocity bound rows.
        """
        jt = state.tool.jacobian.T
        barrier = state.barrier
        data = build_qp(
            jt @ state.attractive.gradient,
            state.attractive.value,
            barrier.gradient,
            barrier.distance,
            self.params,
            self.slack_weight,
            active=barrier.active,
            limits=None if self.limits is None else (state.q, *self.limits),
            velocity_bound=self.params.velocity_bound,
            pattern=self._pattern,
        )
        self._pattern = data.pattern
        return data

    def compute_control(self, state: StepState) -> Control:
        """Solve this step's QP; a failed solve yields a control with ``failure`` set."""
        data = self.build(state)
        if self._solver is None:
            self._solver = QpSolver(data)
        sol = self._solver.solve(data)
        if not sol.found:
            return Control(sol.velocity, failure=f"QP not solved: {sol.status}")
        return Control(sol.velocity, slack=sol.slack)


class ClfCbfPlanner:
    """The descent loop driven by the CLF-CBF QP.

    Args:
        params: Step size, step budget and tolerances.
        clfcbf: QP weights.
    """

    name = "clfcbf"

    def __init__(
        self, params: DescentParams | None = None, clfcbf: ClfCbfParams | None = None
    ) -> None:
        self._given = params
        self.params = params or CLFCBF_DEFAULTS
        self.clfcbf = clfcbf or ClfCbfParams()

    def plan(self, problem: Problem) -> PlanResult:
        """Plan from ``problem.start`` toward ``problem.goal``.

        Without explicit loop parameters a spatial arm uses :data:`SPATIAL_CLFCBF_DEFAULTS`
        (the classic ones suit the 10 m sphere world, not metre-sized arms).
        """
        robot = problem.robot
        spatial = robot.task_dim == 3
        params = self._given or (SPATIAL_CLFCBF_DEFAULTS if spatial else CLFCBF_DEFAULTS)
        m = self.clfcbf.slack_weight(problem.potential.repulsive_weight, spatial)
        use_limits = self.clfcbf.joint_limits
        if use_limits is None:
            use_limits = spatial
        limits = (robot.lower_limits, robot.upper_limits) if use_limits else None
        return descend(problem, ClfCbfController(self.clfcbf, m, limits), params)
