"""The data behind the classic report's figures, computed with the planners.

It is kept apart from the drawing (:mod:`figures.drawing`) so that it can be checked against
the planners. Besides the parameter sets of :mod:`planners.classic`, this module holds the
report's other sets as data (:data:`CONIC_FINE`, :data:`CONIC_COARSE`, :data:`QUADRATIC_STRONG`,
:data:`QUADRATIC_STRONG_COARSE`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin
from numpy.typing import NDArray

import robots
from armplan.rrt import RrtConnectPlanner, RrtParams
from planners.classic import ARM_GRADIENT, POINT_CLFCBF, POINT_GRADIENT, Scenario
from planners.clfcbf import ClfCbfController
from planners.descent import evaluate
from planners.osqp_backend import QpSolver
from planners.params import ClfCbfParams, DescentParams, PotentialParams
from planners.potentials import Potential, Shape
from planners.problem import Problem
from planners.result import PlanResult
from planners.sampling import arclength_indices
from planners.sweep import SweepGrid, SweepResult, sweep
from planners.world import Sphere, World
from robots.outlines import link1_outline, link2_outline

FloatArray = NDArray[np.float64]

ParameterSet = tuple[PotentialParams, DescentParams]
"""Potential and descent parameters of one classic run."""

CONIC_FINE: ParameterSet = (
    PotentialParams(Shape.CONIC, 0.1),
    DescentParams(epsilon=0.01, nb_steps=5000),
)
"""Point robot, gradient planner: conic, α = 0.1, ε = 0.01 (reaches both goals)."""
CONIC_COARSE: ParameterSet = (
    PotentialParams(Shape.CONIC, 0.1),
    DescentParams(epsilon=0.1, nb_steps=1000),
)
"""Point robot, gradient planner: conic, α = 0.1, ε = 0.1 (faster, chatters at the goal)."""
QUADRATIC_STRONG: ParameterSet = (
    PotentialParams(Shape.QUADRATIC, 50.0),
    DescentParams(epsilon=0.01, nb_steps=5000),
)
"""Point robot, gradient planner: quadratic, α = 50, ε = 0.01 (stops short of g1)."""
QUADRATIC_STRONG_COARSE: ParameterSet = (
    PotentialParams(Shape.QUADRATIC, 50.0),
    DescentParams(epsilon=0.02, nb_steps=5000),
)
"""Point robot, gradient planner: quadratic, α = 50, ε = 0.02 (some starts jump into obstacles)."""

SUCCESS_MAP_GRID = SweepGrid(
    repulsive_weights=(0.05, 0.1, 0.5, 1.0, 5.0, 10.0, 50.0),
    epsilons=(0.005, 0.01, 0.02, 0.05, 0.1),
    shapes=(Shape.CONIC, Shape.QUADRATIC),
    nb_steps=5000,
)
"""Point robot, gradient planner: the α × ε × shape grid of the sweep success map (figure 18)."""

SIGN_SAMPLES = 100
"""Random points per sphere of figure 1."""
SIGN_SEED = 0
"""Seed of figure 1's random points."""
SIGN_HALF_WIDTH = 2.0
"""Figure 1's points are uniform in [-w, w]² [m]."""
ARM_FRAMES = 12
"""Configurations drawn along each arm plan."""


@dataclass(frozen=True)
class Grid:
    """A regular grid over the plane z = 0.

    Attributes:
        x: Abscissae, shape (nx,) [m].
        y: Ordinates, shape (ny,) [m].
    """

    x: FloatArray
    y: FloatArray

    @classmethod
    def over(cls, world: World, points: int, margin: float = 0.5) -> Grid:
        """A ``points`` × ``points`` grid covering the world's spheres plus ``margin`` [m]."""
        if points < 2:
            raise ValueError(f"a grid needs at least 2 points per axis, got {points}")
        lo = np.min([s.center[:2] - abs(s.radius) for s in world.spheres], axis=0) - margin
        hi = np.max([s.center[:2] + abs(s.radius) for s in world.spheres], axis=0) + margin
        return cls(np.linspace(lo[0], hi[0], points), np.linspace(lo[1], hi[1], points))

    @property
    def shape(self) -> tuple[int, int]:
        """(ny, nx)."""
        return (self.y.size, self.x.size)

    def points3(self) -> FloatArray:
        """Every grid point as (ny·nx, 3) with z = 0, row-major in y then x [m]."""
        xx, yy = np.meshgrid(self.x, self.y)
        return np.column_stack([xx.ravel(), yy.ravel(), np.zeros(xx.size)])


