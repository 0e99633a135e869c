"""Parameter sweeps: one plan per (planner, shape, α, ε, start, goal) cell of a grid.

For the point robot in a sphere world the gradient planner's cells run all at once: the
descent loop of :mod:`planners.descent` stepping every cell together in compiled code
(:func:`planners.compiled.sweep_point_spheres`), with the closed-form
sphere distances (``d = ||x − c|| − r``, negated for a hollow sphere, gradient ``±(x − c)/||x −
c||``, the zero vector at the center), which coal gives for a point and a sphere. Every other
cell is planned one at a time by its planner.
"""

from __future__ import annotations

import dataclasses
import itertools
import math
import time
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from planners.cancel import CancelFlag
from planners.compiled import (
    SphereArrays,
    SweepCells,
    SweepRule,
    seconds_left,
    sweep_point_spheres,
)
from planners.exceptions import InvalidParameterError, UnknownChoiceError
from planners.gradient import GradientPlanner
from planners.params import DescentParams, PotentialParams
from planners.potentials import Shape
from planners.problem import Problem
from planners.registry import PLANNER_NAMES, PLANNERS
from planners.result import Status
from planners.world import World
from robots import Robot

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class SweepGrid:
    """The parameters a sweep crosses, and the loop settings every cell shares.

    Attributes:
        repulsive_weights: Values of ``α``.
        epsilons: Values of the step size ``ε``.
        shapes: Attractive shapes.
        planners: ``potential`` and/or ``clfcbf``.
        nb_steps: Largest number of points of every path.
        tolerance: Stop when ``||control|| < tolerance``.
        goal_tolerance: A stop this close to the goal is ``converged`` [m].
        time_limit: Compute deadline of the whole sweep [s]; the cells still running when it
            passes end ``timed_out``, and the cells not started yet end ``timed_out`` at their
            start. ``None`` for none.
    """

    repulsive_weights: tuple[float, ...]
    epsilons: tuple[float, ...]
    shapes: tuple[Shape, ...] = (Shape.QUADRATIC,)
    planners: tuple[str, ...] = (GradientPlanner.name,)
    nb_steps: int = 1000
    tolerance: float = 1e-3
    goal_tolerance: float = 0.01
    time_limit: float | None = None

    def __post_init__(self) -> None:
        object.__setattr__(self, "shapes", tuple(Shape.parse(s) for s in self.shapes))
        for name in self.planners:
            if name not in PLANNERS:
                raise UnknownChoiceError("planner", name, list(PLANNER_NAMES))
        for alpha in self.repulsive_weights:
            PotentialParams(Shape.QUADRATIC, alpha)
        for eps in self.epsilons:
            self.descent(eps)
        if self.time_limit is not None:
            DescentParams(time_limit=self.time_limit)

    def descent(self, epsilon: float) -> DescentParams:
        """The loop parameters of a cell with step size ``epsilon``."""
        return DescentParams(
            epsilon=epsilon,
            nb_steps=self.nb_steps,
            tolerance=self.tolerance,
            goal_tolerance=self.goal_tolerance,
        )

    @property
    def n_parameter_cells(self) -> int:
        """Number of (planner, shape, α, ε) combinations."""
        return (
            len(self.planners) * len(self.shapes) * len(self.repulsive_weights) * len(self.epsilons)
        )


@dataclass(frozen=True)
class SweepCase:
    """The parameters of one cell.

    Attributes:
        planner: ``potential`` or ``clfcbf``.
        shape: Attractive shape.
        repulsive_weight: ``α``.
        epsilon: Step size ``ε``.
        start: Index of the start in the world's starts (point) or theta starts (arm).
        goal: Index of the goal in the world's goals.
    """

    planner: str
    shape: Shape
    repulsive_weight: float
    epsilon: float
    start: int
    goal: int


