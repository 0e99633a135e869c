"""The CLF-CBF QP as a stack of row blocks.

With decision variable ``z = (u, δ)``, ``u`` the joint velocity::

    min  ||u||² + m δ²
    s.t. (Jᵀ∇U_attr)ᵀ u − δ ≤ −c_V U_attr                  (ClfRow, with slack δ)
         ∇h_iᵀ u ≥ −c_h h_i   for the protected rows i     (BarrierRows)
         −c_h (q − q_min) ≤ u ≤ c_h (q_max − q)            (JointLimitRows)
         −v_max ≤ u ≤ v_max                                (VelocityRows)

Each block says which entries of its rows are stored (:meth:`QpBlock.structure`, the plan's
sparsity pattern) and gives its rows from the step's :class:`QpInputs`
(:meth:`QpBlock.compute_rows`);
:class:`QpLayout` stacks blocks in order and :class:`QpBuilder` holds the plan's arrays,
refilled in place at every step. :func:`build_qp` gives one step's QP without solving it. The
compiled loops read the same blocks (their ``kind`` and numbers) and fill the same rows.

``h_i = d_i − margin`` is a protected row's barrier value. A plan with more protected rows than
:data:`BARRIER_SLOTS` (a whole arm with its self-collision pairs has hundreds) gives the QP that
many barrier rows and fills them, at every step, with the active rows of smallest ``h`` (in row
order); rows outside their influence distance are never enforced anyway, so the QP keeps its
size and the solver its speed.
"""

from __future__ import annotations

import functools
from abc import ABC, abstractmethod
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import ClassVar

import numpy as np
from numpy.typing import ArrayLike, NDArray

from planners.osqp_backend import QpData, QpPattern
from planners.params import ClfCbfParams

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]
IntArray = NDArray[np.int64]

BARRIER_SLOTS = 32
"""Largest number of barrier rows of a CLF-CBF QP (see the module's description)."""


def enforced_rows(h: FloatArray, active: BoolArray, slots: int) -> IntArray:
    """The rows a barrier block of ``slots`` rows enforces.

    Every active row if they fit, else the ``slots`` active rows of smallest ``h`` (ties by
    index), in row order.
    """
    rows = np.flatnonzero(active)
    if rows.size > slots:
        order = np.lexsort((rows, h[rows]))[:slots]
        rows = np.sort(rows[order])
    return rows.astype(np.int64)


@dataclass(frozen=True)
class QpInputs:
    """What a step's rows are computed from.

    Attributes:
        q: Configuration, (nv,).
        clf_gradient: Joint-space gradient of ``U_attr``, (nv,).
        clf_value: ``U_attr``.
        barrier_gradient: Joint-space gradient of each protected row ``h_i``, (n, nv).
        barrier_value: Each barrier value ``h_i = d_i − margin`` [m], (n,).
        active: Barrier rows to enforce, (n,); the others are left unbounded.
    """

    q: FloatArray
    clf_gradient: FloatArray
    clf_value: float
    barrier_gradient: FloatArray
    barrier_value: FloatArray
    active: BoolArray


@dataclass(frozen=True)
class Rows:
    """Writable views of one block's rows in the QP's arrays.

    Attributes:
        matrix: The block's rows of A over ``(u, δ)``, (rows, nv+1).
        lower: Their lower bounds, (rows,).
        upper: Their upper bounds, (rows,).
    """

    matrix: FloatArray
    lower: FloatArray
    upper: FloatArray


class QpBlock(ABC):
    """A block of rows of the QP.

    Attributes:
        kind: How the compiled loops name the block.
    """

    kind: ClassVar[str]

    @abstractmethod
    def n_rows(self, nv: int) -> int:
        """Number of rows over ``nv`` joint velocities."""

    @abstractmethod
    def structure(self, nv: int) -> BoolArray:
        """Which entries of its rows over ``(u, δ)`` are stored, (rows, nv+1)."""

    @abstractmethod
    def compute_constant(self, rows: Rows) -> None:
        """Write the entries that never change (once per plan)."""

    @abstractmethod
    def compute_rows(self, inputs: QpInputs, rows: Rows) -> None:
        """Write this step's entries and bounds."""