@dataclass(frozen=True)
class SignSample:
    """Random points and the sign of one sphere's distance at them (figure 1).

    Attributes:
        sphere: The sphere.
        points: The points, shape (n, 2) [m].
        distance: Signed distance at each point, shape (n,) [m].
    """

    sphere: Sphere
    points: FloatArray
    distance: FloatArray


@dataclass(frozen=True)
class FieldData:
    """A potential's value and gradient on a grid (figures 3–5 and 11–13).

    Attributes:
        label: What the field is, with its parameters.
        grid: Where it is evaluated.
        value: Potential, shape (ny, nx) (NaN where undefined).
        gradient: Gradient in the plane, shape (ny, nx, 2).
    """

    label: str
    grid: Grid
    value: FloatArray
    gradient: FloatArray


@dataclass(frozen=True)
class PathRun:
    """One plan of a parameter set.

    Attributes:
        scenario: Robot, planner, start, goal and parameters.
        result: What the planner returned.
    """

    scenario: Scenario
    result: PlanResult


@dataclass(frozen=True)
class PathSet:
    """The plans of one parameter set from every start to the chosen goals.

    Attributes:
        label: The parameter set, for legends and titles.
        runs: One plan per (goal, start), goals outermost.
    """

    label: str
    runs: tuple[PathRun, ...]

    def for_goal(self, goal: int) -> tuple[PathRun, ...]:
        """The plans to goal index ``goal``."""
        return tuple(r for r in self.runs if r.scenario.goal == goal)

    @property
    def goals(self) -> tuple[int, ...]:
        """Goal indices in the order of the runs."""
        return tuple(dict.fromkeys(r.scenario.goal for r in self.runs))


@dataclass(frozen=True)
class ControlField:
    """The CLF-CBF control ``u*(x)`` on a grid for the point robot (figure 16).

    Attributes:
        label: Goal and parameters.
        grid: Where the QP is solved.
        goal: The goal, shape (2,) [m].
        velocity: ``u*``, shape (ny, nx, 2) [m/s]; NaN inside obstacles or where the QP failed.
        slack: CLF slack ``δ``, shape (ny, nx); NaN where ``velocity`` is.
    """

    label: str
    grid: Grid
    goal: FloatArray
    velocity: FloatArray
    slack: FloatArray


@dataclass(frozen=True)
class ArmPanel:
    """One two-link plan with the link outlines at configurations along it (figure 17).

    Attributes:
        run: The plan.
        frames: Indices into the path of the drawn configurations, evenly spread along the
            path's arc length in joint space.
        link1: Link 1's outline at each frame, world frame, shape (k, n1, 2) [m].
        link2: Link 2's outline at each frame, world frame, shape (k, n2, 2) [m].
        tool: Tool position at each frame from the link 2 placement, shape (k, 2) [m].
    """

    run: PathRun
    frames: NDArray[np.int64]
    link1: FloatArray
    link2: FloatArray
    tool: FloatArray


@dataclass(frozen=True)
class SuccessMap:
    """The fraction of a sweep's start × goal plans that reach the goal, per cell (figure 18).

    Attributes:
        sweep: The sweep (gradient planner only).
        fraction: Plans that reach the goal (:meth:`planners.sweep.SweepCell.goal_reached`)
            over all start × goal plans, shape (shapes, α, ε), in the grid's order.
    """

    sweep: SweepResult
    fraction: FloatArray


def success_map(
    world: World, robot: robots.Robot, grid: SweepGrid = SUCCESS_MAP_GRID
) -> SuccessMap:
    """Sweep ``grid`` over every start × goal of ``world`` and count the plans that arrive.

    Args:
        world: The obstacles, starts and goals.
        robot: The robot (the point robot's cells run as arrays).
        grid: The parameters to cross, with the gradient planner only.

    Raises:
        ValueError: ``grid`` has another planner than ``potential`` or several planners.
    """
    if grid.planners != ("potential",):
        raise ValueError(
            f"a success map is drawn for the gradient planner only, got {grid.planners}"
        )
    result = sweep(robot, world, grid)
    shape = (len(grid.shapes), len(grid.repulsive_weights), len(grid.epsilons))
    reached = np.array([c.goal_reached(grid.goal_tolerance) for c in result.cells], dtype=float)
    fraction = reached.reshape(*shape, -1).mean(axis=-1)
    return SuccessMap(result, fraction)