@dataclass(frozen=True)
class SweepCell(SweepCase):
    """The outcome of one cell: its parameters, then these.

    Attributes:
        status: Why the plan stopped.
        steps: Number of steps taken.
        min_clearance: Smallest clearance along the path [m].
        final_distance: Distance from the last tool position to the goal [m].
        final: Last configuration of the path.
    """

    status: Status
    steps: int
    min_clearance: float
    final_distance: float
    final: tuple[float, ...]

    def goal_reached(self, goal_tolerance: float) -> bool:
        """Whether the plan ended within ``goal_tolerance`` [m] of the goal without failing.

        A ``collision`` or ``diverged`` plan never reaches the goal.
        """
        if self.status in (Status.COLLISION, Status.DIVERGED):
            return False
        return self.final_distance <= goal_tolerance


@dataclass(frozen=True)
class SweepResult:
    """Every cell of a sweep, in grid order (planner, shape, α, ε, start, goal).

    Attributes:
        robot: Robot name.
        world: World name.
        grid: The grid.
        cells: One entry per cell.
        batched: How many cells ran together as arrays (the rest one at a time).
    """

    robot: str
    world: str
    grid: SweepGrid
    cells: tuple[SweepCell, ...]
    batched: int


def _starts(robot: Robot, world: World) -> FloatArray:
    """The world's starts for ``robot``: joint angles for the two-link arm, else points."""
    return world.theta_starts if robot.name == "two_link" else world.starts[:, :2]


def _indices(chosen: Sequence[int] | None, count: int, field: str) -> tuple[int, ...]:
    """``chosen`` (every index below ``count`` if ``None``), each checked to be in range."""
    if chosen is None:
        return tuple(range(count))
    for i, index in enumerate(chosen):
        if not 0 <= index < count:
            raise InvalidParameterError(
                f"{field}[{i}]", index, f"an index of the world's {count} {field}, 0 to {count - 1}"
            )
    return tuple(chosen)


def sweep_pairs(
    robot: Robot,
    world: World,
    starts: Sequence[int] | None = None,
    goals: Sequence[int] | None = None,
) -> tuple[tuple[int, ...], tuple[int, ...]]:
    """The start and goal indices a sweep plans between.

    Args:
        robot: The robot (the two-link arm starts from the world's theta starts).
        world: The world, with its starts and goals.
        starts: Indices of the starts; every start if omitted.
        goals: Indices of the goals; every goal if omitted.

    Raises:
        InvalidParameterError: An index is not one of the world's starts or goals.
    """
    return (
        _indices(starts, len(_starts(robot, world)), "starts"),
        _indices(goals, len(world.goals), "goals"),
    )


def _cases(grid: SweepGrid, starts: tuple[int, ...], goals: tuple[int, ...]) -> list[SweepCase]:
    return [
        SweepCase(*params, s, g)
        for params in itertools.product(
            grid.planners, grid.shapes, grid.repulsive_weights, grid.epsilons
        )
        for s in starts
        for g in goals
    ]


def _batchable(robot: Robot, world: World) -> bool:
    """Whether the point robot's gradient cells can run as arrays in this world."""
    return robot.name == "point" and not world.solids


def plan_cell(
    robot: Robot,
    world: World,
    grid: SweepGrid,
    case: SweepCase | SweepCell,
    deadline: float = math.inf,
    cancel: CancelFlag | None = None,
) -> SweepCell:
    """One cell planned on its own by its planner (``case`` may be a cell of a sweep).

    Args:
        robot: The robot.
        world: The obstacles, starts and goals.
        grid: The sweep's parameters.
        case: The cell's parameters, start and goal.
        deadline: ``time.perf_counter()`` value past which the plan stops ``timed_out``.
        cancel: Once set, the plan stops ``cancelled`` at its next step; ``None`` for none.
    """
    starts = _starts(robot, world)
    problem = Problem.create(
        robot,
        world,
        starts[case.start],
        world.goals[case.goal, : robot.task_dim],
        PotentialParams(case.shape, case.repulsive_weight),
    )
    descent = grid.descent(case.epsilon)
    if math.isfinite(deadline):
        left = max(deadline - time.perf_counter(), 1e-9)
        descent = dataclasses.replace(descent, time_limit=left)
    r = PLANNERS[case.planner](descent).plan(problem, cancel)
    return SweepCell(
        case.planner,
        case.shape,
        case.repulsive_weight,
        case.epsilon,
        case.start,
        case.goal,
        r.status,
        r.steps,
        r.min_clearance,
        r.final_distance,
        tuple(float(v) for v in r.path[-1]),
    )


