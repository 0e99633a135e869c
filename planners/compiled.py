"""Compiled step loops (the ``planners._native`` extension, built from ``planners/_native.cpp``).

:class:`CompiledLoop` runs the gradient or CLF-CBF planner's steps of a plan in C++: the
kinematics of :meth:`robots.Robot.kinematics` on the robot's own Pinocchio model and data, the
protected rows on the same coal objects (the tool point against the world's
:class:`~planners.world.DistanceField`, or every body through the rows of
:class:`robots.BodyScene`), the formulas of :mod:`planners.potentials` and, for CLF-CBF, the QP
of a :class:`~planners.qp.QpLayout` (the same blocks, filled in the same rows) solved with the
scheme of :mod:`planners.osqp_backend`. It advances while no stopping rule of
:func:`planners.descent.descend` (the no-progress rule of :mod:`planners.no_progress`
included) can apply and hands the first point where one might back to
the Python loop, which evaluates that point and words the verdict, so a plan's status and
reason come from one place.

:func:`sweep_point_spheres` runs the point robot's sweep cells among spheres all at once.

The compiled loops release the GIL while they step and write into the robot's Pinocchio data and
the world's coal results: like the Python loop, a plan needs its ``Robot`` and ``World`` to
itself (one plan at a time per robot and world; the service plans on one thread per worker).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from importlib import import_module
from typing import Any

import coal  # noqa: F401  (loads libcoal before the extension that links it)
import numpy as np
import pinocchio  # noqa: F401  (loads libpinocchio and Boost.Python, likewise)
from numpy.typing import NDArray

from planners.cancel import CancelFlag
from planners.exceptions import InvalidParameterError
from planners.no_progress import error_floor
from planners.osqp_backend import DEFAULT_SCHEME, SolveScheme
from planners.params import PROGRESS_RATIO, DescentParams
from planners.problem import Problem
from planners.protection import BodyProtection, Protection
from planners.qp import QpLayout
from planners.result import Status
from planners.world import CoalQuery, World
from robots import BodyScene, Robot

_native: Any = import_module("planners._native")
"""The compiled extension (loaded after coal and Pinocchio, whose libraries it links)."""

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]

Stop = _native.Stop
"""How a sweep cell stopped (the compiled enum): ``running``, ``non_finite_point``,
``collision``, ``non_finite_control``, ``converged``, ``stalled``, ``max_steps``, ``timed_out``."""

STOP_STATUS: dict[int, Status] = {
    int(Stop.non_finite_point): Status.DIVERGED,
    int(Stop.collision): Status.COLLISION,
    int(Stop.non_finite_control): Status.DIVERGED,
    int(Stop.converged): Status.CONVERGED,
    int(Stop.stalled): Status.STALLED,
    int(Stop.max_steps): Status.MAX_STEPS,
    int(Stop.timed_out): Status.TIMED_OUT,
}
"""The plan status of each way a sweep cell stops."""


def seconds_left(deadline: float, now: float) -> float | None:
    """Seconds from ``now`` to ``deadline`` (``time.perf_counter()`` values) [s].

    ``None`` for no deadline (``deadline`` infinite).
    """
    return None if math.isinf(deadline) else deadline - now


@dataclass(frozen=True)
class PathBuffer:
    """The arrays of a plan's path, written point by point by both loops.

    Attributes:
        path: Configurations, (nb_steps, nq).
        tool_path: Tool positions, (nb_steps, task_dim) [m].
        potential: Total potential per point, (nb_steps,).
        clearance: Smallest protected distance per point, (nb_steps,) [m].
        slack: CLF slack per point, (nb_steps,) (NaN for the gradient planner).
        best_error: Best goal error up to each point, ``b_k`` of :mod:`planners.no_progress`,
            (nb_steps,).
    """

    path: FloatArray
    tool_path: FloatArray
    potential: FloatArray
    clearance: FloatArray
    slack: FloatArray
    best_error: FloatArray

    @classmethod
    def create(cls, nb_steps: int, nq: int, task_dim: int) -> PathBuffer:
        """Arrays for ``nb_steps`` points (clearance, slack and best error NaN until written)."""
        return cls(
            np.empty((nb_steps, nq)),
            np.empty((nb_steps, task_dim)),
            np.empty(nb_steps),
            np.full(nb_steps, np.nan),
            np.full(nb_steps, np.nan),
            np.full(nb_steps, np.nan),
        )


@dataclass(frozen=True)
class FieldSpec:
    """What a compiled field reads of a problem (by attribute name).

    Attributes:
        kind: ``tool`` (the tool point against the world) or ``body`` (every body).
        model: The robot's Pinocchio model.
        data: The robot's Pinocchio data.
        frame_id: The tool frame.
        task_dim: Coordinates of a goal.
        goal: Goal, (3,) [m].
        power: 1 for a conic attractive potential, 2 for quadratic.
        weight: The repulsive weight ``α``.
        influence: Influence distance of each protected row, (n,) [m].
        query: The world's coal objects (``tool``), else ``None``.
        scene: The whole-body scene (``body``), else ``None``.
        margin: Clearance margin [m]; the barrier values are ``d − margin``.
        barrier_buffer: How far beyond the margin the CLF-CBF rows aim [m].
        goal_kind: ``position`` (of the robot's tool frame; a position of another frame has
            no compiled loop), ``pose``, ``orientation`` or ``configuration``.
        goal_rotation: Goal orientation, (3, 3) (pose and orientation goals), else ``None``.
        goal_configuration: Joint goal, (nq,) (configuration goals), else ``None``.
        orientation_weight: Weight of the orientation error [m/rad].
    """

    kind: str
    model: Any
    data: Any
    frame_id: int
    task_dim: int
    goal: FloatArray
    power: int
    weight: float
    influence: FloatArray
    query: CoalQuery | None = None
    scene: BodyScene | None = None
    margin: float = 0.0
    barrier_buffer: float = 0.0
    goal_kind: str = "position"
    goal_rotation: FloatArray | None = None
    goal_configuration: FloatArray | None = None
    orientation_weight: float = 1.0

    @classmethod
    def of(cls, problem: Problem, buffer: float = 0.0) -> FieldSpec:
        """The field of ``problem``: its robot, protection, goal and potential as they are.

        Args:
            problem: The problem.
            buffer: How far beyond the margin the CLF-CBF rows aim [m].
        """
        robot, protection = problem.robot, problem.protection
        goal = problem.goal_spec
        common: dict[str, Any] = {
            "model": robot.model,
            "data": robot.data,
            "frame_id": int(robot.tool_frame_id),
            "task_dim": robot.task_dim,
            "goal": np.ascontiguousarray(problem.goal, dtype=np.float64),
            "power": problem.potential.shape.power,
            "weight": float(problem.potential.repulsive_weight),
            "margin": float(problem.margin),
            "barrier_buffer": float(buffer),
        }
        if not problem.classic_goal:
            kind = goal.kind.value
            rotation = goal.rotation
            if kind == "position":
                raise ValueError("a position goal of another frame has no compiled loop")
            common.update(
                goal_kind=kind,
                goal_rotation=None
                if rotation is None
                else np.ascontiguousarray(rotation, dtype=np.float64),
                goal_configuration=None
                if goal.configuration is None
                else np.ascontiguousarray(goal.configuration, dtype=np.float64),
                orientation_weight=float(goal.orientation_weight),
            )
        if isinstance(protection, BodyProtection):
            return cls(
                "body",
                influence=np.ascontiguousarray(protection.influence, dtype=np.float64),
                scene=protection.scene,
                **common,
            )
        return cls(
            "tool",
            influence=np.ascontiguousarray(problem.world.influence, dtype=np.float64),
            query=problem.world.distance_field.query,
            **common,
        )

    @classmethod
    def of_rows(
        cls, robot: Robot, world: World, protection: Protection, margin: float, buffer: float
    ) -> FieldSpec:
        """A field of barrier rows alone (the safety filter's): no goal, no repulsion.

        Args:
            robot: The robot.
            world: The obstacles.
            protection: Its rows in ``world``.
            margin: Clearance margin [m].
            buffer: How far beyond the margin the rows aim [m].

        Raises:
            InvalidParameterError: Tool protection in a world with a cone or a mesh.
        """
        common: dict[str, Any] = {
            "model": robot.model,
            "data": robot.data,
            "frame_id": int(robot.tool_frame_id),
            "task_dim": robot.task_dim,
            "goal": np.zeros(3),
            "power": 2,
            "weight": 0.0,
            "margin": float(margin),
            "barrier_buffer": float(buffer),
            "influence": np.ascontiguousarray(protection.influence, dtype=np.float64),
        }
        if isinstance(protection, BodyProtection):
            return cls("body", scene=protection.scene, **common)
        if world.distance_field.needs_fresh_result:
            raise InvalidParameterError(
                "protect", "tool", "body in a world with a cone or a mesh (its tool rows)"
            )
        return cls("tool", query=world.distance_field.query, **common)


@dataclass(frozen=True)
class StepRule:
    """How a compiled loop steps: ``q + ε · v``, clipped to the joint limits if given.

    Attributes:
        epsilon: Step size ``ε``.
        tolerance: The loop stops when ``||control|| < tolerance``.
        clip_lower: Lower joint limits the steps are clipped to, (nv,), or ``None``.
        clip_upper: Upper joint limits, (nv,), or ``None``.
        stop_at_goal: The loop stops at the first point within the goal's tolerances.
        goal_tolerance: Position tolerance [m].
        orientation_tolerance: Orientation tolerance [rad].
        joint_tolerance: Joint tolerance of a configuration goal [rad] or [m].
        progress_window: Window of the no-progress rule [steps], or ``None`` for none.
        progress_ratio: Its ratio (:mod:`planners.no_progress`).
        progress_floor: The goal error below which it rests
            (:func:`planners.no_progress.error_floor`).
    """

    epsilon: float
    tolerance: float
    clip_lower: FloatArray | None = None
    clip_upper: FloatArray | None = None
    stop_at_goal: bool = False
    goal_tolerance: float = 0.01
    orientation_tolerance: float = 0.01
    joint_tolerance: float = 1e-3
    progress_window: int | None = None
    progress_ratio: float = PROGRESS_RATIO
    progress_floor: float = 0.0

    @classmethod
    def of(
        cls,
        params: DescentParams,
        problem: Problem,
        clip_lower: FloatArray | None = None,
        clip_upper: FloatArray | None = None,
    ) -> StepRule:
        """The step rule of a plan's loop parameters on ``problem``."""
        return cls(
            params.epsilon,
            params.tolerance,
            clip_lower,
            clip_upper,
            params.stop_at_goal,
            params.goal_tolerance,
            params.orientation_tolerance,
            params.joint_tolerance,
            params.progress_window,
            params.progress_ratio,
            error_floor(problem.goal_spec, params, problem.robot.nv),
        )


@dataclass(frozen=True)
class Advance:
    """Where a compiled loop stopped.

    Attributes:
        step: Index of the first point the Python loop evaluates.
        velocity: The control computed at that point, (nv,), when a stopping rule on the
            control (tolerance, step budget, non-finite control) stopped the loop; else
            ``None`` and the Python loop computes it.
        slack: The CLF slack ``δ`` of that control, or ``None``.
    """

    step: int
    velocity: FloatArray | None
    slack: float | None


class CompiledLoop:
    """The steps of one plan in compiled code. Build it with :meth:`gradient` or :meth:`clfcbf`.

    Args:
        native: The compiled loop.
        problem: The plan's problem (its robot's data is what the loop moves).
    """

    def __init__(self, native: Any, problem: Problem) -> None:
        self._native = native
        self._robot = problem.robot

    @staticmethod
    def applies(problem: Problem) -> bool:
        """Whether a compiled loop can take ``problem``'s steps.

        It can where ``nq == nv`` (no free-flyer or continuous joints), either protection,
        for goals of the robot's tool frame and configuration goals; tool protection but in a
        world with a cone or a mesh (the compiled tool rows reuse one coal result, which those
        distances would read wrong: :attr:`planners.world.DistanceField.needs_fresh_result`).
        """
        robot, goal = problem.robot, problem.goal_spec
        own_frame = goal.frame_id == robot.tool_frame_id or goal.kind.value == "configuration"
        tool_rows = not isinstance(problem.protection, BodyProtection)
        if tool_rows and problem.world.distance_field.needs_fresh_result:
            return False
        return robot.nq == robot.nv and own_frame

    @classmethod
    def gradient(cls, problem: Problem, rule: StepRule) -> CompiledLoop:
        """The gradient planner's steps ``v = −∇_q U`` on ``problem``."""
        return cls(_native.GradientLoop(FieldSpec.of(problem), rule), problem)

    @classmethod
    def clfcbf(
        cls,
        problem: Problem,
        rule: StepRule,
        layout: QpLayout,
        scheme: SolveScheme = DEFAULT_SCHEME,
        buffer: float = 0.0,
    ) -> CompiledLoop:
        """The CLF-CBF planner's steps: the QP of ``layout``, solved by ``scheme``.

        The barrier rows aim ``buffer`` [m] beyond the margin.
        """
        spec = FieldSpec.of(problem, buffer)
        native = _native.ClfCbfLoop(spec, rule, layout, layout.pattern, scheme)
        return cls(native, problem)

    def advance(
        self,
        q: FloatArray,
        k: int,
        nb_steps: int,
        seconds: float | None,
        buffer: PathBuffer,
        cancel: CancelFlag | None = None,
    ) -> Advance:
        """Step from point ``k`` while no stopping rule can apply.

        Args:
            q: Configuration at point ``k``, (nq,); updated in place to the returned point's.
            k: Index of the first point.
            nb_steps: Largest number of points of the path.
            seconds: Time left before the compute deadline [s], or ``None`` for none.
            buffer: The path's arrays; rows ``k`` to the returned index − 1 are written.
            cancel: Stops the loop at the first step it reads it set, or ``None``.

        Returns:
            The first point the Python loop evaluates, with the control computed there if a
            stopping rule on the control stopped the compiled loop.
        """
        try:
            flag = None if cancel is None else cancel.array
            stop = self._native.advance(q, k, nb_steps, seconds, buffer, flag)
        finally:
            self._robot.data_changed()
        velocity = None if stop.velocity is None else np.array(stop.velocity, dtype=np.float64)
        return Advance(int(stop.step), velocity, None if stop.slack is None else float(stop.slack))


@dataclass(frozen=True)
class SphereArrays:
    """Spheres of a point-robot sweep (planar).

    Attributes:
        centers: Centers, (s, 2) [m].
        radius: Radii ``|r|``, (s,) [m].
        sign: ``-1`` for a hollow sphere, else ``1``, (s,).
        influence: Influence distances, (s,) [m].
    """

    centers: FloatArray
    radius: FloatArray
    sign: FloatArray
    influence: FloatArray


@dataclass(frozen=True)
class SweepCells:
    """The cells of a point-robot sweep.

    Attributes:
        x: Start of every cell, (m, 2) [m]; overwritten with the last point of each.
        goal: Goal of every cell, (m, 2) [m].
        alpha: Repulsive weight of every cell, (m,).
        epsilon: Step size of every cell, (m,).
        conic: 1 for a conic attractive potential, 0 for quadratic, (m,).
    """

    x: FloatArray
    goal: FloatArray
    alpha: FloatArray
    epsilon: FloatArray
    conic: FloatArray


@dataclass(frozen=True)
class SweepRule:
    """The loop settings every cell shares.

    Attributes:
        nb_steps: Largest number of points of every path.
        tolerance: A cell stops when ``||control|| < tolerance``.
        goal_tolerance: A stop this close to the goal converged [m].
    """

    nb_steps: int
    tolerance: float
    goal_tolerance: float


@dataclass(frozen=True)
class SweepStops:
    """How each cell stopped.

    Attributes:
        stop: The :data:`Stop` code per cell, (m,) int64.
        steps: Steps taken per cell, (m,) int64.
        min_clearance: Smallest clearance along each path, (m,) [m].
    """

    stop: IntArray
    steps: IntArray
    min_clearance: FloatArray

    def statuses(self) -> list[Status]:
        """The plan status of each cell."""
        return [STOP_STATUS[code] for code in self.stop.tolist()]


def sweep_point_spheres(
    spheres: SphereArrays, cells: SweepCells, rule: SweepRule, seconds: float | None
) -> SweepStops:
    """Every point-robot gradient cell among spheres, stepped together.

    Args:
        spheres: The world's spheres.
        cells: The cells; ``cells.x`` ends with each cell's final point.
        rule: The shared loop settings.
        seconds: Time left before the compute deadline [s], or ``None`` for none.
    """
    m = cells.x.shape[0]
    out = SweepStops(np.zeros(m, dtype=np.int64), np.zeros(m, dtype=np.int64), np.full(m, np.inf))
    _native.sweep_point_spheres(spheres, cells, rule, seconds, out)
    return out
