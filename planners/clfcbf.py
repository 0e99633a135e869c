"""The CLF-CBF planner: a minimum-effort QP per step, solved by OSQP.

With decision variable ``z = (u, δ)``, ``u`` the joint velocity::

    min  ||u||² + m δ²
    s.t. (Jᵀ∇U_attr)ᵀ u − δ ≤ −c_V U_attr          (CLF, with slack δ)
         (Jᵀ∇d_i)ᵀ u        ≥ −c_h d_i   for each obstacle i   (CBF)

The QP's pattern and arrays are allocated once per plan (:class:`QpBuilder`; :func:`build_qp`
gives one step's data without solving it), refilled in place at every step and handed to one
OSQP problem that is set up on the first step and updated afterwards (:class:`QpSolver`).

Each step is solved with loose ADMM tolerances (:data:`OSQP_FAST_SETTINGS`) and polished: the
polished point solves the KKT system of the guessed active set, so it is accepted only when
OSQP reports the polish successful and its primal and dual residuals are below
:data:`EXACT_RESIDUAL` (the cost is strictly convex, so such a point is the unique optimum).
Otherwise the step is solved again, warm started, with tighter tolerances
(:data:`RETRY_TOLERANCES`), and if no polished point passes either, by a fresh problem with the
tight settings :data:`OSQP_SETTINGS` (a cold solve, as with a new OSQP problem per step).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property
from typing import Any, NamedTuple

import numpy as np
import osqp
import osqp.ext_builtin as osqp_ext
import scipy.sparse as sp
from numpy.typing import NDArray

from planners.compiled import ClfCbfSolve, ToolLoop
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
"""OSQP settings of the tight solve: tolerances of 1e-9 and polishing for exact active sets."""

OSQP_FAST_SETTINGS: dict[str, object] = {
    **OSQP_SETTINGS,
    "eps_abs": 1e-1,
    "eps_rel": 1e-1,
    "check_termination": 5,
}
"""OSQP settings of the first solve of every step: ADMM stops as soon as the active set is
clear enough to polish (the polished point is then checked, see :data:`EXACT_RESIDUAL`)."""

RETRY_TOLERANCES = (1e-3, 1e-5, 1e-9)
"""``eps_abs`` = ``eps_rel`` of the warm-started retries after a rejected polished point. When
none gives an exact point, the step is solved by a fresh problem with :data:`OSQP_SETTINGS`."""

EXACT_RESIDUAL = 1e-9
"""Largest primal and dual residual (∞-norm, unscaled) of an accepted polished solution; above
it the step is solved again with the tolerances of :data:`RETRY_TOLERANCES`."""

OSQP_INFTY = float(osqp_ext.OSQP_INFTY)
"""OSQP's infinity: bounds beyond it are clipped to it, as OSQP's Python interface does."""

_SOLVED = int(osqp.SolverStatus.OSQP_SOLVED)
_POLISH_SUCCESS = 1


def _osqp_settings(values: dict[str, object]) -> Any:
    """OSQP's settings structure: its defaults, then ``values``."""
    settings = osqp_ext.OSQPSettings()
    osqp_ext.osqp_set_default_settings(settings)
    for key, value in values.items():
        setattr(settings, key, value)
    return settings


class _Csc(NamedTuple):
    """The arrays of a CSC matrix, as OSQP's matrix binding reads them."""

    data: FloatArray
    indices: NDArray[np.int32]
    indptr: NDArray[np.int32]
    shape: tuple[int, int]
    nnz: int


@dataclass(frozen=True)
class QpPattern:
    """What stays fixed in a plan's QPs: sizes, the cost and the dense sparsity pattern of A.

    Built once per plan, so that a step only fills numbers into arrays.

    Attributes:
        cost: Diagonal of the cost matrix, ``(2, …, 2, 2m)``, (nv+1,).
        q: Linear cost (zero), (nv+1,).
        indices: CSC row indices of A, every entry stored.
        indptr: CSC column pointers of A.
        shape: Shape of A, (rows, nv+1).
    """

    cost: FloatArray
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
            cost,
            np.zeros(cols),
            np.tile(np.arange(rows, dtype=np.int32), cols),
            np.arange(0, rows * cols + 1, rows, dtype=np.int32),
            (rows, cols),
        )

    @cached_property
    def P(self) -> sp.csc_matrix:  # noqa: N802 (OSQP's notation)
        """Cost matrix, ``diag(cost)``, (nv+1, nv+1) CSC."""
        return sp.csc_matrix(self._p_arrays(), shape=(self.cost.size, self.cost.size))

    def _p_arrays(self) -> tuple[FloatArray, NDArray[np.int32], NDArray[np.int32]]:
        cols = np.arange(self.cost.size + 1, dtype=np.int32)
        return self.cost, cols[:-1], cols

    def osqp_p(self) -> _Csc:
        """The cost matrix's arrays for OSQP's setup (upper triangle: it is diagonal)."""
        data, indices, indptr = self._p_arrays()
        return _Csc(data, indices, indptr, (self.cost.size, self.cost.size), self.cost.size)

    def osqp_a(self, a_data: FloatArray) -> _Csc:
        """The constraint matrix with entries ``a_data`` for OSQP's setup."""
        return _Csc(a_data, self.indices, self.indptr, self.shape, a_data.size)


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


