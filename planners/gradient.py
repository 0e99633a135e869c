"""The gradient planner: descent along ``-∇_q U = -Jᵀ ∇_p U``."""

from __future__ import annotations

from planners.descent import Control, Controller, StepState, descend
from planners.params import GRADIENT_DEFAULTS, DescentParams
from planners.problem import Problem
from planners.result import PlanResult


class GradientController(Controller):
    """``control = -J(q)ᵀ ∇_p U(p(q))``."""

    def compute_control(self, state: StepState) -> Control:
        """Minus the total potential's gradient pulled back to joint space."""
        return Control(-(state.tool.jacobian.T @ state.total.gradient))


class GradientPlanner:
    """Gradient descent on the total potential.

    Args:
        params: Step size, step budget and tolerances.
    """

    name = "potential"

    def __init__(self, params: DescentParams = GRADIENT_DEFAULTS) -> None:
        self.params = params

    def plan(self, problem: Problem) -> PlanResult:
        """Plan from ``problem.start`` toward ``problem.goal``."""
        return descend(problem, GradientController(), self.params)
