"""The CBF safety filter: the joint velocity closest to a reference that keeps the robot clear.

At a configuration ``q``, with reference velocity ``u_ref``, the filter solves::

    min  ||u − u_ref||²
    s.t. ∇h_iᵀ u ≥ −c_h (h_i − b)   for the protected rows i     (BarrierRows)
         −c_h (q − q_min) ≤ u ≤ c_h (q_max − q)                  (JointLimitRows)
         −v_max ≤ u ≤ v_max                                      (VelocityRows)

with ``h_i = d_i − margin`` and ``b`` the barrier buffer of :mod:`planners.protection`; ``c_h``
is a rate [1/s] here (a continuous-time CBF). The rows are the CLF-CBF planner's blocks
(:mod:`planners.qp`) without the CLF row, and the QP is solved by the same OSQP scheme in the
shifted variable ``w = u − u_ref`` (``min ||w||²``, bounds moved by ``A u_ref``), so no linear
cost is needed. When ``u_ref`` itself satisfies every row it is the answer, and no QP is solved.
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import StrEnum
from importlib import import_module
from typing import Any

import coal  # noqa: F401  (loads libcoal before the extension that links it)
import numpy as np
import pinocchio  # noqa: F401  (loads libpinocchio and Boost.Python, likewise)
from numpy.typing import NDArray

from planners.compiled import FieldSpec, StepRule
from planners.exceptions import InvalidParameterError
from planners.osqp_backend import DEFAULT_SCHEME, QpData, QpSolver, SolveScheme
from planners.params import DEFAULT_CBF_RATE as DEFAULT_CBF_RATE
from planners.protection import Protect, Protection, barrier_buffer, protection_for
from planners.qp import (
    BarrierRows,
    JointLimitRows,
    QpBuilder,
    QpInputs,
    QpLayout,
    VelocityRows,
    enforced_rows,
)
from planners.world import World
from robots import KinematicState, Robot

_native: Any = import_module("planners._native")
"""The compiled extension (loaded after coal and Pinocchio, whose libraries it links)."""

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]

BINDING_TOLERANCE = 1e-7
"""A row whose value is this close to a finite bound (relative to 1 + |bound|) binds."""
DAMPING = 1e-3
"""Damping of the least-squares map from a tool velocity to a joint velocity [-]."""


class FilterStatus(StrEnum):
    """What the filter did to the reference."""

    OK = "ok"
    """The reference keeps every row: it is the answer, unchanged."""
    MODIFIED = "modified"
    """The reference broke a row: the answer is the closest velocity that keeps them all."""
    INFEASIBLE = "infeasible"
    """No velocity keeps every row (or the QP failed): the answer is zero velocity."""


class RowKind(StrEnum):
    """What a filter row protects."""

    OBSTACLE = "obstacle"
    SELF = "self"
    JOINT_LIMIT = "joint_limit"
    VELOCITY = "velocity"


@dataclass(frozen=True)
class FilterRow:
    """A row of the filter that binds at the answer.

    Attributes:
        kind: Obstacle pair, self pair, joint position limit or joint velocity bound.
        label: ``body / obstacle``, ``body / body``, or ``joint lower|upper``.
        h: The row's barrier value: ``d − margin`` [m] for a pair, the distance to the joint
            limit [rad] or [m], or the velocity bound's room ``v_max − |u|`` (0 when binding).
    """

    kind: RowKind
    label: str
    h: float


@dataclass(frozen=True)
class FilterQp:
    """One configuration's filter QP, built and not solved.

    Attributes:
        q: The configuration, (nv,).
        qdot_ref: The reference joint velocity, (nv,).
        data: The QP over ``(u, δ)`` in the unshifted variable (``δ`` appears in no row).
        barrier_rows: The protected rows the barrier block holds, in its row order (its
            other rows, if any, are empty and unbounded).
        h: Every protected row's barrier value ``d − margin``, (n,) [m].
        columns: The column of each stored entry of ``data``'s matrix.
    """

    q: FloatArray
    qdot_ref: FloatArray
    data: QpData
    barrier_rows: IntArray
    h: FloatArray
    columns: IntArray

    @property
    def matrix(self) -> FloatArray:
        """The rows over ``u`` as a dense matrix, (rows, nv)."""
        dense: FloatArray = self.data.A.toarray()[:, : self.q.size]
        return dense

    def values(self, u: FloatArray) -> FloatArray:
        """Each row's value ``A u``, (rows,)."""
        p = self.data.pattern
        z = np.append(u, 0.0)
        out = np.bincount(
            p.indices, weights=self.data.A_data * z[self.columns], minlength=p.shape[0]
        )
        return out.astype(np.float64, copy=False)


