"""The descent loop shared by every planner: ``q[k+1] = q[k] + ε · control(q[k])``."""

from __future__ import annotations

import math
import time
from abc import ABC, abstractmethod
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from armplan.goals import GoalKind, GoalTolerance, Residual, residual
from planners.cancel import CancelFlag
from planners.compiled import CompiledLoop, PathBuffer, seconds_left
from planners.no_progress import describe, error_floor, goal_error, no_progress, running_best
from planners.params import DescentParams
from planners.potentials import PotentialValue, Total, barrier_potential, pull_back
from planners.problem import Problem
from planners.progress import ProgressProbe
from planners.protection import Barrier
from planners.result import PlanResult, Status
from robots import KinematicState
from robots.distance_text import distance_text

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class StepState:
    """Everything known at one point of the path.

    Attributes:
        q: Configuration, shape (nq,).
        tool: The robot's kinematics (tool position and Jacobian) at ``q``.
        attractive: Attractive potential at the tool (task space) for a position goal of the
            tool frame; for other goals its value and the joint-space gradient.
        barrier: The protected rows (tool or whole body) in joint space; with tool
            protection, ``barrier.tool`` holds the tool's distances to every obstacle.
        joint_total: The planned potential ``U_attr + α Σ U_rep`` over the barrier rows, with
            its joint-space gradient.
        attractive_joint: Joint-space gradient of ``U_attr``, (nv,).
        residual: The goal's error, for goals other than a position of the tool frame.
    """

    q: FloatArray
    tool: KinematicState
    attractive: PotentialValue
    barrier: Barrier
    joint_total: PotentialValue
    attractive_joint: FloatArray
    residual: Residual | None = None


@dataclass(frozen=True)
class Control:
    """A controller's output at one point.

    Attributes:
        velocity: Joint velocity, shape (nv,); ``None`` when ``failure`` is set.
        failure: Why no control could be computed (e.g. an infeasible QP), else ``None``.
        slack: CLF slack ``δ`` of a CLF-CBF step, else ``None``.
    """

    velocity: FloatArray | None
    failure: str | None = None
    slack: float | None = None


class Controller(ABC):
    """Maps the state at one point to a joint velocity.

    Attributes:
        clamps_to_limits: Whether the loop clips each step to the joint position limits.
    """

    clamps_to_limits = False

    @abstractmethod
    def compute_control(self, state: StepState) -> Control:
        """The control at ``state``."""

    def compiled_loop(self, problem: Problem, params: DescentParams) -> CompiledLoop | None:
        """A compiled loop that takes this controller's steps on ``problem``, if it has one.

        The loop runs the steps at which no stopping rule applies; :func:`descend` evaluates
        the point where it stops as it evaluates every other point.
        """
        return None


def evaluate(problem: Problem, potential: Total, q: FloatArray) -> StepState:
    """Kinematics, distances and potentials at ``q``, each computed once.

    The repulsion acts on the protected rows: the tool's distances (summed in task space,
    then pulled back) or the whole body's pairs (summed in joint space).
    """
    tool = problem.robot.kinematics(q)
    barrier = problem.protection.barrier(tool)
    w = potential.weight
    if not problem.classic_goal:
        return _goal_state(problem, potential, q, tool, barrier)
    attractive = potential.attractive.compute(tool.position)
    if barrier.tool is not None:
        repulsive = potential.repulsive.from_clearance(barrier.tool)
        total = PotentialValue(
            attractive.value + w * repulsive.value, attractive.gradient + w * repulsive.gradient
        )
        joint_total = pull_back(tool.jacobian, total)
        return StepState(
            q, tool, attractive, barrier, joint_total, tool.jacobian.T @ attractive.gradient
        )
    rows = barrier_potential(barrier.h, barrier.gradient, barrier.influence)
    att = pull_back(tool.jacobian, attractive)
    joint_total = PotentialValue(att.value + w * rows.value, att.gradient + w * rows.gradient)
    return StepState(q, tool, attractive, barrier, joint_total, att.gradient)


