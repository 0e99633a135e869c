"""The compiled gradient and CLF-CBF steps against the Python loop they replace, and their
input checks."""

from __future__ import annotations

from dataclasses import dataclass
from importlib import import_module
from typing import Any, ClassVar

import numpy as np
import pytest
from hypothesis import event, given, settings
from hypothesis import strategies as st

import robots
from planners import (
    ClfCbfPlanner,
    DescentParams,
    GradientPlanner,
    PotentialParams,
    Problem,
    Shape,
    Sphere,
    World,
    load_world,
)
from planners.clfcbf import ClfCbfController
from planners.compiled import CompiledLoop, FieldSpec, PathBuffer, StepRule, seconds_left
from planners.descent import descend
from planners.gradient import GradientController
from planners.osqp_backend import DEFAULT_SCHEME, QpPattern
from planners.params import ClfCbfParams
from planners.params import DescentParams as Params
from planners.qp import BarrierRows, ClfRow, QpLayout, clfcbf_layout
from planners.result import PlanResult, Status

WORLD = load_world("sphereworld")
POINT = robots.load("point")
ARM = robots.load("two_link")


class PythonGradient(GradientController):
    """The gradient controller with every step taken by the Python loop."""

    def compiled_loop(self, problem: Problem, params: Params) -> CompiledLoop | None:
        return None


class PythonClfCbf(ClfCbfController):
    """The CLF-CBF controller with every step taken by the Python loop."""

    def compiled_loop(self, problem: Problem, params: Params) -> CompiledLoop | None:
        return None


def both(problem: Problem, params: DescentParams) -> tuple[PlanResult, PlanResult]:
    compiled = GradientPlanner(params, joint_limits=False).plan(problem)
    python = descend(problem, PythonGradient(), params)
    return compiled, python


def assert_same(compiled: PlanResult, python: PlanResult, potential_rtol: float = 1e-9) -> None:
    assert (compiled.status, compiled.steps, compiled.reason) == (
        python.status,
        python.steps,
        python.reason,
    )
    np.testing.assert_allclose(compiled.path, python.path, rtol=0, atol=1e-9)
    np.testing.assert_allclose(compiled.tool_path, python.tool_path, rtol=0, atol=1e-9)
    np.testing.assert_allclose(
        compiled.potential, python.potential, rtol=potential_rtol, atol=1e-12
    )
    np.testing.assert_allclose(compiled.clearance, python.clearance, rtol=0, atol=1e-9)
    if python.slack is None:
        assert compiled.slack is None
    else:
        assert compiled.slack is not None
        np.testing.assert_allclose(compiled.slack, python.slack, rtol=0, atol=1e-9)


EMPTY = World(spheres=())
G1, G2 = WORLD.goals[0, :2], WORLD.goals[1, :2]
CASES: list[tuple[robots.Robot, World, Any, Any, Shape, float, float, int]] = [
    # (robot, world, start, goal, shape, alpha, epsilon, nb_steps): every status of the loop
    (POINT, WORLD, WORLD.starts[1, :2], G2, Shape.QUADRATIC, 0.1, 0.01, 1000),
    (POINT, WORLD, WORLD.starts[0, :2], G1, Shape.CONIC, 0.1, 0.1, 1000),
    (POINT, WORLD, WORLD.starts[3, :2], G1, Shape.QUADRATIC, 50.0, 0.01, 1000),
    (POINT, WORLD, WORLD.starts[1, :2], G2, Shape.QUADRATIC, 50.0, 0.02, 1000),
    (POINT, WORLD, [3.75, 0.5], G2, Shape.QUADRATIC, 0.1, 0.01, 1000),
    (POINT, EMPTY, [1.0, 1.0], [0.0, 0.0], Shape.QUADRATIC, 0.1, 1.5, 5000),
    (ARM, WORLD, WORLD.theta_starts[2], G2, Shape.QUADRATIC, 0.005, 0.0005, 5000),
    (ARM, WORLD, WORLD.theta_starts[4], G2, Shape.QUADRATIC, 0.01, 0.001, 2000),
    (ARM, WORLD, WORLD.theta_starts[1], G2, Shape.CONIC, 0.005, 0.002, 300),
]