def describe(params: ParameterSet, planner: str = "potential") -> str:
    """A parameter set in words, e.g. ``quadratic, α = 0.1, ε = 0.01, 1000 steps``."""
    pot, desc = params
    text = (
        f"{pot.shape.value}, α = {pot.repulsive_weight:g}, ε = {desc.epsilon:g}, "
        f"{desc.nb_steps} steps"
    )
    return f"CLF-CBF, {text}" if planner == "clfcbf" else text


def sign_samples(
    n: int = SIGN_SAMPLES, seed: int = SIGN_SEED, half_width: float = SIGN_HALF_WIDTH
) -> tuple[SignSample, SignSample]:
    """Random points around a filled and a hollow unit sphere, with the signed distances.

    Args:
        n: Points per sphere.
        seed: Seed of the generator (``np.random.default_rng``).
        half_width: Points are uniform in ``[-half_width, half_width]²`` [m].
    """
    rng = np.random.default_rng(seed)
    out = []
    for radius in (1.0, -1.0):
        sphere = Sphere(np.zeros(3), radius, 1.0)
        world = World(spheres=(sphere,))
        pts = rng.uniform(-half_width, half_width, size=(n, 2))
        dist = np.array([world.clearance(np.append(p, 0.0)).distance[0] for p in pts])
        out.append(SignSample(sphere, pts, dist))
    return out[0], out[1]


def potential_field(potential: Potential, grid: Grid, label: str) -> FieldData:
    """Value and gradient of a task-space potential at every grid point."""
    pts = grid.points3()
    value = np.empty(len(pts))
    grad = np.empty((len(pts), 2))
    for i, p in enumerate(pts):
        pv = potential.compute(p)
        value[i] = pv.value
        grad[i] = pv.gradient[:2]
    ny, nx = grid.shape
    return FieldData(label, grid, value.reshape(ny, nx), grad.reshape(ny, nx, 2))


def path_set(
    world: World,
    robot: robots.Robot,
    params: ParameterSet,
    planner: str = "potential",
    goals: tuple[int, ...] = (0, 1),
    clfcbf: ClfCbfParams | None = None,
) -> PathSet:
    """Plan from every start of ``world`` to each goal in ``goals`` with one parameter set.

    Args:
        world: The sphere world (its starts, theta starts and goals are used).
        robot: ``point`` or ``two_link``.
        params: Potential and descent parameters.
        planner: ``potential`` or ``clfcbf``.
        goals: Goal indices.
        clfcbf: QP weights of the CLF-CBF planner (its defaults if omitted).
    """
    pot, desc = params
    starts = world.theta_starts if robot.name == "two_link" else world.starts
    runs = []
    for g in goals:
        for s in range(len(starts)):
            sc = Scenario(robot.name, planner, s, g, pot, desc, clfcbf)
            runs.append(PathRun(sc, sc.run(world, robot)))
    return PathSet(describe(params, planner), tuple(runs))


FALLBACK_SEED = 0
"""Seed of figure 19's fallback plans."""


def fallback_paths(world: World, robot: robots.Robot) -> tuple[PathSet, PathSet]:
    """Figure 19: the gradient planner's plans to g1 at α = 50, and the fallback's.

    The same five problems (:data:`QUADRATIC_STRONG`, every start to g1): first as the
    gradient planner ends them (stalled before g1), then as RRT-Connect plans them
    (seed :data:`FALLBACK_SEED`), which is what a request with ``"fallback": "rrtconnect"``
    answers.
    """
    local = path_set(world, robot, QUADRATIC_STRONG, goals=(0,))
    planner = RrtConnectPlanner(RrtParams(seed=FALLBACK_SEED))
    runs = tuple(
        PathRun(run.scenario, planner.plan(run.scenario.problem(world, robot)))
        for run in local.runs
    )
    return local, PathSet(f"RRT-Connect fallback, seed {FALLBACK_SEED}", runs)