class QpBuilder:
    """The arrays of a plan's QPs, allocated once and refilled in place at every step.

    Rows: the CLF, one per barrier, then (with ``limits``) one per joint for the position
    limits and (with ``velocity_bound``) one per joint for the velocity bound. The constant
    entries (the slack's ``−1``, the identity blocks, the infinite and velocity bounds) are
    written once here; :meth:`fill` writes the rest.

    Args:
        nv: Number of joint velocities.
        n: Number of barrier rows.
        params: ``c_V`` and ``c_h``.
        slack_weight: ``m``.
        limits: Joint position limits ``(lower, upper)`` [rad] or [m], each (nv,), or ``None``.
        velocity_bound: ``|u_i| ≤ velocity_bound`` [rad/s] or [m/s], or ``None``.
        pattern: The plan's pattern if already built (same sizes and slack weight).
    """

    def __init__(
        self,
        nv: int,
        n: int,
        params: ClfCbfParams,
        slack_weight: float,
        *,
        limits: tuple[FloatArray, FloatArray] | None = None,
        velocity_bound: float | None = None,
        pattern: QpPattern | None = None,
    ) -> None:
        blocks = (limits is not None) + (velocity_bound is not None)
        rows, cols = 1 + n + nv * blocks, nv + 1
        self.pattern = pattern or QpPattern.create(rows, nv, slack_weight)
        if self.pattern.shape != (rows, cols):
            raise ValueError(f"pattern of shape {self.pattern.shape}, rows need {(rows, cols)}")
        self._c_v = params.c_v
        self._neg_c_h = -params.c_h
        self._c_h = params.c_h
        self._limits = limits
        self.A_data = np.zeros(rows * cols)
        dense = self.A_data.reshape((rows, cols), order="F")
        dense[0, nv] = -1.0
        eye = np.eye(nv)
        for b in range(blocks):
            dense[1 + n + b * nv : 1 + n + (b + 1) * nv, :nv] = eye
        self.lower = np.empty(rows)
        self.upper = np.empty(rows)
        self.lower[0] = -np.inf
        self.upper[1 : 1 + n] = np.inf
        if velocity_bound is not None:
            self.lower[rows - nv :] = -velocity_bound
            self.upper[rows - nv :] = velocity_bound
        self._clf_row = dense[0, :nv]
        self._barrier_rows = dense[1 : 1 + n, :nv]
        self._cbf_lower = self.lower[1 : 1 + n]
        self._limit_lower = self.lower[1 + n : 1 + n + nv]
        self._limit_upper = self.upper[1 + n : 1 + n + nv]

    def fill(
        self,
        clf_gradient: FloatArray,
        clf_value: float,
        barrier_gradients: FloatArray,
        barrier_values: FloatArray,
        active: NDArray[np.bool_] | None = None,
        q: FloatArray | None = None,
    ) -> None:
        """Write one step's numbers into :attr:`A_data`, :attr:`lower` and :attr:`upper`.

        Overflows give infinite bounds without a warning only under
        ``np.errstate(over="ignore", invalid="ignore")`` (the descent loop runs under it).

        Args:
            clf_gradient: Joint-space gradient of ``U_attr``, (nv,).
            clf_value: ``U_attr``.
            barrier_gradients: Joint-space gradient of each ``d_i``, (n, nv).
            barrier_values: Each ``d_i`` [m], (n,).
            active: Barrier rows to enforce; the others get ``−inf`` lower bounds. All rows
                if ``None``.
            q: Configuration, (nv,); required with limit rows.
        """
        self._clf_row[:] = clf_gradient
        self.upper[0] = -self._c_v * clf_value
        self._barrier_rows[:] = barrier_gradients
        np.multiply(barrier_values, self._neg_c_h, out=self._cbf_lower)
        if active is not None and not active.all():
            np.copyto(self._cbf_lower, -np.inf, where=~active)
        if self._limits is not None:
            if q is None:
                raise ValueError("limit rows need the configuration q")
            lo, up = self._limits
            np.subtract(q, lo, out=self._limit_lower)
            np.multiply(self._limit_lower, self._neg_c_h, out=self._limit_lower)
            np.subtract(up, q, out=self._limit_upper)
            np.multiply(self._limit_upper, self._c_h, out=self._limit_upper)

    def data(self) -> QpData:
        """A copy of the current step's QP (later fills do not change it)."""
        return QpData(self.pattern, self.A_data.copy(), self.lower.copy(), self.upper.copy())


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
    builder = QpBuilder(
        clf_gradient.size,
        barrier_values.size,
        params,
        slack_weight,
        limits=None if limits is None else (limits[1], limits[2]),
        velocity_bound=velocity_bound,
        pattern=pattern,
    )
    with np.errstate(over="ignore", invalid="ignore"):
        builder.fill(
            clf_gradient,
            clf_value,
            barrier_gradients,
            barrier_values,
            active,
            None if limits is None else limits[0],
        )
    return builder.data()


