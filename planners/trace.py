"""The safety trace of a finished plan: per point, what the controller saw and what held it.

A trace is computed from the plan's own path, after the plan (a plan with a trace is the same
plan): every point is evaluated again (kinematics, barrier rows, potentials) and, for the
CLF-CBF planner, its QP is built again and checked against the step actually taken,
``u_k = (q_{k+1} − q_k) / ε`` with the slack ``δ_k`` of the path. Arrays, one row per point
(the last point took no step: none of its rows is tight):

- ``clf_value`` ``V`` (the attractive potential), ``slack`` ``δ`` (NaN for the gradient
  planner), ``min_barrier`` (smallest ``h = d − margin``);
- ``rows`` / ``rows_h`` / ``rows_tight``: the barrier rows the QP enforced at the step (the
  gradient planner: the rows inside their influence, that repel), by index into
  ``row_labels``, with their ``h`` and whether the row was tight (at its bound within
  :data:`TIGHT`), padded with −1 / NaN / false;
- ``joint_limits`` / ``velocity_limits``: per joint, −1 at the lower bound, +1 at the upper;
- gradient planner: ``attractive_gradient`` and ``repulsive_gradient`` in joint space.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray

from planners.descent import StepState, evaluate
from planners.problem import Problem
from planners.qp import BARRIER_SLOTS, BarrierRows, JointLimitRows, VelocityRows, enforced_rows
from planners.result import PlanResult

if TYPE_CHECKING:  # the controller's module defines the planner, which imports this one
    from planners.clfcbf import ClfCbfController

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]

TIGHT = 1e-5
"""A row is tight when ``|A z − bound| ≤ TIGHT (1 + |bound|)`` [-]."""


@dataclass(frozen=True)
class SafetyTrace:
    """Per point of a plan: ``V``, ``δ``, the smallest barrier value and the rows that held.

    Attributes:
        clf_value: ``V`` per point, (N,).
        slack: ``δ`` per point, (N,) (NaN without a CLF).
        min_barrier: Smallest ``h`` per point, (N,) [m].
        rows: Barrier rows per step, (N, K), −1 padded.
        rows_h: Their ``h``, (N, K) [m], NaN padded.
        rows_tight: Whether each was at its bound, (N, K).
        row_labels: The label of every barrier row (``body / obstacle``, ``body / body``).
        joint_limits: Per joint, −1 / +1 at its lower / upper limit row's bound, (N, nv).
        velocity_limits: Per joint, −1 / +1 at its velocity bound, (N, nv).
        attractive_gradient: Joint-space gradient of ``U_attr`` (gradient planner), (N, nv).
        repulsive_gradient: Its repulsive part ``α ∇U_rep`` (gradient planner), (N, nv).
    """

    clf_value: FloatArray
    slack: FloatArray
    min_barrier: FloatArray
    rows: IntArray
    rows_h: FloatArray
    rows_tight: NDArray[np.bool_]
    row_labels: tuple[str, ...]
    joint_limits: NDArray[np.int8]
    velocity_limits: NDArray[np.int8]
    attractive_gradient: FloatArray | None = None
    repulsive_gradient: FloatArray | None = None


def _rows(
    picked: list[tuple[IntArray, FloatArray, NDArray[np.bool_]]],
) -> tuple[IntArray, FloatArray, NDArray[np.bool_]]:
    """Per-step row lists stacked into padded arrays."""
    width = max((r.size for r, _, _ in picked), default=0)
    n = len(picked)
    rows = np.full((n, width), -1, dtype=np.int64)
    hs = np.full((n, width), np.nan)
    tight = np.zeros((n, width), dtype=bool)
    for k, (r, h, t) in enumerate(picked):
        rows[k, : r.size], hs[k, : r.size], tight[k, : r.size] = r, h, t
    return rows, hs, tight


def _states(problem: Problem, result: PlanResult) -> list[StepState]:
    potential = problem.total_potential()
    return [evaluate(problem, potential, np.array(q, dtype=float)) for q in result.path]


def _min_barrier(states: list[StepState]) -> FloatArray:
    """Smallest ``h`` per point [m] (``inf`` without rows)."""
    return np.array([float(s.barrier.h.min()) if s.barrier.h.size else np.inf for s in states])


def _labels(problem: Problem) -> tuple[str, ...]:
    protection = problem.protection
    return tuple(protection.label(i) for i in range(protection.n_rows))


def trace_clfcbf(
    problem: Problem, controller: ClfCbfController, result: PlanResult, epsilon: float
) -> SafetyTrace:
    """The trace of a CLF-CBF plan of ``problem`` (the planner's own problem and controller)."""
    states = _states(problem, result)
    n, nv = len(states), problem.robot.nv
    slack = np.full(n, np.nan) if result.slack is None else np.asarray(result.slack, dtype=float)
    layout = controller.layout(nv, problem.protection.n_rows)
    limits = np.zeros((n, nv), dtype=np.int8)
    velocity = np.zeros((n, nv), dtype=np.int8)
    picked = []
    for k, state in enumerate(states):
        data = controller.build(state)
        if k + 1 < n:  # the step taken from this point, and its slack
            u = (np.asarray(result.path[k + 1]) - state.q) / epsilon
            delta = 0.0 if np.isnan(slack[k]) else float(slack[k])
            az = data.A @ np.concatenate([u, [delta]])
            at_lower = np.abs(az - data.lower) <= TIGHT * (1.0 + np.abs(data.lower))
            at_upper = np.abs(az - data.upper) <= TIGHT * (1.0 + np.abs(data.upper))
        else:  # the last point took no step: its rows, none tight
            at_lower = at_upper = np.zeros(data.lower.size, dtype=bool)
        h = state.barrier.h
        for block, start in zip(layout.blocks, layout.offsets, strict=False):
            size = block.n_rows(nv)
            low, up = at_lower[start : start + size], at_upper[start : start + size]
            if isinstance(block, BarrierRows):
                shifted = h - controller.buffer
                if block.selects:
                    rows = enforced_rows(shifted, state.barrier.active, block.slots)
                else:
                    rows = np.flatnonzero(state.barrier.active).astype(np.int64)
                where = np.arange(rows.size) if block.selects else rows  # the block's rows
                picked.append((rows, h[rows], low[where]))
            elif isinstance(block, JointLimitRows):
                limits[k] = np.where(low, -1, np.where(up, 1, 0))
            elif isinstance(block, VelocityRows):
                velocity[k] = np.where(low, -1, np.where(up, 1, 0))
    rows, rows_h, tight = _rows(picked)
    return SafetyTrace(
        clf_value=np.array([s.attractive.value for s in states]),
        slack=slack,
        min_barrier=_min_barrier(states),
        rows=rows,
        rows_h=rows_h,
        rows_tight=tight,
        row_labels=_labels(problem),
        joint_limits=limits,
        velocity_limits=velocity,
    )


def trace_gradient(problem: Problem, result: PlanResult) -> SafetyTrace:
    """The trace of a gradient plan: the repelling rows and both parts of the gradient."""
    states = _states(problem, result)
    n, nv = len(states), problem.robot.nv
    picked = []
    for state in states:
        h = state.barrier.h
        inside = np.flatnonzero(h < state.barrier.influence)
        if inside.size > BARRIER_SLOTS:
            inside = np.sort(inside[np.argsort(h[inside], kind="stable")[:BARRIER_SLOTS]])
        picked.append((inside.astype(np.int64), h[inside], np.zeros(inside.size, bool)))
    rows, rows_h, tight = _rows(picked)
    attractive = np.array([s.attractive_joint for s in states]).reshape(n, nv)
    total = np.array([s.joint_total.gradient for s in states]).reshape(n, nv)
    return SafetyTrace(
        clf_value=np.array([s.attractive.value for s in states]),
        slack=np.full(n, np.nan),
        min_barrier=_min_barrier(states),
        rows=rows,
        rows_h=rows_h,
        rows_tight=tight,
        row_labels=_labels(problem),
        joint_limits=np.zeros((n, nv), dtype=np.int8),
        velocity_limits=np.zeros((n, nv), dtype=np.int8),
        attractive_gradient=attractive,
        repulsive_gradient=total - attractive,
    )