def control_field(
    world: World,
    robot: robots.Robot,
    goal: int,
    grid: Grid,
    params: ParameterSet = POINT_CLFCBF,
    clfcbf: ClfCbfParams | None = None,
) -> ControlField:
    """The CLF-CBF control at every grid point, one fresh QP per point.

    The QP is the planner's own (:meth:`ClfCbfController.build` solved by :class:`QpSolver`),
    so ``u*(x)`` is the first step a CLF-CBF plan from ``x`` takes.

    Args:
        world: The obstacles and goals.
        robot: The point robot.
        goal: Goal index.
        grid: Where to solve.
        params: Potential parameters (and the descent's, for the label).
        clfcbf: QP weights; the defaults if omitted.
    """
    weights = clfcbf or ClfCbfParams()
    pot, _ = params
    goal2 = world.goals[goal, :2]
    controller = ClfCbfController(weights, weights.slack_weight(pot.repulsive_weight))
    pts = grid.points3()
    vel = np.full((len(pts), 2), np.nan)
    slack = np.full(len(pts), np.nan)
    for i, p in enumerate(pts):
        if world.clearance(p).minimum <= 0.0:
            continue
        problem = Problem.create(robot, world, p[:2], goal2, pot)
        state = evaluate(problem, problem.total_potential(), problem.start)
        data = controller.build(state)
        sol = QpSolver(data).solve(data)
        if sol.velocity is not None:
            vel[i] = sol.velocity
            slack[i] = sol.slack
    ny, nx = grid.shape
    label = f"g{goal + 1}, quadratic, α = m = {controller.slack_weight:g}, c_V = {weights.c_v:g}"
    label += f", c_h = {weights.c_h:g}"
    return ControlField(label, grid, goal2.copy(), vel.reshape(ny, nx, 2), slack.reshape(ny, nx))


def _placed(placement: pin.SE3, outline: FloatArray) -> FloatArray:
    pts = np.column_stack([outline, np.zeros(len(outline))])
    world_pts = pts @ np.asarray(placement.rotation).T + np.asarray(placement.translation)
    return np.asarray(world_pts[:, :2], dtype=float)


def arm_panels(
    world: World, robot: robots.Robot, params: ParameterSet = ARM_GRADIENT, goal: int = 1
) -> tuple[ArmPanel, ...]:
    """Two-link plans from every theta start, with the link outlines along each path.

    The outlines are placed with Pinocchio's joint placements, link 1 in the frame of
    ``joint1`` and link 2 in the frame of ``joint2``.
    """
    runs = path_set(world, robot, params, goals=(goal,)).runs
    model = robot.model
    data = model.createData()
    j1, j2 = model.getJointId("joint1"), model.getJointId("joint2")
    tool_offset = np.asarray(model.frames[robot.tool_frame_id].placement.translation)
    outline1, outline2 = link1_outline(), link2_outline()
    panels = []
    for run in runs:
        frames = arclength_indices(run.result.path, ARM_FRAMES)
        l1, l2, tool = [], [], []
        for k in frames:
            pin.forwardKinematics(model, data, run.result.path[k])
            l1.append(_placed(data.oMi[j1], outline1))
            l2.append(_placed(data.oMi[j2], outline2))
            tool.append(_placed(data.oMi[j2], tool_offset[None, :2])[0])
        panels.append(ArmPanel(run, frames, np.array(l1), np.array(l2), np.array(tool)))
    return tuple(panels)


__all__ = [
    "ARM_GRADIENT",
    "CONIC_COARSE",
    "CONIC_FINE",
    "FALLBACK_SEED",
    "POINT_CLFCBF",
    "POINT_GRADIENT",
    "QUADRATIC_STRONG",
    "QUADRATIC_STRONG_COARSE",
    "SUCCESS_MAP_GRID",
    "ArmPanel",
    "ControlField",
    "FieldData",
    "Grid",
    "ParameterSet",
    "PathRun",
    "PathSet",
    "SignSample",
    "SuccessMap",
    "arm_panels",
    "control_field",
    "describe",
    "path_set",
    "potential_field",
    "sign_samples",
    "success_map",
]