def evaluate_path(problem: Problem, path: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Tool positions, potential and clearance of every point, evaluated like a descent's."""
    potential = problem.total_potential()
    n, dim = len(path), problem.robot.task_dim
    tool_path = np.empty((n, dim))
    values = np.empty(n)
    clearance = np.empty(n)
    for k, q in enumerate(path):
        state = evaluate(problem, potential, q)
        tool_path[k] = state.tool.position[:dim]
        values[k] = state.joint_total.value
        clearance[k] = state.barrier.minimum
    return tool_path, values, clearance


def _goal_state(
    problem: Problem, potential: Total, q: FloatArray, tool: KinematicState, barrier: Barrier
) -> StepState:
    """:func:`evaluate` for a pose, orientation or configuration goal, or another frame.

    ``U_attr = ||e||^p`` of the goal's error ``e`` (:func:`armplan.goals.residual`), with gradient
    ``p ||e||^(p−2) Jₑᵀ e``.
    """
    res = residual(problem.goal_spec, problem.robot, tool)
    e, jac = res.vector, res.jacobian
    norm = res.norm
    if potential.attractive.shape.power == 2:
        attractive = PotentialValue(norm * norm, 2.0 * (jac.T @ e))
    elif norm == 0.0:
        attractive = PotentialValue(0.0, np.zeros(q.size))
    else:
        attractive = PotentialValue(norm, (jac.T @ e) / norm)
    w = potential.weight
    if barrier.tool is not None:
        rep = potential.repulsive.from_clearance(barrier.tool)
        rep_joint = pull_back(tool.jacobian, rep)
    else:
        rep_joint = barrier_potential(barrier.h, barrier.gradient, barrier.influence)
    joint_total = PotentialValue(
        attractive.value + w * rep_joint.value, attractive.gradient + w * rep_joint.gradient
    )
    return StepState(q, tool, attractive, barrier, joint_total, attractive.gradient, res)


def _tolerance(params: DescentParams) -> GoalTolerance:
    return GoalTolerance(
        params.goal_tolerance, params.orientation_tolerance, params.joint_tolerance
    )


def _reached(problem: Problem, params: DescentParams, state: StepState) -> bool:
    """Whether the goal is within its tolerances at ``state``."""
    if state.residual is None:
        return _distance(state.tool.position, problem.goal) <= params.goal_tolerance
    return _tolerance(params).reached(state.residual)


def _goal_text(problem: Problem, params: DescentParams, state: StepState) -> str:
    """How far the goal is, e.g. ``0.000812 m from the goal``."""
    if state.residual is None:
        return f"{_distance(state.tool.position, problem.goal):.3g} m from the goal"
    return _tolerance(params).describe(state.residual)


def _nearest(problem: Problem, barrier: Barrier) -> str:
    if not barrier.distance.size:
        return "no obstacle"
    i = int(np.argmin(barrier.distance))
    return f"{problem.protection.label(i)} ({distance_text(barrier.distance[i])})"


def _closest(problem: Problem, barrier: Barrier) -> str:
    """``; closest: <row> (d = ... m)``, naming a self-collision pair as such."""
    if not barrier.distance.size:
        return ""
    i = int(np.argmin(barrier.h))
    kind = "self-collision pair " if problem.protection.is_self(i) else ""
    return f"; closest: {kind}{problem.protection.label(i)} ({distance_text(barrier.distance[i])})"


def _within_margin(problem: Problem, barrier: Barrier) -> str:
    i = int(np.argmin(barrier.h))
    return (
        f"within the margin {problem.margin:g} m of {problem.protection.label(i)} "
        f"({distance_text(barrier.distance[i])})"
    )


def _limit_note(problem: Problem, blocked: list[int], q: FloatArray) -> str:
    robot = problem.robot
    names = robot.joint_names
    parts = []
    for i in blocked:
        side = "upper" if q[i] >= robot.upper_limits[i] else "lower"
        parts.append(f"{names[i]!r} at its {side} limit {q[i]:.4g}")
    return "; joint limit blocks " + ", ".join(parts) if parts else ""


def _distance(a: FloatArray, b: FloatArray) -> float:
    """``||a − b||``, as ``np.linalg.norm`` computes it (the square root of a dot product)."""
    e = a - b
    return math.sqrt(float(e @ e))


def _finite(x: FloatArray) -> bool:
    """Whether every value of a small vector is finite."""
    return all(map(math.isfinite, x.tolist()))


def _stuck(
    problem: Problem, params: DescentParams, state: StepState, best: FloatArray, k: int
) -> tuple[Status, str]:
    """The no-progress rule's stop at point ``k``: ``stalled``.

    The goal is never within its tolerances there: the rule rests near it
    (:func:`planners.no_progress.error_floor`).
    """
    unit = "" if problem.goal_spec.kind is GoalKind.CONFIGURATION else " m"
    window = params.progress_window if params.progress_window is not None else 0
    error = goal_error(state.attractive.value, problem.potential.shape.power)
    why = describe(best, k, window, params.progress_ratio, error, unit)
    return Status.STALLED, (
        f"stalled after {k} steps: {why}; {_goal_text(problem, params, state)}; nearest "
        f"obstacle {_nearest(problem, state.barrier)}"
    )


def _verdict(
    problem: Problem,
    params: DescentParams,
    state: StepState,
    control: Control,
    k: int,
    limits: str = "",
) -> tuple[Status, str] | None:
    """Why the loop stops at point ``k`` after computing its control, or ``None`` to go on."""
    v = control.velocity
    if v is None:
        closest = _closest(problem, state.barrier) if problem.robot.spatial else ""
        return Status.INFEASIBLE, f"no control at step {k}: {control.failure}{closest}"
    squared = float(v @ v)
    if not math.isfinite(squared) and not np.all(np.isfinite(v)):
        return (
            Status.DIVERGED,
            f"the control became non-finite at step {k} near {_nearest(problem, state.barrier)}",
        )
    norm = math.sqrt(squared)
    if norm >= params.tolerance and k < params.nb_steps - 1:
        return None
    if state.residual is not None:
        return _goal_verdict(problem, params, state, control, norm, k, limits)
    dist = _distance(state.tool.position, problem.goal)
    if norm < params.tolerance:
        if dist <= params.goal_tolerance:
            return Status.CONVERGED, (
                f"converged in {k} steps: |control| = {norm:.3g} < {params.tolerance:g}, "
                f"{dist:.3g} m from the goal"
            )
        reason = (
            f"stalled after {k} steps {dist:.4g} m from the goal: |control| = {norm:.3g} < "
            f"{params.tolerance:g} at a local minimum; nearest obstacle "
            f"{_nearest(problem, state.barrier)}{limits}"
        )
        if control.slack is not None:
            reason += f"; CLF slack δ = {control.slack:.4g} dominates the CLF row"
        return Status.STALLED, reason
    if k == params.nb_steps - 1:
        near = "within" if dist <= params.goal_tolerance else "outside"
        closest = _closest(problem, state.barrier) if problem.robot.spatial else ""
        return Status.MAX_STEPS, (
            f"used all {params.nb_steps} points: {dist:.4g} m from the goal ({near} the goal "
            f"tolerance {params.goal_tolerance:g} m), |control| = {norm:.3g} >= "
            f"{params.tolerance:g}{limits}{closest}"
        )
    return None


def _goal_verdict(
    problem: Problem,
    params: DescentParams,
    state: StepState,
    control: Control,
    norm: float,
    k: int,
    limits: str,
) -> tuple[Status, str]:
    """:func:`_verdict`'s stop for a goal with a residual (pose, orientation, configuration)."""
    where = _goal_text(problem, params, state)
    reached = _reached(problem, params, state)
    if norm < params.tolerance:
        if reached:
            return Status.CONVERGED, f"converged in {k} steps: {where}"
        reason = (
            f"stalled after {k} steps: {where}; |control| = {norm:.3g} < {params.tolerance:g} "
            f"at a local minimum; nearest obstacle {_nearest(problem, state.barrier)}{limits}"
        )
        if control.slack is not None:
            reason += f"; CLF slack δ = {control.slack:.4g} dominates the CLF row"
        return Status.STALLED, reason
    near = "within" if reached else "outside"
    return Status.MAX_STEPS, (
        f"used all {params.nb_steps} points: {where} ({near} the tolerances), |control| = "
        f"{norm:.3g} >= {params.tolerance:g}{limits}{_closest(problem, state.barrier)}"
    )


def descend(
    problem: Problem,
    controller: Controller,
    params: DescentParams,
    cancel: CancelFlag | None = None,
    probe: ProgressProbe | None = None,
) -> PlanResult:
    """Run the descent loop until a stopping rule, a failure or ``nb_steps`` points.

    The stopping rules: the tolerance rule, the goal (``stop_at_goal``) and no progress
    (``progress_window``, :mod:`planners.no_progress`).

    Args:
        problem: What to plan.
        controller: Gives the joint velocity at each point.
        params: Step size, step budget, tolerances and the no-progress rule.
        cancel: Read at every step, where the compute deadline is: once set, the plan ends
            ``cancelled`` at that step with its path so far. ``None`` for none.
        probe: Shown the path buffer, for snapshots of the plan in progress from another
            thread (read only). ``None`` for none.

    Returns:
        The path with its status and the reason for it.
    """
    potential = problem.total_potential()
    n, dim = params.nb_steps, problem.robot.task_dim
    buffer = PathBuffer.create(n, problem.robot.nq, dim)
    if probe is not None:
        probe.attach(buffer, problem.goal[:dim])
    path, tool_path, values, clearance, slack, best = (
        buffer.path,
        buffer.tool_path,
        buffer.potential,
        buffer.clearance,
        buffer.slack,
        buffer.best_error,
    )
    power = problem.potential.shape.power
    floor = error_floor(problem.goal_spec, params, problem.robot.nv)
    q = problem.start.copy()
    failed: int | None = None
    deadline = math.inf if params.time_limit is None else time.perf_counter() + params.time_limit
    loop = controller.compiled_loop(problem, params)
    k = 0
    with np.errstate(over="ignore", invalid="ignore"):
        while True:
            given: Control | None = None
            if loop is not None:
                left = seconds_left(deadline, time.perf_counter())
                ran = loop.advance(q, k, n, left, buffer, cancel)
                k, loop = ran.step, None
                if ran.velocity is not None:
                    given = Control(ran.velocity, slack=ran.slack)
            state = evaluate(problem, potential, q)
            path[k] = q
            tool_path[k] = state.tool.position[:dim]
            values[k] = state.joint_total.value
            clearance[k] = state.barrier.minimum
            best[k] = running_best(best, k, goal_error(state.attractive.value, power))
            if not (_finite(q) and _finite(state.tool.position)):
                status, reason = Status.DIVERGED, f"the configuration became non-finite at step {k}"
                break
            if clearance[k] < 0.0:
                where = "the start is" if k == 0 else f"step {k} is"
                status = Status.COLLISION
                reason = f"{where} inside {_nearest(problem, state.barrier)}"
                break
            if problem.margin > 0.0 and state.barrier.h_minimum < 0.0:
                where = "the start is" if k == 0 else f"step {k} is"
                status = Status.COLLISION
                reason = f"{where} {_within_margin(problem, state.barrier)}"
                break
            if cancel is not None and cancel.is_set:
                status = Status.CANCELLED
                reason = f"cancelled at step {k}: {cancel.reason}; the path so far is returned"
                break
            if time.perf_counter() > deadline:
                status = Status.TIMED_OUT
                reason = (
                    f"stopped at step {k}: the compute deadline of {params.time_limit:g} s "
                    "passed; the path so far is returned"
                )
                break
            if params.stop_at_goal and _reached(problem, params, state):
                status = Status.CONVERGED
                reason = f"reached the goal in {k} steps: {_goal_text(problem, params, state)}"
                break
            if no_progress(best, k, params.progress_window, params.progress_ratio, floor):
                status, reason = _stuck(problem, params, state, best, k)
                break
            control = given if given is not None else controller.compute_control(state)
            if control.slack is not None:
                slack[k] = control.slack
            limits = ""
            if control.velocity is not None:
                q_next = q + params.epsilon * control.velocity
                if controller.clamps_to_limits:
                    clamped = problem.robot.clamp(q_next)
                    blocked = [int(i) for i in np.flatnonzero(clamped != q_next)]
                    limits = _limit_note(problem, blocked, clamped)
                    control = Control((clamped - q) / params.epsilon, None, control.slack)
                    q_next = clamped
            verdict = _verdict(problem, params, state, control, k, limits)
            if verdict is not None:
                status, reason = verdict
                break
            q = q_next
            k += 1
        res = state.residual
        if res is None or math.isnan(res.position_error):
            final = _distance(state.tool.position, problem.goal)
        else:
            final = res.position_error
        final_orientation = math.nan if res is None else res.orientation_error
        reached = _reached(problem, params, state)
    if status in (
        Status.DIVERGED,
        Status.COLLISION,
        Status.INFEASIBLE,
        Status.TIMED_OUT,
        Status.CANCELLED,
    ):
        failed = k
    m = k + 1
    return PlanResult(
        status=status,
        reason=reason,
        path=path[:m].copy(),
        tool_path=tool_path[:m].copy(),
        potential=values[:m].copy(),
        clearance=clearance[:m].copy(),
        steps=k,
        min_clearance=float(np.min(clearance[:m])),
        final_distance=final,
        goal_reached=bool(reached),
        failed_step=failed,
        slack=slack[:m].copy() if np.any(np.isfinite(slack[:m])) else None,
        final_orientation_error=final_orientation,
        final_joint_error=math.nan if res is None else res.joint_error,
    )
