"""The descent loop shared by every planner: ``q[k+1] = q[k] + ε · control(q[k])``."""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from planners.params import DescentParams
from planners.potentials import PotentialValue, Total
from planners.problem import Problem
from planners.result import PlanResult, Status
from planners.world import Clearance
from robots import ToolKinematics

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class StepState:
    """Everything known at one point of the path.

    Attributes:
        q: Configuration, shape (nq,).
        tool: Tool position and Jacobian.
        clearance: Distances of the tool to every obstacle.
        attractive: Attractive potential at the tool (task space).
        total: Total potential at the tool (task space).
    """

    q: FloatArray
    tool: ToolKinematics
    clearance: Clearance
    attractive: PotentialValue
    total: PotentialValue


@dataclass(frozen=True)
class Control:
    """A controller's output at one point.

    Attributes:
        velocity: Joint velocity, shape (nv,); meaningless when ``failure`` is set.
        failure: Why no control could be computed (e.g. an infeasible QP), else ``None``.
        slack: CLF slack ``δ`` of a CLF-CBF step, else ``None``.
    """

    velocity: FloatArray
    failure: str | None = None
    slack: float | None = None


class Controller(ABC):
    """Maps the state at one point to a joint velocity."""

    @abstractmethod
    def compute_control(self, state: StepState) -> Control:
        """The control at ``state``."""


def evaluate(problem: Problem, potential: Total, q: FloatArray) -> StepState:
    """Kinematics, distances and potentials at ``q``, each computed once."""
    tool = problem.robot.kinematics(q)
    clearance = problem.world.clearance(tool.position)
    attractive = potential.attractive.compute(tool.position)
    repulsive = potential.repulsive.from_clearance(clearance)
    total = PotentialValue(
        attractive.value + potential.weight * repulsive.value,
        attractive.gradient + potential.weight * repulsive.gradient,
    )
    return StepState(q, tool, clearance, attractive, total)


def _nearest(clearance: Clearance) -> str:
    if not clearance.distance.size:
        return "no obstacle"
    i = int(np.argmin(clearance.distance))
    return f"sphere {i} (d = {clearance.distance[i]:.4g} m)"


def descend(problem: Problem, controller: Controller, params: DescentParams) -> PlanResult:
    """Run the descent loop until the tolerance rule, a failure or ``nb_steps`` points.

    Args:
        problem: What to plan.
        controller: Gives the joint velocity at each point.
        params: Step size, step budget and tolerances.

    Returns:
        The path with its status and the reason for it.
    """
    potential = problem.total_potential()
    n, nq, dim = params.nb_steps, problem.robot.nq, problem.robot.task_dim
    path = np.empty((n, nq))
    tool_path = np.empty((n, dim))
    values = np.empty(n)
    clearance = np.empty(n)
    slack = np.empty(n)
    has_slack = False
    q = problem.start.copy()
    status, reason, failed = Status.MAX_STEPS, "", None

    k = 0
    while True:
        state = evaluate(problem, potential, q)
        path[k] = q
        tool_path[k] = state.tool.position[:dim]
        values[k] = state.total.value
        clearance[k] = state.clearance.minimum
        slack[k] = np.nan
        if not (np.all(np.isfinite(q)) and np.all(np.isfinite(state.tool.position))):
            status, failed = Status.DIVERGED, k
            reason = f"the configuration became non-finite at step {k}"
            break
        if clearance[k] < 0.0:
            status, failed = Status.COLLISION, k
            where = "the start is" if k == 0 else f"step {k} is"
            reason = f"{where} inside {_nearest(state.clearance)}"
            break
        control = controller.compute_control(state)
        if control.slack is not None:
            slack[k] = control.slack
            has_slack = True
        if control.failure is not None:
            status, failed = Status.INFEASIBLE, k
            reason = f"no control at step {k}: {control.failure}"
            break
        if not np.all(np.isfinite(control.velocity)):
            status, failed = Status.DIVERGED, k
            reason = f"the control became non-finite at step {k} near {_nearest(state.clearance)}"
            break
        norm = float(np.linalg.norm(control.velocity))
        if norm < params.tolerance:
            dist = float(np.linalg.norm(state.tool.position - problem.goal))
            if dist <= params.goal_tolerance:
                status = Status.CONVERGED
                reason = (
                    f"converged in {k} steps: |control| = {norm:.3g} < {params.tolerance:g}, "
                    f"{dist:.3g} m from the goal"
                )
            else:
                status = Status.STALLED
                reason = (
                    f"stalled after {k} steps {dist:.4g} m from the goal: |control| = "
                    f"{norm:.3g} < {params.tolerance:g} at a local minimum; nearest obstacle "
                    f"{_nearest(state.clearance)}"
                )
                if control.slack is not None:
                    reason += f"; CLF slack δ = {control.slack:.4g} dominates the CLF row"
            break
        if k == n - 1:
            dist = float(np.linalg.norm(state.tool.position - problem.goal))
            near = "within" if dist <= params.goal_tolerance else "outside"
            reason = (
                f"used all {n} points: {dist:.4g} m from the goal ({near} the goal tolerance "
                f"{params.goal_tolerance:g} m), |control| = {norm:.3g} >= {params.tolerance:g}"
            )
            break
        q = q + params.epsilon * control.velocity
        k += 1

    m = k + 1
    final = float(np.linalg.norm(state.tool.position - problem.goal))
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
        slack=slack[:m].copy() if has_slack else None,
    )