@dataclass(frozen=True)
class ClfRow(QpBlock):
    """The CLF row ``(Jᵀ∇U_attr)ᵀ u − δ ≤ −c_V U_attr``.

    Attributes:
        rate: ``c_V``.
    """

    rate: float
    kind: ClassVar[str] = "clf"

    def n_rows(self, nv: int) -> int:
        """One row."""
        return 1

    def structure(self, nv: int) -> BoolArray:
        """Every velocity and the slack."""
        return np.ones((1, nv + 1), dtype=bool)

    def compute_constant(self, rows: Rows) -> None:
        """The slack's ``−1`` and no lower bound."""
        rows.matrix[0, -1] = -1.0
        rows.lower[0] = -np.inf

    def compute_rows(self, inputs: QpInputs, rows: Rows) -> None:
        """The gradient row and its bound."""
        rows.matrix[0, :-1] = inputs.clf_gradient
        rows.upper[0] = -self.rate * inputs.clf_value


@dataclass(frozen=True)
class BarrierRows(QpBlock):
    """CBF rows ``∇h_iᵀ u ≥ −c_h h_i`` of the protected rows; inactive rows unbounded.

    With at most ``slots`` protected rows, row ``i`` of the block is protected row ``i``;
    with more, the block's rows hold the :func:`enforced_rows` of each step and the rest are
    zero and unbounded.

    Attributes:
        count: Number of protected rows, fixed for the plan.
        rate: ``c_h``.
        slots: Largest number of rows of the block.
    """

    count: int
    rate: float
    slots: int = BARRIER_SLOTS
    kind: ClassVar[str] = "barrier"

    @property
    def selects(self) -> bool:
        """Whether the block picks its rows among more protected rows than it has."""
        return self.count > self.slots

    def n_rows(self, nv: int) -> int:
        """One row per protected row, up to ``slots``."""
        return min(self.count, self.slots)

    def structure(self, nv: int) -> BoolArray:
        """Every velocity, not the slack."""
        out = np.ones((self.n_rows(nv), nv + 1), dtype=bool)
        out[:, nv] = False
        return out

    def compute_constant(self, rows: Rows) -> None:
        """No upper bound."""
        rows.upper[:] = np.inf

    def compute_rows(self, inputs: QpInputs, rows: Rows) -> None:
        """Each enforced row's gradient and bound."""
        if self.selects:
            picked = enforced_rows(inputs.barrier_value, inputs.active, self.slots)
            k = picked.size
            rows.matrix[:k, :-1] = inputs.barrier_gradient[picked]
            rows.matrix[k:, :-1] = 0.0
            np.multiply(inputs.barrier_value[picked], -self.rate, out=rows.lower[:k])
            rows.lower[k:] = -np.inf
            return
        rows.matrix[:, :-1] = inputs.barrier_gradient
        np.multiply(inputs.barrier_value, -self.rate, out=rows.lower)
        if not inputs.active.all():
            np.copyto(rows.lower, -np.inf, where=~inputs.active)


class JointRows(QpBlock):
    """A block of one row per joint over the identity on ``u`` (bounds on each velocity)."""

    def n_rows(self, nv: int) -> int:
        """One row per joint."""
        return nv

    def structure(self, nv: int) -> BoolArray:
        """The identity on ``u``."""
        return np.eye(nv, nv + 1, dtype=bool)

    def compute_constant(self, rows: Rows) -> None:
        """The identity on ``u``."""
        rows.matrix[:, :-1] = np.eye(rows.matrix.shape[0])


