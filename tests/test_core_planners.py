"""Planners on the classic sphere world: each finding of the classic report, and every status."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

import robots
from planners import (
    ClfCbfPlanner,
    DescentParams,
    GradientPlanner,
    InvalidParameterError,
    PlanResult,
    PotentialParams,
    Problem,
    Shape,
    Sphere,
    Status,
    World,
    load_world,
)

WORLD = load_world("sphereworld")
POINT = robots.load("point")
ARM = robots.load("two_link")
G1, G2 = 0, 1


def gradient_plan(
    start: int,
    goal: int,
    shape: Shape,
    alpha: float,
    epsilon: float,
    nb_steps: int = 1000,
    robot: robots.Robot = POINT,
) -> PlanResult:
    starts = WORLD.theta_starts if robot is ARM else WORLD.starts[:, :2]
    problem = Problem.create(
        robot, WORLD, starts[start], WORLD.goals[goal, :2], PotentialParams(shape, alpha)
    )
    return GradientPlanner(DescentParams(epsilon=epsilon, nb_steps=nb_steps)).plan(problem)


def first_within(result: PlanResult, goal: int, radius: float) -> int:
    dist = np.linalg.norm(result.tool_path - WORLD.goals[goal, :2], axis=1)
    return int(np.argmax(dist <= radius)) if np.any(dist <= radius) else len(dist)


STARTS = range(5)
GOALS = (G1, G2)


# Finding 1: conic, α = 0.1 reaches both goals with ε = 0.01 and ε = 0.1; the larger step is
# faster and chatters around the goal.
@pytest.mark.parametrize("goal", GOALS)
def test_conic_reaches_both_goals_and_large_step_chatters(goal: int) -> None:
    for start in STARTS:
        small = gradient_plan(start, goal, Shape.CONIC, 0.1, 0.01, 5000)
        large = gradient_plan(start, goal, Shape.CONIC, 0.1, 0.1, 5000)
        assert small.goal_reached, small.reason
        assert large.final_distance <= 1.5 * 0.1
        assert first_within(large, goal, 0.2) < first_within(small, goal, 0.2)
        # chattering: the conic gradient has unit norm, so the tolerance rule never stops it
        assert large.status is Status.MAX_STEPS
        tail = np.linalg.norm(large.tool_path[-200:] - WORLD.goals[goal, :2], axis=1)
        assert tail.max() <= 0.2
        assert np.any(np.diff(tail) > 0.0)
        assert np.linalg.norm(np.diff(large.tool_path[-50:], axis=0), axis=1).min() > 0.05


# Finding 2: quadratic, α = 0.1, ε = 0.01 converges faster than conic, on the tolerance rule.
def test_quadratic_stops_on_the_tolerance_rule_faster_than_conic() -> None:
    for start in STARTS:
        quad = gradient_plan(start, G2, Shape.QUADRATIC, 0.1, 0.01)
        conic = gradient_plan(start, G2, Shape.CONIC, 0.1, 0.01, 5000)
        assert quad.status is Status.CONVERGED, quad.reason
        assert quad.final_distance < 1e-3
        assert quad.steps < first_within(conic, G2, 1e-2)
        assert conic.status is Status.MAX_STEPS


# Finding 3: quadratic, α = 50, ε = 0.01 is slower, keeps further from obstacles, and stops
# short of g1.
def test_large_repulsive_weight_stalls_short_of_g1() -> None:
    for start in STARTS:
        result = gradient_plan(start, G1, Shape.QUADRATIC, 50.0, 0.01)
        assert result.status is Status.STALLED, result.reason
        assert result.final_distance > 0.4
        assert "stalled" in result.reason and "local minimum" in result.reason


def test_large_repulsive_weight_is_slower_and_keeps_further_away() -> None:
    strong = [gradient_plan(s, G2, Shape.QUADRATIC, 50.0, 0.01) for s in STARTS]
    weak = [gradient_plan(s, G2, Shape.QUADRATIC, 0.1, 0.01) for s in STARTS]
    assert all(r.status is Status.CONVERGED for r in strong)
    assert all(a.steps >= b.steps for a, b in zip(strong, weak, strict=True))
    assert sum(a.steps for a in strong) > sum(b.steps for b in weak)
    assert all(a.min_clearance >= b.min_clearance for a, b in zip(strong, weak, strict=True))
    assert sum(a.min_clearance for a in strong) > sum(b.min_clearance for b in weak) + 1.0


# Finding 4: quadratic, α = 50, ε = 0.02 sends some starts into an obstacle; ε = 0.01 saves them.
def test_large_weight_with_large_step_collides_and_smaller_step_recovers() -> None:
    coarse = [gradient_plan(s, G2, Shape.QUADRATIC, 50.0, 0.02) for s in STARTS]
    fine = [gradient_plan(s, G2, Shape.QUADRATIC, 50.0, 0.01) for s in STARTS]
    collided = [r for r in coarse if r.status is Status.COLLISION]
    assert collided
    for r in collided:
        assert r.min_clearance < 0.0
        assert r.failed_step == r.steps
        assert np.isnan(r.potential[-1])
        # "goes crazy": U stops decreasing before the path jumps into the obstacle
        assert np.any(np.diff(r.potential[:-1]) > 0.0)
    assert all(r.status is Status.CONVERGED for r in fine)


# Finding 5: a successful run has U decreasing to (near) zero; a failed one shows jumps.
def test_successful_run_has_decreasing_potential_and_failed_one_jumps() -> None:
    for start in STARTS:
        good = gradient_plan(start, G2, Shape.QUADRATIC, 50.0, 0.01)
        assert good.status is Status.CONVERGED
        assert np.all(np.diff(good.potential) < 0.0)
        assert good.potential[-1] < 1e-6
        bad = gradient_plan(start, G2, Shape.QUADRATIC, 50.0, 0.02)
        if bad.status is Status.COLLISION:
            assert np.max(np.diff(bad.potential[:-1])) > 1.0


# CLF-CBF, quadratic, α = 1, ε = 0.5, 20 steps: approaches both goals, never enters an obstacle.
@pytest.mark.parametrize("goal", GOALS)
def test_clfcbf_approaches_goals_without_entering_obstacles(goal: int) -> None:
    for start in STARTS:
        problem = Problem.create(
            POINT,
            WORLD,
            WORLD.starts[start, :2],
            WORLD.goals[goal, :2],
            PotentialParams(Shape.QUADRATIC, 1.0),
        )
        r = ClfCbfPlanner(DescentParams(epsilon=0.5, nb_steps=20)).plan(problem)
        assert r.status in (Status.MAX_STEPS, Status.CONVERGED, Status.STALLED), r.reason
        assert len(r.path) == 20
        for point in r.tool_path:
            assert WORLD.clearance(np.array([*point, 0.0])).minimum >= 0.0
        start_distance = np.linalg.norm(WORLD.starts[start] - WORLD.goals[goal])
        assert r.final_distance < 0.05 * start_distance
        assert r.slack is not None and np.all(np.isfinite(r.slack[:-1]))


# Two-link arm, quadratic, g2, α = 0.005, ε = 0.0005: every start approaches the goal in 400
# steps and reaches it given enough steps; start 5 fails with α = 0.01, ε = 0.001.
def test_two_link_arm_approaches_g2_in_400_steps() -> None:
    for start in STARTS:
        r = gradient_plan(start, G2, Shape.QUADRATIC, 0.005, 0.0005, 400, ARM)
        initial = np.linalg.norm(ARM.tool_position(WORLD.theta_starts[start]) - WORLD.goals[G2])
        assert r.min_clearance > 0.0
        assert r.final_distance < 0.1 * initial


def test_two_link_arm_reaches_g2_from_every_start() -> None:
    for start in STARTS:
        r = gradient_plan(start, G2, Shape.QUADRATIC, 0.005, 0.0005, 5000, ARM)
        assert r.status is Status.CONVERGED, r.reason
        assert r.final_distance < 1e-3
        np.testing.assert_allclose(ARM.tool_position(r.path[-1])[:2], r.tool_path[-1], atol=1e-12)


def test_two_link_arm_start_5_fails_with_larger_weight_and_step() -> None:
    r = gradient_plan(4, G2, Shape.QUADRATIC, 0.01, 0.001, 5000, ARM)
    assert r.status is Status.COLLISION, r.reason
    assert not r.goal_reached


# Statuses and result properties.
def test_diverged_when_the_step_is_unstable() -> None:
    empty = World(spheres=())
    problem = Problem.create(POINT, empty, [1.0, 1.0], [0.0, 0.0])
    r = GradientPlanner(DescentParams(epsilon=1.5, nb_steps=5000)).plan(problem)
    assert r.status is Status.DIVERGED, r.reason
    assert r.failed_step == r.steps
    assert "non-finite" in r.reason


def test_start_in_collision_is_reported_at_step_zero() -> None:
    problem = Problem.create(POINT, WORLD, [3.75, 0.5], [8.25, 0.0])
    for planner in (GradientPlanner(), ClfCbfPlanner()):
        r = planner.plan(problem)
        assert r.status is Status.COLLISION
        assert (r.steps, r.failed_step) == (0, 0)
        assert r.reason == "the start is inside sphere 1 (d = -2.5 m)"


def test_tolerance_rule_uses_the_given_tolerance() -> None:
    loose = gradient_plan(0, G2, Shape.QUADRATIC, 0.1, 0.01)
    problem = Problem.create(
        POINT,
        WORLD,
        WORLD.starts[0, :2],
        WORLD.goals[G2, :2],
        PotentialParams(Shape.QUADRATIC, 0.1),
    )
    tight = GradientPlanner(DescentParams(epsilon=0.01, nb_steps=5000, tolerance=1e-6)).plan(
        problem
    )
    assert tight.status is Status.CONVERGED
    assert tight.steps > loose.steps
    assert tight.final_distance < 1e-6


def test_result_is_immutable_and_consistent() -> None:
    r = gradient_plan(0, G2, Shape.QUADRATIC, 0.1, 0.01)
    with pytest.raises(dataclasses.FrozenInstanceError):
        r.status = Status.STALLED  # type: ignore[misc]
    with pytest.raises(ValueError, match="read-only"):
        r.path[0, 0] = 1.0
    n = r.steps + 1
    assert r.path.shape == (n, 2) and r.tool_path.shape == (n, 2) and r.potential.shape == (n,)
    np.testing.assert_array_equal(r.path[0], WORLD.starts[0, :2])
    assert r.min_clearance == pytest.approx(r.clearance.min())


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"epsilon": 0.0}, "epsilon = 0.0 is not allowed; epsilon must be a finite number > 0"),
        ({"nb_steps": 0}, "nb_steps = 0 is not allowed; nb_steps must be an integer >= 1"),
        (
            {"tolerance": float("nan")},
            "tolerance = nan is not allowed; tolerance must be a finite number >= 0",
        ),
    ],
)
def test_bad_parameters_name_the_field(kwargs: dict[str, float], message: str) -> None:
    with pytest.raises(InvalidParameterError) as info:
        DescentParams(**kwargs)  # type: ignore[arg-type]
    assert str(info.value) == message


def test_clfcbf_needs_a_positive_slack_weight() -> None:
    problem = Problem.create(
        POINT,
        WORLD,
        WORLD.starts[0, :2],
        WORLD.goals[G2, :2],
        PotentialParams(Shape.QUADRATIC, 0.0),
    )
    with pytest.raises(InvalidParameterError, match=r"m = 0\.0 is not allowed"):
        ClfCbfPlanner().plan(problem)


def test_hollow_sphere_outside_is_collision() -> None:
    world = World(spheres=(Sphere(np.zeros(3), -2.0, 0.5),))
    problem = Problem.create(POINT, world, [3.0, 0.0], [0.0, 0.0])
    r = GradientPlanner().plan(problem)
    assert r.status is Status.COLLISION


def test_compute_deadline_stops_with_the_partial_path() -> None:
    problem = Problem.create(
        POINT, WORLD, WORLD.starts[0, :2], WORLD.goals[G2, :2], PotentialParams(Shape.CONIC, 0.1)
    )
    # 20,000 steps take well over 1 ms even in the compiled loop (a step is ~1 µs or more).
    params = DescentParams(epsilon=0.01, nb_steps=20000, time_limit=0.001)
    r = GradientPlanner(params).plan(problem)
    assert r.status is Status.TIMED_OUT, r.reason
    assert 0 < r.steps < 19999
    assert r.failed_step == r.steps and len(r.path) == r.steps + 1
    assert r.reason == (
        f"stopped at step {r.steps}: the compute deadline of 0.001 s passed; "
        "the path so far is returned"
    )
    full = GradientPlanner(DescentParams(epsilon=0.01, nb_steps=r.steps + 1)).plan(problem)
    np.testing.assert_array_equal(full.path, r.path)