@dataclass(frozen=True)
class _CompiledOut:
    """The arrays the compiled filter writes (see ``ClfCbfLoop.filter``), reused per call."""

    qdot: FloatArray
    h: FloatArray
    held: IntArray
    values: FloatArray
    lower: FloatArray
    upper: FloatArray
    a_data: FloatArray

    @classmethod
    def create(cls, layout: QpLayout, n_rows: int, nv: int) -> _CompiledOut:
        """Arrays for a layout's QP over ``n_rows`` protected rows."""
        rows = layout.n_rows
        held = layout.blocks[0].n_rows(nv)  # the barrier block
        return cls(
            np.zeros(nv), np.zeros(n_rows), np.zeros(held, dtype=np.int64), np.zeros(rows),
            np.zeros(rows), np.zeros(rows), np.zeros(layout.pattern.nnz),
        )  # fmt: skip


@dataclass(frozen=True)
class FilterResult:
    """The filter's answer at one configuration.

    Attributes:
        status: ``ok``, ``modified`` or ``infeasible``.
        qdot: The safe joint velocity, (nv,) [rad/s] or [m/s]; zero when infeasible.
        qdot_ref: The reference it is closest to, (nv,).
        active: The rows that bind at ``qdot``, in row order.
        h_min: Smallest barrier value ``d − margin`` over the protected rows [m] (``inf``
            without rows).
        closest: The protected row of ``h_min`` (``""`` without rows).
        reason: One sentence on the outcome.
        iterations: OSQP's iterations (0 when the reference was kept without a solve).
    """

    status: FilterStatus
    qdot: FloatArray
    qdot_ref: FloatArray
    active: tuple[FilterRow, ...]
    h_min: float
    closest: str
    reason: str
    iterations: int = 0