@dataclass(frozen=True)
class JointLimitRows(JointRows):
    """A CBF on each joint's position limits, ``−c_h (q − q_min) ≤ u ≤ c_h (q_max − q)``.

    Safe for ``ε · c_h ≤ 1``.

    Attributes:
        lower: Lower position limits, (nv,) [rad] or [m].
        upper: Upper position limits, (nv,) [rad] or [m].
        rate: ``c_h``.
    """

    lower: FloatArray
    upper: FloatArray
    rate: float
    kind: ClassVar[str] = "joint_limits"

    def compute_rows(self, inputs: QpInputs, rows: Rows) -> None:
        """The bounds at ``q``."""
        np.subtract(inputs.q, self.lower, out=rows.lower)
        np.multiply(rows.lower, -self.rate, out=rows.lower)
        np.subtract(self.upper, inputs.q, out=rows.upper)
        np.multiply(rows.upper, self.rate, out=rows.upper)


@dataclass(frozen=True)
class VelocityRows(JointRows):
    """A bound on each joint velocity, ``|u_i| ≤ v_max,i``.

    Attributes:
        bound: Per-joint bound, (nv,) [rad/s] or [m/s].
    """

    bound: FloatArray
    kind: ClassVar[str] = "velocity"

    @classmethod
    def create(cls, bound: float | ArrayLike, nv: int) -> VelocityRows:
        """Rows for one bound shared by every joint, or one per joint."""
        values = np.broadcast_to(np.asarray(bound, dtype=float), (nv,)).copy()
        values.setflags(write=False)
        return cls(values)

    def compute_constant(self, rows: Rows) -> None:
        """The identity on ``u`` and the bounds."""
        super().compute_constant(rows)
        rows.lower[:] = -self.bound
        rows.upper[:] = self.bound

    def compute_rows(self, inputs: QpInputs, rows: Rows) -> None:
        """Nothing changes from step to step."""


@dataclass(frozen=True)
class QpLayout:
    """The blocks of a plan's QP, in row order, over ``nv`` joint velocities and a slack.

    Attributes:
        nv: Number of joint velocities.
        blocks: The blocks, stacked in this order.
        slack_weight: ``m``, the slack's cost weight.
    """

    nv: int
    blocks: tuple[QpBlock, ...]
    slack_weight: float
    offsets: tuple[int, ...] = field(init=False)

    def __post_init__(self) -> None:
        starts = [0]
        for block in self.blocks:
            starts.append(starts[-1] + block.n_rows(self.nv))
        object.__setattr__(self, "offsets", tuple(starts))

    @property
    def n_rows(self) -> int:
        """Rows of the stacked QP."""
        return self.offsets[-1]

    @functools.cached_property
    def pattern(self) -> QpPattern:
        """The plan's fixed sizes, cost and sparsity pattern: the blocks' stored entries."""
        rows = [block.structure(self.nv) for block in self.blocks]
        structure = np.vstack(rows) if rows else np.zeros((0, self.nv + 1), dtype=bool)
        return QpPattern.create(structure, self.slack_weight)


class QpBuilder:
    """The arrays of a plan's QPs, allocated once and refilled in place at every step.

    The blocks write into a dense copy of A; :attr:`A_data` gathers the pattern's entries.

    Args:
        layout: The plan's blocks.
    """

    def __init__(self, layout: QpLayout) -> None:
        self.layout = layout
        self.pattern = layout.pattern
        rows, cols = self.pattern.shape
        self._dense = np.zeros(rows * cols)
        self.A_data = np.zeros(self.pattern.nnz)
        self.lower = np.zeros(rows)
        self.upper = np.zeros(rows)
        dense = self._dense.reshape((rows, cols), order="F")
        self._rows = [
            Rows(dense[a:b], self.lower[a:b], self.upper[a:b])
            for a, b in zip(layout.offsets, layout.offsets[1:], strict=False)
        ]
        for block, view in zip(layout.blocks, self._rows, strict=True):
            block.compute_constant(view)
        np.take(self._dense, self.pattern.flat, out=self.A_data)

    def fill(self, inputs: QpInputs) -> None:
        """Write one step's numbers into :attr:`A_data`, :attr:`lower` and :attr:`upper`.

        Overflows (a huge potential) give infinite bounds without a warning.
        """
        with np.errstate(over="ignore", invalid="ignore"):
            for block, view in zip(self.layout.blocks, self._rows, strict=True):
                block.compute_rows(inputs, view)
        np.take(self._dense, self.pattern.flat, out=self.A_data)

    def data(self) -> QpData:
        """A copy of the current step's QP (later fills do not change it)."""
        return QpData(self.pattern, self.A_data.copy(), self.lower.copy(), self.upper.copy())


