"""The descent loop shared by every planner: ``q[k+1] = q[k] + ε · control(q[k])``."""

from __future__ import annotations

import math
import time
from abc import ABC, abstractmethod
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from planners.cancel import CancelFlag
from planners.compiled import CompiledLoop, PathBuffer, seconds_left
from planners.params import DescentParams
from planners.potentials import PotentialValue, Total, barrier_potential, pull_back
from planners.problem import Problem
from planners.protection import Barrier
from planners.result import PlanResult, Status
from robots import KinematicState

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class StepState:
    """Everything known at one point of the path.

    Attributes:
        q: Configuration, shape (nq,).
        tool: The robot's kinematics (tool position and Jacobian) at ``q``.
        attractive: Attractive potential at the tool (task space).
        barrier: The protected rows (tool or whole body) in joint space; with tool
            protection, ``barrier.tool`` holds the tool's distances to every obstacle.
        joint_total: The planned potential ``U_attr + α Σ U_rep`` over the barrier rows, with
            its joint-space gradient.
    """

    q: FloatArray
    tool: KinematicState
    attractive: PotentialValue
    barrier: Barrier
    joint_total: PotentialValue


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
    attractive = potential.attractive.compute(tool.position)
    w = potential.weight
    if barrier.tool is not None:
        repulsive = potential.repulsive.from_clearance(barrier.tool)
        total = PotentialValue(
            attractive.value + w * repulsive.value, attractive.gradient + w * repulsive.gradient
        )
        joint_total = pull_back(tool.jacobian, total)
    else:
        rows = barrier_potential(barrier.distance, barrier.gradient, barrier.influence)
        att = pull_back(tool.jacobian, attractive)
        joint_total = PotentialValue(att.value + w * rows.value, att.gradient + w * rows.gradient)
    return StepState(q, tool, attractive, barrier, joint_total)


def _nearest(problem: Problem, barrier: Barrier) -> str:
    if not barrier.distance.size:
        return "no obstacle"
    i = int(np.argmin(barrier.distance))
    return f"{problem.protection.label(i)} (d = {barrier.distance[i]:.4g} m)"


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
        return Status.INFEASIBLE, f"no control at step {k}: {control.failure}"
    squared = float(v @ v)
    if not math.isfinite(squared) and not np.all(np.isfinite(v)):
        return (
            Status.DIVERGED,
            f"the control became non-finite at step {k} near {_nearest(problem, state.barrier)}",
        )
    norm = math.sqrt(squared)
    if norm >= params.tolerance and k < params.nb_steps - 1:
        return None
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
        return Status.MAX_STEPS, (
            f"used all {params.nb_steps} points: {dist:.4g} m from the goal ({near} the goal "
            f"tolerance {params.goal_tolerance:g} m), |control| = {norm:.3g} >= "
            f"{params.tolerance:g}{limits}"
        )
    return None


def descend(
    problem: Problem,
    controller: Controller,
    params: DescentParams,
    cancel: CancelFlag | None = None,
) -> PlanResult:
    """Run the descent loop until the tolerance rule, a failure or ``nb_steps`` points.

    Args:
        problem: What to plan.
        controller: Gives the joint velocity at each point.
        params: Step size, step budget and tolerances.
        cancel: Read at every step, where the compute deadline is: once set, the plan ends
            ``cancelled`` at that step with its path so far. ``None`` for none.

    Returns:
        The path with its status and the reason for it.
    """
    potential = problem.total_potential()
    n, dim = params.nb_steps, problem.robot.task_dim
    buffer = PathBuffer.create(n, problem.robot.nq, dim)
    path, tool_path, values, clearance, slack = (
        buffer.path,
        buffer.tool_path,
        buffer.potential,
        buffer.clearance,
        buffer.slack,
    )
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
            if not (_finite(q) and _finite(state.tool.position)):
                status, reason = Status.DIVERGED, f"the configuration became non-finite at step {k}"
                break
            if clearance[k] < 0.0:
                where = "the start is" if k == 0 else f"step {k} is"
                status = Status.COLLISION
                reason = f"{where} inside {_nearest(problem, state.barrier)}"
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
        final = _distance(state.tool.position, problem.goal)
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
        goal_reached=bool(final <= params.goal_tolerance),
        failed_step=failed,
        slack=slack[:m].copy() if np.any(np.isfinite(slack[:m])) else None,
    )