@pytest.mark.parametrize("case", range(len(CASES)))
def test_compiled_steps_equal_the_python_loop(case: int) -> None:
    robot, world, start, goal, shape, alpha, eps, n = CASES[case]
    problem = Problem.create(robot, world, start, goal, PotentialParams(shape, alpha))
    assert_same(*both(problem, DescentParams(epsilon=eps, nb_steps=n)))


CLF_CASES: list[tuple[robots.Robot, Any, Any, float, float, int]] = [
    # (robot, start, goal, alpha, epsilon, nb_steps): the classic runs, a long point plan,
    # the two-link arm and a start inside an obstacle
    *[(POINT, s, g, 1.0, 0.5, 20) for s in WORLD.starts[:, :2] for g in (G1, G2)],
    (POINT, WORLD.starts[2, :2], G2, 1.0, 0.05, 2000),
    (ARM, WORLD.theta_starts[2], G2, 0.005, 0.01, 600),
    (POINT, [3.75, 0.5], G2, 1.0, 0.5, 20),
]


@pytest.mark.parametrize("case", range(len(CLF_CASES)))
def test_compiled_clfcbf_steps_equal_the_python_loop(case: int) -> None:
    robot, start, goal, alpha, eps, n = CLF_CASES[case]
    problem = Problem.create(robot, WORLD, start, goal, PotentialParams(Shape.QUADRATIC, alpha))
    params = DescentParams(epsilon=eps, nb_steps=n)
    compiled = ClfCbfPlanner(params).plan(problem)
    qp = ClfCbfParams()
    python = descend(problem, PythonClfCbf(qp, qp.slack_weight(alpha)), params)
    assert_same(compiled, python)


def test_the_cases_cover_every_status_a_gradient_plan_ends_on() -> None:
    seen = set()
    for robot, world, start, goal, shape, alpha, eps, n in CASES:
        problem = Problem.create(robot, world, start, goal, PotentialParams(shape, alpha))
        seen.add(GradientPlanner(DescentParams(epsilon=eps, nb_steps=n)).plan(problem).status)
    assert seen >= {
        Status.CONVERGED,
        Status.STALLED,
        Status.MAX_STEPS,
        Status.COLLISION,
        Status.DIVERGED,
    }


def test_compiled_loop_takes_every_protection_limit_and_bound() -> None:
    point = Problem.create(POINT, WORLD, WORLD.starts[0, :2], WORLD.goals[0, :2])
    body = Problem.create(ARM, WORLD, [-2.951, 1.3], WORLD.goals[1, :2], protect="body")
    params = DescentParams()
    limits = (ARM.lower_limits, ARM.upper_limits)
    qp, bounded = ClfCbfParams(), ClfCbfParams(velocity_bound=1.0)
    for problem in (point, body):
        for controller in (
            GradientController(),
            GradientController(clamps_to_limits=True),
            ClfCbfController(qp, 1.0),
            ClfCbfController(qp, 1.0, limits),
            ClfCbfController(bounded, 1.0, limits),
        ):
            assert isinstance(controller.compiled_loop(problem, params), CompiledLoop)


def test_compiled_loop_rejects_arrays_it_cannot_read() -> None:
    problem = Problem.create(POINT, WORLD, WORLD.starts[0, :2], WORLD.goals[0, :2])
    loop = CompiledLoop.gradient(problem, StepRule(0.01, 1e-3))
    n = 10
    buffer = PathBuffer.create(n, 2, 2)
    with pytest.raises(TypeError, match="q must be a C-contiguous float64 array"):
        loop.advance(np.zeros(2, dtype=np.float32), 0, n, 1.0, buffer)
    with pytest.raises(ValueError, match="q must have 2 values, got 3"):
        loop.advance(np.zeros(3), 0, n, 1.0, buffer)
    with pytest.raises(ValueError, match="the path arrays must hold nb_steps points"):
        loop.advance(np.zeros(2), 0, n + 1, 1.0, buffer)
    frozen = np.zeros(2)
    frozen.setflags(write=False)
    with pytest.raises(ValueError, match="read-only"):
        loop.advance(frozen, 0, n, 1.0, buffer)
    with pytest.raises(ValueError, match="clip_lower and clip_upper go together"):
        CompiledLoop.gradient(problem, StepRule(0.01, 1e-3, np.zeros(2), None))
    with pytest.raises(ValueError, match="clip_lower must have 2 values, got 3"):
        CompiledLoop.gradient(problem, StepRule(0.01, 1e-3, np.zeros(3), np.ones(3)))


