"""The compiled gradient and CLF-CBF steps against the Python loop they replace, and their
input checks."""

from __future__ import annotations

from typing import Any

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
from planners.compiled import ToolLoop, seconds_left
from planners.descent import descend
from planners.gradient import GradientController
from planners.params import ClfCbfParams
from planners.params import DescentParams as Params
from planners.result import PlanResult, Status

WORLD = load_world("sphereworld")
POINT = robots.load("point")
ARM = robots.load("two_link")


class PythonGradient(GradientController):
    """The gradient controller with every step taken by the Python loop."""

    def compiled_loop(self, problem: Problem, params: Params) -> ToolLoop | None:
        return None


class PythonClfCbf(ClfCbfController):
    """The CLF-CBF controller with every step taken by the Python loop."""

    def compiled_loop(self, problem: Problem, params: Params) -> ToolLoop | None:
        return None


def both(problem: Problem, params: DescentParams) -> tuple[PlanResult, PlanResult]:
    compiled = GradientPlanner(params, joint_limits=False).plan(problem)
    python = descend(problem, PythonGradient(), params)
    return compiled, python


def assert_same(compiled: PlanResult, python: PlanResult) -> None:
    assert (compiled.status, compiled.steps, compiled.reason) == (
        python.status,
        python.steps,
        python.reason,
    )
    np.testing.assert_allclose(compiled.path, python.path, rtol=0, atol=1e-9)
    np.testing.assert_allclose(compiled.tool_path, python.tool_path, rtol=0, atol=1e-9)
    np.testing.assert_allclose(compiled.potential, python.potential, rtol=1e-9, atol=1e-12)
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


def test_compiled_loop_is_used_only_where_it_applies() -> None:
    point = Problem.create(POINT, WORLD, WORLD.starts[0, :2], WORLD.goals[0, :2])
    body = Problem.create(ARM, WORLD, [-2.951, 1.3], WORLD.goals[1, :2], protect="body")
    params = DescentParams()
    assert isinstance(GradientController().compiled_loop(point, params), ToolLoop)
    assert GradientController(clamps_to_limits=True).compiled_loop(point, params) is None
    assert GradientController().compiled_loop(body, params) is None
    qp = ClfCbfParams()
    assert isinstance(ClfCbfController(qp, 1.0).compiled_loop(point, params), ToolLoop)
    assert ClfCbfController(qp, 1.0).compiled_loop(body, params) is None
    limits = (ARM.lower_limits, ARM.upper_limits)
    assert ClfCbfController(qp, 1.0, limits).compiled_loop(point, params) is None
    bounded = ClfCbfParams(velocity_bound=1.0)
    assert ClfCbfController(bounded, 1.0).compiled_loop(point, params) is None


def test_compiled_loop_rejects_arrays_it_cannot_read() -> None:
    problem = Problem.create(POINT, WORLD, WORLD.starts[0, :2], WORLD.goals[0, :2])
    loop = ToolLoop.gradient(problem, 0.01, 1e-3)
    n = 10
    path, tool, values, clear = np.empty((n, 2)), np.empty((n, 2)), np.empty(n), np.empty(n)
    slack = np.empty(n)
    with pytest.raises(TypeError, match="q must be a C-contiguous float64 array"):
        loop.advance(np.zeros(2, dtype=np.float32), 0, n, 1.0, path, tool, values, clear, slack)
    with pytest.raises(ValueError, match="q must have 2 values, got 3"):
        loop.advance(np.zeros(3), 0, n, 1.0, path, tool, values, clear, slack)
    with pytest.raises(ValueError, match="the path arrays must hold nb_steps points"):
        loop.advance(np.zeros(2), 0, n + 1, 1.0, path, tool, values, clear, slack)
    frozen = np.zeros(2)
    frozen.setflags(write=False)
    with pytest.raises(ValueError, match="read-only"):
        loop.advance(frozen, 0, n, 1.0, path, tool, values, clear, slack)


def test_compiled_loop_stops_at_its_deadline_and_leaves_the_point_to_python() -> None:
    problem = Problem.create(
        POINT, WORLD, WORLD.starts[0, :2], WORLD.goals[0, :2], PotentialParams(Shape.CONIC, 0.1)
    )
    loop = ToolLoop.gradient(problem, 0.01, 1e-3)
    n = 1000
    path, tool, values, clear = np.empty((n, 2)), np.empty((n, 2)), np.empty(n), np.empty(n)
    slack = np.empty(n)
    q = problem.start.copy()
    stopped = loop.advance(q, 0, n, -1.0, path, tool, values, clear, slack)
    assert (stopped.step, stopped.velocity, stopped.slack) == (0, None, None)
    np.testing.assert_array_equal(q, problem.start)
    assert (
        loop.advance(
            q, 0, n, seconds_left(float("inf"), 0.0), path, tool, values, clear, slack
        ).step
        > 0
    )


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
