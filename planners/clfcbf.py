"""The CLF-CBF planner: a minimum-effort QP per step, solved by OSQP.

The QP (:mod:`planners.qp`, solved through :mod:`planners.osqp_backend`) has as blocks the
CLF row, one CBF row per protected distance, and optionally the joint position limits and a
velocity bound; its arrays are allocated once per plan and refilled in
place at every step, and one OSQP problem is set up on the first step and updated afterwards.
The steps run in compiled code (:mod:`planners.compiled`) over the same blocks wherever the
robot has ``nq == nv``.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from planners.cancel import CancelFlag
from planners.compiled import CompiledLoop, StepRule
from planners.descent import Control, Controller, StepState, descend
from planners.osqp_backend import DEFAULT_SCHEME, QpData, QpSolver, SolveScheme
from planners.params import (
    CLFCBF_DEFAULTS,
    SPATIAL_CLFCBF_DEFAULTS,
    ClfCbfParams,
    DescentParams,
    PotentialParams,
)
from planners.problem import Problem
from planners.progress import ProgressProbe
from planners.protection import barrier_buffer
from planners.qp import QpBuilder, QpInputs, QpLayout, clfcbf_layout
from planners.result import PlanResult
from planners.trace import SafetyTrace, trace_clfcbf
from robots import Robot

FloatArray = NDArray[np.float64]


class ClfCbfController(Controller):
    """The CLF-CBF QP's velocity, one QP per plan updated every step.

    Args:
        params: ``c_V``, ``c_h``, the velocity bound.
        slack_weight: ``m`` in force.
        limits: Joint position limits ``(lower, upper)`` to add as barrier rows, or ``None``.
        scheme: How each step's QP is solved.
        buffer: How far beyond the margin the barrier rows aim [m]
            (:func:`planners.protection.barrier_buffer`); their bound is
            ``−c_h (h − buffer)``.
    """

    def __init__(
        self,
        params: ClfCbfParams,
        slack_weight: float,
        limits: tuple[FloatArray, FloatArray] | None = None,
        scheme: SolveScheme = DEFAULT_SCHEME,
        buffer: float = 0.0,
    ) -> None:
        self.params = params
        self.slack_weight = slack_weight
        self.limits = limits
        self.scheme = scheme
        self.buffer = buffer
        self._builder: QpBuilder | None = None
        self._solver: QpSolver | None = None

    def layout(self, nv: int, n_barriers: int) -> QpLayout:
        """The QP's blocks over ``nv`` velocities and ``n_barriers`` protected distances."""
        return clfcbf_layout(
            nv,
            n_barriers,
            self.params.c_v,
            self.params.c_h,
            self.slack_weight,
            limits=self.limits,
            velocity_bound=self.params.velocity_bounds(nv),
        )

    def _fill(self, state: StepState) -> QpBuilder:
        """The plan's builder, filled with the QP at ``state``."""
        barrier = state.barrier
        builder = self._builder
        if builder is None:
            builder = self._builder = QpBuilder(self.layout(state.q.size, barrier.distance.size))
        builder.fill(
            QpInputs(
                state.q,
                state.attractive_joint,
                state.attractive.value,
                barrier.gradient,
                barrier.h if self.buffer == 0.0 else barrier.h - self.buffer,
                barrier.active,
            )
        )
        return builder

    def build(self, state: StepState) -> QpData:
        """The QP at ``state``, without solving it."""
        return self._fill(state).data()

    def compute_control(self, state: StepState) -> Control:
        """Solve this step's QP; a failed solve yields a control with ``failure`` set."""
        builder = self._fill(state)
        solver = self._solver
        if solver is None:
            solver = self._solver = QpSolver(builder.pattern, self.scheme)
        sol = solver.solve_arrays(builder.A_data, builder.lower, builder.upper)
        if sol.velocity is None:
            return Control(None, failure=f"QP not solved: {sol.status}")
        return Control(sol.velocity, slack=sol.slack)

    def compiled_loop(self, problem: Problem, params: DescentParams) -> CompiledLoop | None:
        """The compiled steps: the same blocks, filled and solved in C++."""
        if not CompiledLoop.applies(problem):
            return None
        layout = self.layout(problem.robot.nv, problem.protection.n_rows)
        rule = StepRule.of(params, problem)
        return CompiledLoop.clfcbf(problem, rule, layout, self.scheme, self.buffer)


class ClfCbfPlanner:
    """The descent loop driven by the CLF-CBF QP.

    Args:
        params: Step size, step budget and tolerances; the robot's defaults
            (:meth:`default_descent`) if omitted.
        clfcbf: QP weights.
    """

    name = "clfcbf"

    def __init__(
        self, params: DescentParams | None = None, clfcbf: ClfCbfParams | None = None
    ) -> None:
        self._given = params
        self.params = params or CLFCBF_DEFAULTS
        self.clfcbf = clfcbf or ClfCbfParams()

    @classmethod
    def configured(
        cls, descent: DescentParams, clfcbf: ClfCbfParams | None = None
    ) -> ClfCbfPlanner:
        """The planner of a request: its loop parameters and QP weights."""
        return cls(descent, clfcbf)

    @staticmethod
    def default_descent(robot: Robot) -> DescentParams:
        """The loop defaults on ``robot``.

        :data:`SPATIAL_CLFCBF_DEFAULTS` on a spatial arm (the classic ones suit the 10 m
        sphere world, not metre-sized arms), else :data:`CLFCBF_DEFAULTS`.
        """
        return SPATIAL_CLFCBF_DEFAULTS if robot.spatial else CLFCBF_DEFAULTS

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
        prepared, params, controller = self.prepared(problem)
        return descend(prepared, controller, params, cancel, probe)

    def prepared(self, problem: Problem) -> tuple[Problem, DescentParams, ClfCbfController]:
        """What :meth:`plan` runs: the problem, the loop parameters and the controller.

        The problem carries the CLF's shape; the controller its slack weight, joint limit rows
        and barrier buffer.
        """
        robot = problem.robot
        params = self._given or self.default_descent(robot)
        shape = self.clfcbf.clf_shape_for(problem.potential.shape, robot.spatial)
        if shape is not problem.potential.shape:
            problem = problem.with_potential(
                PotentialParams(shape, problem.potential.repulsive_weight)
            )
        m = self.clfcbf.slack_weight(problem.potential.repulsive_weight, robot.spatial)
        use_limits = self.clfcbf.joint_limits
        if use_limits is None:
            use_limits = robot.spatial
        limits = (robot.lower_limits, robot.upper_limits) if use_limits else None
        controller = ClfCbfController(self.clfcbf, m, limits, buffer=barrier_buffer(problem.margin))
        return problem, params, controller

    def trace(self, problem: Problem, result: PlanResult) -> SafetyTrace:
        """The safety trace of ``result``, a plan of ``problem`` by this planner."""
        prepared, params, controller = self.prepared(problem)
        return trace_clfcbf(prepared, controller, result, params.epsilon)