def test_compiled_loop_stops_at_its_deadline_and_leaves_the_point_to_python() -> None:
    problem = Problem.create(
        POINT, WORLD, WORLD.starts[0, :2], WORLD.goals[0, :2], PotentialParams(Shape.CONIC, 0.1)
    )
    loop = CompiledLoop.gradient(problem, StepRule(0.01, 1e-3))
    n = 1000
    buffer = PathBuffer.create(n, 2, 2)
    q = problem.start.copy()
    stopped = loop.advance(q, 0, n, -1.0, buffer)
    assert (stopped.step, stopped.velocity, stopped.slack) == (0, None, None)
    np.testing.assert_array_equal(q, problem.start)
    assert seconds_left(float("inf"), 0.0) is None
    assert loop.advance(q, 0, n, None, buffer).step > 0


def test_a_state_from_before_a_compiled_loop_is_refused() -> None:
    problem = Problem.create(ARM, WORLD, [-2.951, 1.3], WORLD.goals[1, :2], protect="body")
    state = ARM.kinematics(problem.start)
    problem.protection.barrier(state)  # current: accepted
    loop = CompiledLoop.gradient(problem, StepRule(0.001, 1e-3))
    loop.advance(problem.start.copy(), 0, 5, None, PathBuffer.create(5, 2, 2))
    with pytest.raises(robots.StaleStateError, match=r"compute it again with Robot\.kinematics"):
        problem.protection.barrier(state)


PANDA = robots.load("panda")
UR5 = robots.load("ur5")
Q_START = np.array([-0.9, 0.2, 0.0, -1.8, 0.0, 2.0, 0.8])
Q_GOAL = np.array([0.9, 0.2, 0.0, -1.8, 0.0, 2.0, 0.8])
BALL_WORLD = World.from_dict(
    {
        "spheres": [],
        "obstacles": [
            {"type": "sphere", "radius": 0.08, "position": [0.35, 0.0, 0.6], "influence": 0.1},
            {
                "type": "box",
                "size": [0.3, 0.3, 0.05],
                "position": [0.4, -0.3, 0.2],
                "influence": 0.1,
            },
        ],
    }
)
ENCLOSED = World.from_dict(
    {
        "spheres": [{"center": [0.0, 0.0, 0.3], "radius": -1.2, "influence": 0.3}],
        "obstacles": [
            {"type": "sphere", "radius": 0.08, "position": [0.35, 0.0, 0.6], "influence": 0.1}
        ],
    }
)


@pytest.mark.parametrize("world", [BALL_WORLD, ENCLOSED], ids=["ball+box", "enclosed"])
@pytest.mark.parametrize("bound", [None, 0.5])
def test_panda_whole_body_clfcbf_with_limits_runs_compiled_and_equals_python(
    world: World, bound: float | None
) -> None:
    problem = Problem.create(PANDA, world, Q_START, PANDA.tool_position(Q_GOAL))
    qp = ClfCbfParams(velocity_bound=bound, clf_shape=Shape.QUADRATIC)
    limits = (PANDA.lower_limits, PANDA.upper_limits)
    params = DescentParams(epsilon=0.05, nb_steps=400)
    controller = ClfCbfController(qp, 1e4, limits)
    assert isinstance(controller.compiled_loop(problem, params), CompiledLoop)
    compiled = descend(problem, controller, params)
    python = descend(problem, PythonClfCbf(qp, 1e4, limits), params)
    assert compiled.steps > 100  # the compiled loop took the plan's steps
    assert compiled.min_clearance > 0.0
    # Riding an obstacle at d ~ 1e-7 m, the repulsion (~1/d²) turns 1e-16 differences of the
    # configuration into 1e-8 relative ones of the potential; the paths agree to 1e-9.
    assert_same(compiled, python, potential_rtol=1e-6)
    assert_same(ClfCbfPlanner(params, qp).plan(problem), compiled, potential_rtol=1e-6)