@dataclass(frozen=True)
class QpSolution:
    """The outcome of one QP solve.

    Attributes:
        found: Whether OSQP reports the problem solved.
        status: OSQP's status text (e.g. ``solved``, ``primal infeasible``).
        velocity: Optimal joint velocity, (nv,); NaN when not found.
        slack: Optimal CLF slack ``δ``; NaN when not found.
        iterations: ADMM iterations used (of both solves when the tight one was needed).
        exact: Whether the first, loose solve's polished point was accepted; ``False`` when
            the tight solve gave the answer.
    """

    found: bool
    status: str
    velocity: FloatArray
    slack: float
    iterations: int
    exact: bool = False


class QpSolver:
    """An OSQP problem set up once and updated in place for every step.

    Args:
        initial: The QP of the first step; it fixes the sizes and the sparsity pattern.
    """

    def __init__(self, initial: QpData) -> None:
        self._pattern = initial.pattern
        self._nv = initial.q.size - 1
        self._data = initial
        self._solver: Any = None
        rows = initial.pattern.shape[0]
        self._lower = np.empty(rows)
        self._upper = np.empty(rows)
        self._gap = np.empty(rows)
        self._fast = _osqp_settings(OSQP_FAST_SETTINGS)
        self._retries = [
            _osqp_settings({**OSQP_FAST_SETTINGS, "eps_abs": eps, "eps_rel": eps})
            for eps in RETRY_TOLERANCES
        ]
        self._tight = _osqp_settings(OSQP_SETTINGS)

    def _failed(self, status: str, iterations: int = 0) -> QpSolution:
        return QpSolution(False, status, np.full(self._nv, np.nan), np.nan, iterations)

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
        d = self._data
        return self.solve_arrays(d.A_data, d.lower, d.upper)

    def solve_arrays(self, a_data: FloatArray, lower: FloatArray, upper: FloatArray) -> QpSolution:
        """Solve the QP with entries ``a_data`` and bounds ``lower``, ``upper``.

        The same as :meth:`solve` on arrays of the plan's pattern (as :class:`QpBuilder`
        fills them); OSQP copies them, so the caller may refill them afterwards.

        Args:
            a_data: Entries of A, column by column, (rows·(nv+1),).
            lower: Lower bounds, (rows,); ``−inf`` for none.
            upper: Upper bounds, (rows,); ``inf`` for none.
        """
        lo, up, gap = self._lower, self._upper, self._gap
        np.maximum(lower, -OSQP_INFTY, out=lo)
        np.minimum(upper, OSQP_INFTY, out=up)
        np.subtract(up, lo, out=gap)
        if not (gap.min() >= 0.0 and math.isfinite(a_data.sum())):
            problem = _invalid(a_data, lower, upper)
            if problem is not None:
                return self._failed(problem)
        solver = self._solver
        try:
            if solver is None:
                solver = self._solver = self._setup(a_data, lo, up, self._fast)
            elif solver.update_data_vec(None, lo, up) or solver.update_data_mat(
                None, None, a_data, None
            ):
                raise ValueError("OSQP rejected the updated data")
        except ValueError as exc:
            self._solver = None
            return self._failed(f"OSQP error {exc!r}")
        solver.solve()
        info = solver.info
        iterations = info.iter
        exact = _exact(info)
        if not exact:
            for settings in self._retries:
                solver.update_settings(settings)
                solver.solve()
                info = solver.info
                iterations += info.iter
                if _exact(info):
                    break
            else:
                # Warm starting found no exact point: a cold solve of a fresh problem, which
                # also replaces the warm-start state for the next steps.
                try:
                    solver = self._solver = self._setup(a_data, lo, up, self._tight)
                except ValueError as exc:
                    self._solver = None
                    return self._failed(f"OSQP error {exc!r}")
                solver.solve()
                info = solver.info
                iterations += info.iter
            solver.update_settings(self._fast)
            if info.status_val != _SOLVED:
                return self._failed(info.status, iterations)
        x = solver.solution.x
        return QpSolution(True, info.status, x[: self._nv], float(x[self._nv]), iterations, exact)

    def _setup(
        self, a_data: FloatArray, lower: FloatArray, upper: FloatArray, settings: Any
    ) -> Any:
        """A new OSQP problem with this plan's cost and pattern (raises ``ValueError``)."""
        p = self._pattern
        return osqp_ext.OSQPSolver(
            osqp_ext.CSC(p.osqp_p()), p.q, osqp_ext.CSC(p.osqp_a(a_data)), lower, upper,
            p.shape[0], p.shape[1], settings,
        )  # fmt: skip