def clfcbf_layout(
    nv: int,
    n_barriers: int,
    c_v: float,
    c_h: float,
    slack_weight: float,
    *,
    limits: tuple[FloatArray, FloatArray] | None = None,
    velocity_bound: float | Sequence[float] | None = None,
) -> QpLayout:
    """The CLF-CBF planner's layout: the CLF, the barriers, then limit and velocity rows.

    Args:
        nv: Number of joint velocities.
        n_barriers: Number of protected distances.
        c_v: CLF rate ``c_V``.
        c_h: CBF rate ``c_h`` (barriers and joint limits).
        slack_weight: ``m``.
        limits: Joint position limits ``(lower, upper)``, each (nv,), or ``None``.
        velocity_bound: ``|u_i| ≤ velocity_bound`` [rad/s] (one value or one per joint), or
            ``None``.
    """
    return _clfcbf_layout(
        nv,
        n_barriers,
        float(c_v),
        float(c_h),
        float(slack_weight),
        None if limits is None else (tuple(limits[0].tolist()), tuple(limits[1].tolist())),
        None if velocity_bound is None else tuple(np.broadcast_to(velocity_bound, (nv,)).tolist()),
    )


@functools.lru_cache(maxsize=64)
def _clfcbf_layout(
    nv: int,
    n_barriers: int,
    c_v: float,
    c_h: float,
    slack_weight: float,
    limits: tuple[tuple[float, ...], tuple[float, ...]] | None,
    velocity_bound: tuple[float, ...] | None,
) -> QpLayout:
    """:func:`clfcbf_layout` of hashable values, kept (with its pattern) for the next plans."""
    blocks: list[QpBlock] = [ClfRow(c_v), BarrierRows(n_barriers, c_h)]
    if limits is not None:
        lower, upper = (np.array(side, dtype=float) for side in limits)
        lower.setflags(write=False)
        upper.setflags(write=False)
        blocks.append(JointLimitRows(lower, upper, c_h))
    if velocity_bound is not None:
        blocks.append(VelocityRows.create(velocity_bound, nv))
    return QpLayout(nv, tuple(blocks), slack_weight)


def build_qp(
    clf_gradient: FloatArray,
    clf_value: float,
    barrier_gradients: FloatArray,
    barrier_values: FloatArray,
    params: ClfCbfParams,
    slack_weight: float,
    *,
    active: BoolArray | None = None,
    limits: tuple[FloatArray, FloatArray, FloatArray] | None = None,
    velocity_bound: float | None = None,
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
    """
    nv = clf_gradient.size
    layout = clfcbf_layout(
        nv,
        barrier_values.size,
        params.c_v,
        params.c_h,
        slack_weight,
        limits=None if limits is None else (limits[1], limits[2]),
        velocity_bound=velocity_bound,
    )
    builder = QpBuilder(layout)
    q = np.zeros(nv) if limits is None else np.asarray(limits[0], dtype=float)
    builder.fill(
        QpInputs(
            q,
            clf_gradient,
            clf_value,
            barrier_gradients,
            barrier_values,
            np.ones(barrier_values.size, dtype=bool) if active is None else active,
        )
    )
    return builder.data()
