"""The gradient planner: descent along ``-∇_q U = -Jᵀ ∇_p U``."""

from __future__ import annotations

from planners.compiled import ToolLoop
from planners.descent import Control, Controller, StepState, descend
from planners.params import GRADIENT_DEFAULTS, DescentParams
from planners.problem import Problem
from planners.result import PlanResult


class GradientController(Controller):
    """``control = -∇_q U``: ``-J(q)ᵀ ∇_p U(p(q))`` for the tool, plus the body rows' terms.

    With ``clamps_to_limits`` the loop clips every step to the joint position limits; a stop
    next to a limit says which joint the limit blocks.

    Args:
        clamps_to_limits: Whether to clip the steps to the joint limits.
    """

    def __init__(self, clamps_to_limits: bool = False) -> None:
        self.clamps_to_limits = clamps_to_limits

    def compute_control(self, state: StepState) -> Control:
        """Minus the total potential's joint-space gradient."""
        return Control(-state.joint_total.gradient)

    def compiled_loop(self, problem: Problem, params: DescentParams) -> ToolLoop | None:
        """The compiled steps when only the tool is protected and no step is clipped."""
        if self.clamps_to_limits or not ToolLoop.applies(problem):
            return None
        return ToolLoop.gradient(problem, params.epsilon, params.tolerance)


class GradientPlanner:
    """Gradient descent on the total potential.

    Args:
        params: Step size, step budget and tolerances.
        joint_limits: Clip every step to the joint position limits; ``None`` means yes for
            spatial arms and no for planar robots (the classic exercise has no limits).
    """

    name = "potential"

    def __init__(
        self, params: DescentParams = GRADIENT_DEFAULTS, joint_limits: bool | None = None
    ) -> None:
        self.params = params
        self.joint_limits = joint_limits

    def plan(self, problem: Problem) -> PlanResult:
        """Plan from ``problem.start`` toward ``problem.goal``."""
        clamp = self.joint_limits
        if clamp is None:
            clamp = problem.robot.task_dim == 3
        return descend(problem, GradientController(clamp), self.params)