def _exact(info: Any) -> bool:
    """Whether OSQP's last solve ended on a successfully polished point of tiny residuals."""
    return bool(
        info.status_val == _SOLVED
        and info.status_polish == _POLISH_SUCCESS
        and info.prim_res <= EXACT_RESIDUAL
        and info.dual_res <= EXACT_RESIDUAL
    )


def _invalid(a_data: FloatArray, lower: FloatArray, upper: FloatArray) -> str | None:
    """Why OSQP would reject a QP with these entries and bounds, or ``None``."""
    if not np.all(np.isfinite(a_data)):
        return "non-finite constraint matrix"
    if np.any(np.isnan(lower)) or np.any(np.isnan(upper)):
        return "NaN bound"
    bad = np.flatnonzero((lower > upper) | (lower == np.inf) | (upper == -np.inf))
    if bad.size:
        i = int(bad[0])
        return f"row {i} has no feasible value (l = {lower[i]:.4g}, u = {upper[i]:.4g})"
    return None


def invalid_data(data: QpData) -> str | None:
    """Why OSQP would reject ``data``, or ``None`` if it is well formed."""
    return _invalid(data.A_data, data.lower, data.upper)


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
        self._builder: QpBuilder | None = None

    def _fill(self, state: StepState) -> QpBuilder:
        """The plan's builder, filled with the QP at ``state``."""
        barrier = state.barrier
        builder = self._builder
        if builder is None:
            builder = QpBuilder(
                state.q.size,
                barrier.distance.size,
                self.params,
                self.slack_weight,
                limits=self.limits,
                velocity_bound=self.params.velocity_bound,
            )
            self._builder = builder
        builder.fill(
            state.tool.jacobian.T @ state.attractive.gradient,
            state.attractive.value,
            barrier.gradient,
            barrier.distance,
            barrier.active,
            state.q,
        )
        return builder

    def build(self, state: StepState) -> QpData:
        """The QP at ``state``.

        Rows: the CLF pulled back through the tool Jacobian, one per barrier (inactive ones
        unbounded), then the limit rows and the velocity bound rows.
        """
        with np.errstate(over="ignore", invalid="ignore"):
            return self._fill(state).data()

    def compute_control(self, state: StepState) -> Control:
        """Solve this step's QP; a failed solve yields a control with ``failure`` set.

        Runs inside the descent loop's ``np.errstate``; the QP's arrays are refilled in place.
        """
        builder = self._fill(state)
        solver = self._solver
        if solver is None:
            solver = self._solver = QpSolver(builder.data())
        sol = solver.solve_arrays(builder.A_data, builder.lower, builder.upper)
        if not sol.found:
            return Control(sol.velocity, failure=f"QP not solved: {sol.status}")
        return Control(sol.velocity, slack=sol.slack)

    def compiled_loop(self, problem: Problem, params: DescentParams) -> ToolLoop | None:
        """The compiled steps (same QP and solve scheme): tool protection, no limit rows."""
        if (
            self.limits is not None
            or self.params.velocity_bound is not None
            or not ToolLoop.applies(problem)
        ):
            return None
        return ToolLoop.clfcbf(problem, params.epsilon, params.tolerance, self._solve_scheme())

    def _solve_scheme(self) -> ClfCbfSolve:
        return ClfCbfSolve(
            c_v=self.params.c_v,
            c_h=self.params.c_h,
            slack_weight=self.slack_weight,
            fast_eps=float(OSQP_FAST_SETTINGS["eps_abs"]),  # type: ignore[arg-type]
            check_termination=int(OSQP_FAST_SETTINGS["check_termination"]),  # type: ignore[call-overload]
            retry_eps=RETRY_TOLERANCES,
            tight_eps=float(OSQP_SETTINGS["eps_abs"]),  # type: ignore[arg-type]
            max_iter=int(OSQP_SETTINGS["max_iter"]),  # type: ignore[call-overload]
            exact_residual=EXACT_RESIDUAL,
        )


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
