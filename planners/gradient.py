"""The gradient planner: descent along ``-∇_q U = -Jᵀ ∇_p U``."""

from __future__ import annotations

from planners.cancel import CancelFlag
from planners.compiled import CompiledLoop, StepRule
from planners.descent import Control, Controller, StepState, descend
from planners.params import (
    GRADIENT_DEFAULTS,
    SPATIAL_GRADIENT_DEFAULTS,
    ClfCbfParams,
    DescentParams,
)
from planners.problem import Problem
from planners.progress import ProgressProbe
from planners.result import PlanResult
from planners.trace import SafetyTrace, trace_gradient
from robots import Robot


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

    def compiled_loop(self, problem: Problem, params: DescentParams) -> CompiledLoop | None:
        """The compiled steps, clipped to the joint limits like the Python loop's."""
        if not CompiledLoop.applies(problem):
            return None
        robot = problem.robot
        clip = (robot.lower_limits, robot.upper_limits) if self.clamps_to_limits else (None, None)
        return CompiledLoop.gradient(problem, StepRule.of(params, problem, *clip))


class GradientPlanner:
    """Gradient descent on the total potential.

    Args:
        params: Step size, step budget and tolerances; the robot's defaults
            (:meth:`default_descent`) if omitted.
        joint_limits: Clip every step to the joint position limits; ``None`` means yes for
            spatial arms and no for planar robots (the classic exercise has no limits).
    """

    name = "potential"

    def __init__(
        self, params: DescentParams | None = None, joint_limits: bool | None = None
    ) -> None:
        self._given = params
        self.params = params or GRADIENT_DEFAULTS
        self.joint_limits = joint_limits

    @classmethod
    def configured(
        cls, descent: DescentParams, clfcbf: ClfCbfParams | None = None
    ) -> GradientPlanner:
        """The planner of a request: its loop parameters (the QP weights are not its own)."""
        return cls(descent)

    @staticmethod
    def default_descent(robot: Robot) -> DescentParams:
        """The loop defaults on ``robot``.

        :data:`GRADIENT_DEFAULTS` (the classic report's) on planar robots;
        :data:`SPATIAL_GRADIENT_DEFAULTS` (1 mm goal tolerance, stop at the goal) on spatial
        arms.
        """
        return SPATIAL_GRADIENT_DEFAULTS if robot.spatial else GRADIENT_DEFAULTS

    def plan(
        self,
        problem: Problem,
        cancel: CancelFlag | None = None,
        probe: ProgressProbe | None = None,
    ) -> PlanResult:
        """Plan from ``problem.start`` toward ``problem.goal``.

        Args:
            problem: What to plan.
            cancel: Ends the plan ``cancelled`` at the step it is read set; ``None`` for none.
            probe: Shown the plan's buffer for snapshots from another thread; ``None`` for none.
        """
        clamp = self.joint_limits
        if clamp is None:
            clamp = problem.robot.spatial
        params = self._given or self.default_descent(problem.robot)
        return descend(problem, GradientController(clamp), params, cancel, probe)

    def trace(self, problem: Problem, result: PlanResult) -> SafetyTrace:
        """The safety trace of ``result``, a plan of ``problem`` by this planner."""
        return trace_gradient(problem, result)