def _batch(
    world: World, grid: SweepGrid, cases: list[SweepCase], deadline: float = math.inf
) -> list[SweepCell]:
    """The point robot's gradient cells, all at once (see the module documentation).

    The cells still running at ``deadline`` (a ``time.perf_counter()`` value) end
    ``timed_out``.
    """
    m = len(cases)
    spheres = world.spheres
    x = np.array([world.starts[c.start, :2] for c in cases], dtype=np.float64).reshape(m, 2)
    goal = np.array([world.goals[c.goal, :2] for c in cases], dtype=np.float64).reshape(m, 2)
    stops = sweep_point_spheres(
        SphereArrays(
            np.array([s.center[:2] for s in spheres], dtype=np.float64).reshape(-1, 2),
            np.array([abs(s.radius) for s in spheres], dtype=np.float64),
            np.array([-1.0 if s.hollow else 1.0 for s in spheres]),
            np.ascontiguousarray(world.influence, dtype=np.float64),
        ),
        SweepCells(
            x,
            goal,
            np.array([c.repulsive_weight for c in cases], dtype=np.float64),
            np.array([c.epsilon for c in cases], dtype=np.float64),
            np.array([1.0 if c.shape is Shape.CONIC else 0.0 for c in cases]),
        ),
        SweepRule(grid.nb_steps, grid.tolerance, grid.goal_tolerance),
        seconds_left(deadline, time.perf_counter()),
    )
    e = x - goal
    distance = np.sqrt(e[:, 0] * e[:, 0] + e[:, 1] * e[:, 1]).tolist()
    finals, clear = x.tolist(), stops.min_clearance.tolist()
    out = [
        SweepCell(
            c.planner,
            c.shape,
            c.repulsive_weight,
            c.epsilon,
            c.start,
            c.goal,
            status,
            n,
            clear[i],
            distance[i],
            tuple(finals[i]),
        )
        for i, (c, status, n) in enumerate(
            zip(cases, stops.statuses(), stops.steps.tolist(), strict=True)
        )
    ]
    return out


def sweep(
    robot: Robot,
    world: World,
    grid: SweepGrid,
    starts: Sequence[int] | None = None,
    goals: Sequence[int] | None = None,
    cancel: CancelFlag | None = None,
) -> SweepResult:
    """Plan every cell of ``grid`` for every start × goal of ``world``.

    Args:
        robot: The robot; the point robot's gradient cells run together as arrays.
        world: The obstacles, with its starts (point robot) or theta starts (two-link arm)
            and goals.
        grid: The parameters to cross.
        starts: Indices of the starts to plan from; every start if omitted.
        goals: Indices of the goals to plan to; every goal if omitted.
        cancel: Once set, the cells planned one at a time stop ``cancelled`` (the one in
            progress at its next step, the later ones at their first); the point robot's
            batched cells, which take milliseconds, are not cancelled.

    Returns:
        Every cell's status, steps, clearance and final point, in grid order.

    Raises:
        InvalidParameterError: A start or goal index is not one of the world's.
    """
    cases = _cases(grid, *sweep_pairs(robot, world, starts, goals))
    deadline = math.inf if grid.time_limit is None else time.perf_counter() + grid.time_limit
    batch = [
        i
        for i, c in enumerate(cases)
        if c.planner == GradientPlanner.name and _batchable(robot, world)
    ]
    cells: list[SweepCell | None] = [None] * len(cases)
    for i, cell in zip(
        batch, _batch(world, grid, [cases[i] for i in batch], deadline), strict=True
    ):
        cells[i] = cell
    for i, c in enumerate(cases):
        if cells[i] is None:
            cells[i] = plan_cell(robot, world, grid, c, deadline, cancel)
    return SweepResult(
        robot.name, world.name, grid, tuple(c for c in cells if c is not None), len(batch)
    )
