"""The clearance margin: Panda plans P1–P3 judged by the independent clearance checker, the
reply's distances, starts closer than the margin, and the gradient planner's contact rule."""

from __future__ import annotations

import json
import math
from functools import cache
from typing import Any

import numpy as np
import pytest
from benchmark_modules import load as load_benchmark

import robots
from planners import (
    SPATIAL_MARGIN,
    DescentParams,
    GradientPlanner,
    PotentialParams,
    Problem,
    Shape,
    Status,
    load_world,
)
from planners.descent import evaluate
from service.errors import StartInCollisionError, error_detail
from service.planning import PlanExecutor
from service.protocol import ErrorCode, PlanResponse

PROBLEMS = ["P1", "P2", "P3"]


CLEARANCE = load_benchmark("clearance")
ARM_PROBLEMS = load_benchmark("arm_problems")


def problem(name: str) -> Any:
    """The arm problem named ``name``."""
    return next(p for p in ARM_PROBLEMS.problems() if p.name == name)


@pytest.fixture(scope="module")
def executor() -> PlanExecutor:
    return PlanExecutor("margin")


@cache
def _reply(name: str, options: str) -> PlanResponse:
    payload = ARM_PROBLEMS.request(problem(name), **json.loads(options))
    return PlanExecutor("margin-plans").plan(json.dumps(payload).encode())


def reply(name: str, **options: Any) -> PlanResponse:
    """The plan of problem ``name`` with ``options`` (planned once per test module run)."""
    return _reply(name, json.dumps(options, sort_keys=True))


def checked(name: str, path: Any) -> Any:
    """The independent checker's verdict on ``path`` among the problem's spheres."""
    return ARM_PROBLEMS.checker(problem(name)).check(np.asarray(path, dtype=float))


@pytest.mark.parametrize("name", PROBLEMS)
def test_margin_keeps_every_body_that_far_from_the_sphere(name: str) -> None:
    plan = reply(name, margin=0.03)
    assert plan.margin == 0.03 and plan.self_collision
    assert plan.status == "converged", plan.reason
    clear = checked(name, plan.path)
    assert clear.obstacle >= 0.03 - 1e-6, clear.obstacle_body
    assert clear.self_clearance >= 0.03 - 1e-6, clear.self_pair
    assert clear.within_limits


def test_without_a_margin_the_same_scenes_come_closer() -> None:
    # The check above can fail: with margin 0, P1 and P2 pass closer than 3 cm.
    for name in ("P1", "P2"):
        plan = reply(name, margin=0.0)
        assert plan.margin == 0.0
        clear = checked(name, plan.path)
        assert 0.0 < clear.obstacle < 0.03, (name, clear.obstacle)


@pytest.mark.parametrize("name", PROBLEMS)
def test_default_plans_converge_clear_by_the_default_margin(name: str) -> None:
    plan = reply(name)
    assert plan.status == "converged", plan.reason
    assert plan.margin == SPATIAL_MARGIN and plan.self_collision
    path = np.array(plan.path)
    check = ARM_PROBLEMS.checker(problem(name))
    end = check.frame_position(path[-1], ARM_PROBLEMS.TOOL_FRAME)
    assert float(np.linalg.norm(end - np.asarray(problem(name).goal))) <= 1e-3
    clear = check.check(path)
    assert clear.obstacle >= SPATIAL_MARGIN - 1e-6, clear.obstacle_body
    assert clear.self_clearance >= SPATIAL_MARGIN - 1e-6, clear.self_pair
    assert clear.within_limits


@pytest.mark.parametrize("margin", [0.03, None])
@pytest.mark.parametrize("name", PROBLEMS)
def test_reply_clearances_are_true_distances(name: str, margin: float | None) -> None:
    plan = reply(name) if margin is None else reply(name, margin=margin)
    check = ARM_PROBLEMS.checker(problem(name))
    independent = np.array([check.distances(np.asarray(q)).min() for q in plan.path])
    np.testing.assert_allclose(np.array(plan.clearance, dtype=float), independent, atol=1e-6)
    assert plan.min_clearance == pytest.approx(float(independent.min()), abs=1e-6)
    assert plan.margin == (SPATIAL_MARGIN if margin is None else margin)


def near_start() -> tuple[list[float], float, str]:
    """A configuration of P1's margin-0 plan 5 to 25 mm from the sphere: the configuration,
    its independent distance and the nearest body."""
    plan = reply("P1", margin=0.0)
    check = ARM_PROBLEMS.checker(problem("P1"))
    n_self = check.n_self
    best: tuple[float, list[float], float, str] | None = None
    for q in plan.path:
        d = check.distances(np.asarray(q))
        obstacle, self_part = d[n_self:], d[:n_self]
        k = int(np.argmin(obstacle))
        if 0.005 < obstacle[k] < 0.025 and self_part.min() > 0.03:
            gap = abs(float(obstacle[k]) - 0.015)
            if best is None or gap < best[0]:
                body = check.names[check.pairs[n_self + k][0]]
                best = (gap, np.asarray(q, dtype=float).tolist(), float(obstacle[k]), body)
    assert best is not None
    return best[1], best[2], best[3]