@pytest.mark.parametrize("robot", [PANDA, UR5], ids=["panda", "ur5"])
def test_whole_body_gradient_clipped_to_limits_runs_compiled_and_equals_python(
    robot: robots.Robot,
) -> None:
    start = Q_START if robot is PANDA else np.array([0.3, -1.2, 1.4, -1.6, -1.5, 0.0])
    goal = PANDA.tool_position(Q_GOAL) if robot is PANDA else [0.3, 0.4, 0.4]
    problem = Problem.create(robot, BALL_WORLD, start, goal, PotentialParams(Shape.CONIC, 0.01))
    params = DescentParams(epsilon=0.01, nb_steps=600)
    compiled = GradientPlanner(params).plan(problem)
    python = descend(problem, PythonGradient(clamps_to_limits=True), params)
    assert_same(compiled, python)


SPHERE = st.tuples(
    st.floats(-8.0, 8.0), st.floats(-8.0, 8.0), st.floats(0.3, 3.0), st.floats(0.2, 3.0)
)


@settings(max_examples=400, deadline=None, derandomize=True)
@given(
    spheres=st.lists(SPHERE, min_size=0, max_size=5),
    start=st.tuples(st.floats(-10.0, 10.0), st.floats(-10.0, 10.0)),
    goal=st.tuples(st.floats(-10.0, 10.0), st.floats(-10.0, 10.0)),
    shape=st.sampled_from(list(Shape)),
    alpha=st.floats(0.01, 20.0),
    eps=st.floats(0.001, 0.5),
    clfcbf=st.booleans(),
)
def test_compiled_steps_equal_the_python_loop_on_random_worlds(
    spheres: list[tuple[float, float, float, float]],
    start: tuple[float, float],
    goal: tuple[float, float],
    shape: Shape,
    alpha: float,
    eps: float,
    clfcbf: bool,
) -> None:
    world = World(spheres=tuple(Sphere(np.array([x, y, 0.0]), r, eta) for x, y, r, eta in spheres))
    problem = Problem.create(POINT, world, start, goal, PotentialParams(shape, alpha))
    params = DescentParams(epsilon=eps, nb_steps=150)
    if clfcbf:
        qp = ClfCbfParams()
        compiled = ClfCbfPlanner(params).plan(problem)
        python = descend(problem, PythonClfCbf(qp, qp.slack_weight(alpha)), params)
    else:
        compiled, python = both(problem, params)
    event(f"{'clfcbf' if clfcbf else 'potential'} {python.status.value}")
    assert_same(compiled, python)


@dataclass(frozen=True)
class OddRows(BarrierRows):
    """A block the compiled loop does not know."""

    kind: ClassVar[str] = "odd"


def test_compiled_clfcbf_refuses_a_layout_it_cannot_fill() -> None:
    _native: Any = import_module("planners._native")

    problem = Problem.create(POINT, WORLD, WORLD.starts[0, :2], WORLD.goals[0, :2])
    rule = StepRule(0.5, 1e-3)
    n = problem.protection.n_rows
    odd = QpLayout(2, (ClfRow(1.0), OddRows(n, 1.0)), 1.0)
    with pytest.raises(ValueError, match=r"^the compiled loop has no block 'odd'$"):
        CompiledLoop.clfcbf(problem, rule, odd)
    short = QpLayout(2, (ClfRow(1.0), BarrierRows(n - 1, 1.0)), 1.0)
    with pytest.raises(ValueError, match=r"^the barrier block's rows are not the field's$"):
        CompiledLoop.clfcbf(problem, rule, short)
    layout = clfcbf_layout(2, n, 1.0, 1.0, 1.0)
    structure = np.ones((layout.n_rows, 3), dtype=bool)
    structure[2, 1] = False  # an entry of a barrier row
    lacking = QpPattern.create(structure, 1.0)
    with pytest.raises(ValueError, match=r"^the layout.s pattern lacks entries its blocks write$"):
        _native.ClfCbfLoop(FieldSpec.of(problem), rule, layout, lacking, DEFAULT_SCHEME)
