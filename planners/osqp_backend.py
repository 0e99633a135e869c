"""The QP backend: OSQP set up once per plan, updated every step, with one solve scheme.

A QP here is ``min ½ zᵀPz  s.t.  l ≤ Az ≤ u`` with ``P`` diagonal and ``A`` of a sparsity
pattern fixed for the plan, so that a step only fills numbers (:class:`QpPattern`).

Each step is solved with loose ADMM tolerances and polished: the polished point solves the
KKT system of the guessed active set, so it is accepted only when OSQP reports the polish
successful and its primal and dual residuals are below ``exact_residual`` (the cost is strictly
convex, so such a point is the unique optimum). Otherwise the step is solved again, warm
started, with each of the tighter ``retry_eps``, and if no polished point passes either, by a
fresh problem with ``tight_eps`` (a cold solve, as with a new OSQP problem per step).

The scheme is described once (:class:`SolveScheme`) and run once, in compiled code
(``include/armplan/osqp_qp.hpp``, OSQP's C API from the library the ``osqp`` package loaded),
by :class:`QpSolver` for the Python loop and by the compiled loops of
:mod:`planners.compiled` for theirs.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property
from importlib import import_module
from typing import Any, Final

import coal  # noqa: F401  (loads libcoal before the extension that links it)
import numpy as np
import osqp.ext_builtin as osqp_ext
import pinocchio  # noqa: F401  (loads libpinocchio and Boost.Python, likewise)
import scipy.sparse as sp
from numpy.typing import NDArray

_native: Any = import_module("planners._native")
"""The compiled extension (loaded after coal and Pinocchio, whose libraries it links)."""


FloatArray = NDArray[np.float64]
IndexArray = NDArray[np.int64]

OSQP_INFTY = float(osqp_ext.OSQP_INFTY)
"""OSQP's infinity: bounds beyond it are clipped to it, as OSQP's Python interface does."""


@dataclass(frozen=True)
class SolveScheme:
    """How every QP step is solved (see the module's description).

    Attributes:
        fast_eps: ``eps_abs`` = ``eps_rel`` of every step's first, polished solve.
        check_termination: OSQP's termination check interval of the loose solves.
        retry_eps: Tolerances of the warm retries after a rejected polished point.
        tight_eps: Tolerance of the fresh problem solved when no retry is exact.
        max_iter: OSQP's iteration cap of every solve.
        scaling: OSQP's number of Ruiz equilibration iterations (its default, 10).
        exact_residual: Largest primal and dual residual (∞-norm, unscaled) of an accepted
            polished point.
    """

    fast_eps: float = 1e-1
    check_termination: int = 3
    retry_eps: tuple[float, ...] = (1e-3, 1e-5, 1e-9)
    tight_eps: float = 1e-9
    max_iter: int = 20000
    exact_residual: float = 1e-9
    scaling: int = 10

    @property
    def library(self) -> str:
        """Path of the OSQP extension whose C API runs the scheme."""
        if osqp_ext.OSQP_USE_FLOAT or osqp_ext.OSQP_USE_LONG:
            raise RuntimeError(
                "the loaded OSQP is not built with double values and int indices, the layout "
                "armplan's QP solver reads; install the osqp wheel from PyPI"
            )
        return str(osqp_ext.__file__)

    @property
    def infinity(self) -> float:
        """OSQP's infinity."""
        return OSQP_INFTY


DEFAULT_SCHEME: Final[SolveScheme] = SolveScheme()
"""The scheme of every plan."""


@dataclass(frozen=True)
class QpPattern:
    """What stays fixed in a plan's QPs: sizes, the cost and the sparsity pattern of A.

    Attributes:
        cost: Diagonal of the cost matrix, ``(2, …, 2, 2m)``, (nv+1,).
        indices: CSC row indices of A's stored entries.
        indptr: CSC column pointers of A.
        shape: Shape of A, (rows, nv+1).
    """

    cost: FloatArray
    indices: IndexArray
    indptr: IndexArray
    shape: tuple[int, int]

    @classmethod
    def create(cls, structure: NDArray[np.bool_], slack_weight: float) -> QpPattern:
        """The pattern whose stored entries are ``structure``'s.

        Args:
            structure: Which entries of A are stored, (rows, nv+1): ``nv`` velocities, a slack.
            slack_weight: ``m``, the slack's cost weight.
        """
        rows, cols = structure.shape
        cost = np.full(cols, 2.0)
        cost[cols - 1] = 2.0 * slack_weight
        flat = np.flatnonzero(structure.ravel(order="F"))
        indptr = np.zeros(cols + 1, dtype=np.int64)
        np.cumsum(structure.sum(axis=0), out=indptr[1:])
        return cls(cost, (flat % max(rows, 1)).astype(np.int64), indptr, (rows, cols))

    @property
    def nnz(self) -> int:
        """Number of stored entries of A."""
        return int(self.indices.size)

    @cached_property
    def flat(self) -> IndexArray:
        """Positions of the stored entries in A's column-major (Fortran) flattening."""
        cols = np.repeat(np.arange(self.shape[1]), np.diff(self.indptr))
        return cols * self.shape[0] + self.indices

    @property
    def q(self) -> FloatArray:
        """Linear cost (zero), (nv+1,)."""
        return np.zeros(self.shape[1])

    @cached_property
    def P(self) -> sp.csc_matrix:  # noqa: N802 (OSQP's notation)
        """Cost matrix, ``diag(cost)``, (nv+1, nv+1) CSC."""
        return sp.csc_matrix(sp.diags(self.cost))


@dataclass(frozen=True)
class QpData:
    """One step's QP ``min ½ zᵀPz + qᵀz  s.t.  l ≤ Az ≤ u`` in OSQP's form.

    Attributes:
        pattern: The plan's fixed sizes, cost and sparsity pattern.
        A_data: A's stored entries, column by column (the pattern's order).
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
        """Constraint matrix as CSC (the pattern's entries)."""
        p = self.pattern
        return sp.csc_matrix((self.A_data, p.indices, p.indptr), shape=p.shape)


@dataclass(frozen=True)
class QpSolution:
    """The outcome of one QP solve.

    Attributes:
        found: Whether OSQP reports the problem solved.
        status: OSQP's status text (e.g. ``solved``, ``primal infeasible``), or why the data
            could not be passed to OSQP.
        velocity: Optimal joint velocity, (nv,); ``None`` when not found.
        slack: Optimal CLF slack ``δ``; ``None`` when not found.
        iterations: ADMM iterations of every solve of the step.
        exact: Whether the first, loose solve's polished point was accepted.
    """

    found: bool
    status: str
    velocity: FloatArray | None
    slack: float | None
    iterations: int
    exact: bool = False


class QpSolver:
    """An OSQP problem of one pattern, set up on the first solve and updated afterwards.

    Args:
        pattern: The plan's pattern (or a first QP, whose pattern is taken).
        scheme: The solve scheme.
    """

    def __init__(self, pattern: QpPattern | QpData, scheme: SolveScheme = DEFAULT_SCHEME) -> None:
        self.pattern = pattern.pattern if isinstance(pattern, QpData) else pattern
        self.scheme = scheme
        self._native = _native.OsqpQp(self.pattern, scheme)
        self._x = np.empty(self.pattern.shape[1])

    @property
    def compiled(self) -> object:
        """The compiled problem (what the compiled loops solve with)."""
        return self._native

    def solve(self, data: QpData) -> QpSolution:
        """Solve ``data`` (a QP of this solver's pattern)."""
        return self.solve_arrays(data.A_data, data.lower, data.upper)

    def solve_arrays(self, a_data: FloatArray, lower: FloatArray, upper: FloatArray) -> QpSolution:
        """Solve the QP with entries ``a_data`` and bounds ``lower``, ``upper``.

        Data that OSQP would reject (non-finite entries, a lower bound above its upper bound)
        is reported as a failed solve, never passed on; OSQP copies the arrays, so the caller
        may refill them afterwards.

        Args:
            a_data: A's stored entries, in the pattern's order, (nnz,).
            lower: Lower bounds, (rows,); ``−inf`` for none.
            upper: Upper bounds, (rows,); ``inf`` for none.
        """
        out = self._native.solve(a_data, lower, upper, self._x)
        if out.invalid:
            why = _invalid(a_data, lower, upper) or "invalid data"
            return QpSolution(False, why, None, None, 0)
        if not out.found:
            return QpSolution(False, out.status, None, None, out.iterations)
        nv = self._x.size - 1
        x = self._x.copy()
        return QpSolution(True, out.status, x[:nv], float(x[nv]), out.iterations, out.exact)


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