def test_a_start_closer_than_the_margin_is_planned_out_of_it_first(
    executor: PlanExecutor,
) -> None:
    """Clear of contact but inside the margin: the path leaves the margin, then plans."""
    start, distance, body = near_start()
    payload = ARM_PROBLEMS.request(problem("P1"), start=start, margin=0.03)
    plan = executor.plan(json.dumps(payload).encode())
    assert plan.margin == 0.03 and plan.status == "converged", plan.reason
    assert plan.path[0] == start
    (warning,) = [w for w in plan.warnings if w.startswith("the start is inside the margin")]
    assert warning.startswith(f"the start is inside the margin 0.03 m ({body} / "), warning
    assert f" at d = {distance:.4g} m): the path first leaves the margin" in warning
    check = ARM_PROBLEMS.checker(problem("P1"))
    d = np.array([check.distances(np.asarray(q))[check.n_self :].min() for q in plan.path])
    leave = int(np.flatnonzero(d > 0.03)[0])
    assert leave > 0 and d[:leave].min() >= distance - 1e-6
    assert d[leave:].min() >= 0.03 - 1e-6
    free = ARM_PROBLEMS.request(problem("P1"), start=start, margin=0.0)
    alone = executor.plan(json.dumps(free).encode())
    assert alone.margin == 0.0 and alone.status != "collision", alone.reason
    assert not [w for w in alone.warnings if "inside the margin" in w]


def test_a_start_in_contact_is_refused_with_its_distance(executor: PlanExecutor) -> None:
    start, distance, body = near_start()
    # A margin cannot make a start in contact; a ball grown into the nearest body does.
    payload = ARM_PROBLEMS.request(problem("P1"), start=start, margin=0.0)
    for sphere in payload["world"]["obstacles"]:
        sphere["radius"] += distance + 0.002
    with pytest.raises(StartInCollisionError) as caught:
        executor.plan(json.dumps(payload).encode())
    error = caught.value
    assert error.distance <= -0.002 + 1e-6
    assert error.obstacle.startswith(f"{body} / ")
    message = str(error)
    assert f"signed distance {error.distance:.6g} m <= 0" in message
    detail = error_detail(error)
    assert (detail.code, detail.field) == (ErrorCode.START_IN_COLLISION, "start")
    assert detail.message == message


POINT = robots.load("point")
WORLD = load_world("sphereworld")


def test_gradient_potential_is_infinite_within_the_margin() -> None:
    sphere = WORLD.spheres[1]
    q = np.asarray(sphere.center)[:2] + np.array([abs(sphere.radius) + 0.05, 0.0])
    values = {}
    for margin in (0.0, 0.1):
        problem = Problem.create(POINT, WORLD, q, WORLD.goals[1, :2], margin=margin, protect="tool")
        state = evaluate(problem, problem.total_potential(), problem.start)
        assert state.barrier.minimum == pytest.approx(0.05)
        assert state.barrier.h_minimum == pytest.approx(0.05 - margin)
        values[margin] = state.joint_total.value
    assert math.isfinite(values[0.0])
    assert not math.isfinite(values[0.1])  # inf or NaN: 0.05 m is contact with a 0.1 m margin
    start_problem = Problem.create(POINT, WORLD, q, WORLD.goals[1, :2], margin=0.1, protect="tool")
    result = GradientPlanner(DescentParams(epsilon=0.01, nb_steps=100)).plan(start_problem)
    assert result.status is Status.COLLISION and result.steps == 0
    assert result.reason == "the start is within the margin 0.1 m of sphere 1 (d = 0.05 m)"


def test_gradient_plan_that_enters_the_margin_ends_in_collision() -> None:
    # Straight at sphere 1 with a large step: the point jumps into the margin band.
    potential = PotentialParams(Shape.QUADRATIC, 1.0)
    params = DescentParams(epsilon=0.05, nb_steps=1000)
    start, goal = [-1.5, 0.0], [8.25, 0.0]
    problem = Problem.create(POINT, WORLD, start, goal, potential, margin=0.5, protect="tool")
    result = GradientPlanner(params).plan(problem)
    assert result.status is Status.COLLISION, result.reason
    k = result.steps
    assert k > 0 and result.failed_step == k
    assert 0.0 < result.clearance[k] < 0.5
    assert f"step {k} is within the margin 0.5 m of sphere 1" in result.reason
    assert not math.isfinite(result.potential[k])
    assert np.all(np.isfinite(result.potential[:k]))
    plain = GradientPlanner(params).plan(
        Problem.create(POINT, WORLD, start, goal, potential, protect="tool")
    )
    assert plain.path.shape[0] > k and plain.clearance[k] > 0.0
    assert math.isfinite(plain.potential[k])


@pytest.mark.parametrize(
    ("robot", "start", "goal"),
    [("point", [-7.5, 1.5], [8.25, 0.0]), ("two_link", [-2.951, 1.3], [1.0, 1.0])],
)
@pytest.mark.parametrize("planner", ["potential", "clfcbf"])
def test_planar_requests_have_no_margin_and_no_self_collision(
    executor: PlanExecutor, robot: str, start: list[float], goal: list[float], planner: str
) -> None:
    request = {"robot": robot, "planner": planner, "start": start, "goal": goal}
    plan = executor.plan(json.dumps(request).encode())
    assert plan.margin == 0.0
    assert plan.self_collision is False