class SafetyFilter:
    """The filter of one robot in one world, with its rows built once.

    Args:
        robot: The robot (its model, data and geometry); the filter updates its kinematics.
        world: The obstacles.
        protect: What is kept clear (``body``: every collision body; ``tool``: the tool point).
        margin: Clearance margin [m], >= 0.
        self_collision: Keep the robot's own bodies apart (whole-body protection only).
        cbf_rate: ``c_h`` [1/s], > 0.
        velocity_limits: Per-joint bound ``v_max`` [rad/s] or [m/s], (nv,), > 0; the URDF's
            if ``None``.
        scheme: How the QP is solved.

    Raises:
        InvalidParameterError: A rate, limit or robot the filter cannot use (the error names
            the field).
        NoCollisionBodiesError: Whole-body protection of a robot without collision geometry.
    """

    def __init__(
        self,
        robot: Robot,
        world: World,
        *,
        protect: Protect = Protect.BODY,
        margin: float = 0.0,
        self_collision: bool = False,
        cbf_rate: float = DEFAULT_CBF_RATE,
        velocity_limits: FloatArray | None = None,
        scheme: SolveScheme = DEFAULT_SCHEME,
    ) -> None:
        if robot.nq != robot.nv:
            raise InvalidParameterError(
                "robot", robot.name, "a robot whose configuration and velocity have one size"
            )
        if not (np.isfinite(cbf_rate) and cbf_rate > 0.0):
            raise InvalidParameterError("cbf_rate", cbf_rate, "a finite number > 0 [1/s]")
        bound = np.array(
            robot.velocity_limits if velocity_limits is None else velocity_limits, dtype=float
        )
        if bound.shape != (robot.nv,) or not np.all(np.isfinite(bound) & (bound > 0.0)):
            raise InvalidParameterError(
                "velocity_limits", bound.tolist(), f"{robot.nv} finite numbers > 0 [rad/s]"
            )
        self.robot = robot
        self.world = world
        self.margin = margin
        self.cbf_rate = float(cbf_rate)
        self.velocity_limits = bound
        self.protection: Protection = protection_for(
            robot, world, protect, margin, self_collision and protect is Protect.BODY
        )
        self.buffer = barrier_buffer(margin)
        self._barriers = BarrierRows(self.protection.n_rows, self.cbf_rate)
        self.layout = QpLayout(
            robot.nv,
            (
                self._barriers,
                JointLimitRows(robot.lower_limits, robot.upper_limits, self.cbf_rate),
                VelocityRows.create(bound, robot.nv),
            ),
            slack_weight=1.0,
        )
        self._builder = QpBuilder(self.layout)
        self._solver = QpSolver(self.layout.pattern, scheme)
        pattern = self.layout.pattern
        self._columns = np.repeat(np.arange(pattern.shape[1]), np.diff(pattern.indptr))
        self._all_rows = np.arange(self.protection.n_rows, dtype=np.int64)
        spec = FieldSpec.of_rows(robot, world, self.protection, margin, self.buffer)
        self._native = _native.ClfCbfLoop(spec, StepRule(1.0, 0.0), self.layout, pattern, scheme)
        self._out = _CompiledOut.create(self.layout, self.protection.n_rows, robot.nv)

    def reference(
        self, q: FloatArray, qdot_ref: FloatArray | None = None, tool: FloatArray | None = None
    ) -> FloatArray:
        """The reference joint velocity: ``qdot_ref``, or the map of a tool velocity.

        A tool velocity of 3 values [m/s] (the tool point's) or 6 (linear [m/s], then angular
        [rad/s], world axes) becomes ``Jᵀ (J Jᵀ + λ² I)⁻¹ v`` with ``λ`` :data:`DAMPING`.
        """
        return self._reference(self.robot.kinematics(np.asarray(q, dtype=float)), qdot_ref, tool)

    def _reference(
        self, state: KinematicState, qdot_ref: FloatArray | None, tool: FloatArray | None
    ) -> FloatArray:
        if qdot_ref is not None:
            return np.asarray(qdot_ref, dtype=float)
        if tool is None:
            raise InvalidParameterError("qdot_ref", None, "given, or a tool velocity instead")
        v = np.asarray(tool, dtype=float)
        jac = self.robot.tool_twist_jacobian(state)[: v.size]
        gram = jac @ jac.T + DAMPING**2 * np.eye(v.size)
        out: FloatArray = jac.T @ np.linalg.solve(gram, v)
        return out

    def build(self, q: FloatArray, qdot_ref: FloatArray) -> FilterQp:
        """The QP at ``q`` for ``qdot_ref``, without solving it."""
        return self._build(self.robot.kinematics(np.asarray(q, dtype=float)), qdot_ref)

    def _build(self, state: KinematicState, qdot_ref: FloatArray) -> FilterQp:
        barrier = self.protection.barrier(state)
        h = barrier.h
        aimed = h if self.buffer == 0.0 else h - self.buffer
        q = state.q
        self._builder.fill(
            QpInputs(q, np.zeros(q.size), 0.0, barrier.gradient, aimed, barrier.active)
        )
        held = (
            enforced_rows(aimed, barrier.active, self._barriers.slots)
            if self._barriers.selects
            else self._all_rows
        )
        ref = np.asarray(qdot_ref, dtype=float)
        return FilterQp(q, ref, self._builder.data(), held, h, self._columns)

    def row(self, qp: FilterQp, i: int) -> tuple[RowKind, str]:
        """Row ``i`` of ``qp``: its kind and label (``""`` for an empty barrier row)."""
        n_block = self._barriers.n_rows(qp.q.size)
        if i < n_block:
            if i >= qp.barrier_rows.size:
                return RowKind.OBSTACLE, ""
            row = int(qp.barrier_rows[i])
            kind = RowKind.SELF if self.protection.is_self(row) else RowKind.OBSTACLE
            return kind, self.protection.label(row)
        j = i - n_block
        nv = qp.q.size
        name = self.robot.joint_names[j % nv]
        return (
            (RowKind.JOINT_LIMIT, f"{name} limit")
            if j < nv
            else (RowKind.VELOCITY, f"{name} velocity")
        )

    def solve(self, qp: FilterQp) -> FilterResult:
        """The filter's answer to ``qp``."""
        ref = qp.qdot_ref
        data = qp.data
        shift = qp.values(ref)
        with np.errstate(invalid="ignore"):
            keeps = bool(np.all((shift >= data.lower) & (shift <= data.upper)))
        if keeps:
            return self._unmodified(ref, qp.h, None, 0)
        sol = self._solver.solve_arrays(data.A_data, data.lower - shift, data.upper - shift)
        if sol.velocity is None:
            return self._unmodified(ref, qp.h, sol.status, sol.iterations)
        return self._modified(qp, ref + sol.velocity, sol.iterations)

    def _unmodified(
        self, ref: FloatArray, h: FloatArray, failure: str | None, iterations: int
    ) -> FilterResult:
        """The reference kept (``failure`` is ``None``), or zero velocity when no QP answer.

        Args:
            ref: The reference velocity.
            h: The barrier values.
            failure: The QP's status when it found no velocity, else ``None``.
            iterations: The QP's iterations.
        """
        h_min, closest = self._closest(h)
        if failure is None:
            why = "the reference keeps every row"
            return FilterResult(FilterStatus.OK, ref.copy(), ref, (), h_min, closest, why)
        why = f"no velocity keeps every row ({failure}): zero velocity"
        zero = np.zeros(ref.size)
        return FilterResult(FilterStatus.INFEASIBLE, zero, ref, (), h_min, closest, why, iterations)

    def _modified(
        self, qp: FilterQp, qdot: FloatArray, iterations: int, values: FloatArray | None = None
    ) -> FilterResult:
        """The answer ``qdot`` that differs from the reference, with the rows that bind.

        ``values`` are the rows' values at ``qdot`` if known (computed from ``qp`` if not).
        """
        h_min, closest = self._closest(qp.h)
        active = self._binding(qp, qdot, qp.values(qdot) if values is None else values)
        names = ", ".join(row.label for row in active[:3]) + (" …" if len(active) > 3 else "")
        why = f"{len(active)} row{'s' if len(active) != 1 else ''} bind: {names}"
        return FilterResult(
            FilterStatus.MODIFIED, qdot, qp.qdot_ref, active, h_min, closest, why, iterations
        )

    def compute(
        self, q: FloatArray, qdot_ref: FloatArray | None = None, tool: FloatArray | None = None
    ) -> FilterResult:
        """The safe velocity at ``q`` closest to ``qdot_ref`` (or to a tool velocity's map).

        The same rows and QP as :meth:`build` and :meth:`solve`, built and solved in compiled
        code (``planners._native``) on the robot's own model and the same coal objects.
        """
        q = np.ascontiguousarray(q, dtype=np.float64)
        if qdot_ref is None:
            ref = self._reference(self.robot.kinematics(q), None, tool)
        else:
            ref = np.asarray(qdot_ref, dtype=np.float64)
        ref = np.ascontiguousarray(ref)
        out = self._out
        try:
            code, iterations, status = self._native.filter(q, ref, out)
        finally:
            self.robot.data_changed()
        if code == 1:
            held = out.held[out.held >= 0] if self._barriers.selects else self._all_rows
            qp = FilterQp(
                q, ref, QpData(self.layout.pattern, out.a_data.copy(), out.lower.copy(),
                out.upper.copy()), held.copy(), out.h.copy(), self._columns,
            )  # fmt: skip
            return self._modified(qp, out.qdot.copy(), iterations, out.values)
        return self._unmodified(ref, out.h, None if code == 0 else status, iterations)

    def _closest(self, h: FloatArray) -> tuple[float, str]:
        """The smallest of the barrier values ``h`` and its row's label."""
        if not h.size:
            return float("inf"), ""
        row = int(np.argmin(h))
        return float(h[row]), self.protection.label(row)

    def _binding(self, qp: FilterQp, qdot: FloatArray, values: FloatArray) -> tuple[FilterRow, ...]:
        """The rows at a finite bound at ``qdot``, where the rows' values are ``values``."""
        lower, upper = qp.data.lower, qp.data.upper
        with np.errstate(invalid="ignore"):
            low = np.isfinite(lower) & (values - lower <= BINDING_TOLERANCE * (1 + np.abs(lower)))
            high = np.isfinite(upper) & (upper - values <= BINDING_TOLERANCE * (1 + np.abs(upper)))
        n_block = self._barriers.n_rows(qp.q.size)
        nv = qp.q.size
        out = []
        for i in np.flatnonzero(low | high).tolist():
            kind, label = self.row(qp, i)
            if i < n_block:
                h = float(qp.h[qp.barrier_rows[i]])
            elif kind is RowKind.JOINT_LIMIT:
                j = i - n_block
                lo = bool(low[i])
                h = float(
                    qp.q[j] - self.robot.lower_limits[j]
                    if lo
                    else self.robot.upper_limits[j] - qp.q[j]
                )
                label = f"{label} ({'lower' if lo else 'upper'})"
            else:
                h = float(self.velocity_limits[(i - n_block) % nv] - abs(qdot[(i - n_block) % nv]))
            out.append(FilterRow(kind, label, h))
        return tuple(out)
