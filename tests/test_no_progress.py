"""The no-progress rule: a stuck local plan stops stalled early, the same in the compiled and
the Python loop, converging plans are left alone, and the fallback starts as soon as it stops."""

from __future__ import annotations

import json
import math
import re
from dataclasses import replace
from functools import cache
from typing import Any

import numpy as np
import pytest

import robots
from armplan.goals import Goal
from planners import (
    SPATIAL_CLFCBF_DEFAULTS,
    SPATIAL_GRADIENT_DEFAULTS,
    SPATIAL_MARGIN,
    ClfCbfParams,
    ClfCbfPlanner,
    DescentParams,
    GradientPlanner,
    InvalidParameterError,
    PotentialParams,
    Problem,
    Shape,
    Status,
    World,
    load_world,
)
from planners.clfcbf import ClfCbfController
from planners.compiled import CompiledLoop, PathBuffer
from planners.descent import Controller, descend
from planners.gradient import GradientController
from planners.no_progress import error_floor, no_progress, running_best
from planners.params import PROGRESS_RATIO, SPATIAL_PROGRESS_WINDOW
from planners.result import PlanResult
from service.errors import error_detail
from service.planning import PlanExecutor
from service.protocol import MAX_NB_STEPS, ErrorCode, PlanRequest, PlanResponse

PANDA = robots.load("panda")
START = [0.0, -0.6, 0.0, -2.2, 0.0, 1.6, 0.8]
"""The Panda's start: its tool 0.30 m in front of the goal, the wall in between."""
WALL_SPEC: dict[str, Any] = {
    "spheres": [],
    "obstacles": [
        {"type": "box", "size": [0.04, 0.6, 0.5], "position": [0.48, 0.0, 0.3], "influence": 0.1}
    ],
}
"""A wall between the Panda's tool and its goal behind it."""
WALL = World.from_dict(WALL_SPEC)
WALL_GOAL = [0.62, 0.0, 0.40]
"""The goal behind the wall [m]."""
K = SPATIAL_PROGRESS_WINDOW


def stops_at(
    errors: list[float] | np.ndarray, window: int, ratio: float, floor: float = 0.0
) -> int | None:
    """The first point where the rule stops a plan of these goal errors, else ``None``."""
    best = np.full(len(errors), np.nan)
    for k, e in enumerate(errors):
        best[k] = running_best(best, k, float(e))
        if no_progress(best, k, window, ratio, floor):
            return k
    return None


def blocked(planner: str) -> Problem:
    """The Panda's straight tool path to the goal blocked by the wall (whole body, margin)."""
    potential = PotentialParams(Shape.QUADRATIC, 1e-3) if planner == "potential" else None
    return Problem.create(PANDA, WALL, START, WALL_GOAL, potential, margin=SPATIAL_MARGIN)


def planned(planner: str, problem: Problem, params: DescentParams | None = None) -> PlanResult:
    if planner == "potential":
        return GradientPlanner(params).plan(problem)
    return ClfCbfPlanner(params).plan(problem)


def goal_distance(result: PlanResult, problem: Problem) -> np.ndarray:
    return np.asarray(np.linalg.norm(result.tool_path - problem.goal, axis=1))


# The rule on closed-form error sequences ------------------------------------------------------


def test_a_geometric_decrease_passes_above_the_rate_the_rule_asks_and_stops_below_it() -> None:
    # e_k = (1 − ρ)^k stops at k = K exactly when (1 − ρ)^K > 1 − r, else never.
    rate = 1.0 - (1.0 - PROGRESS_RATIO) ** (1.0 / K)
    k = np.arange(2000)
    assert stops_at((1.0 - 1.1 * rate) ** k, K, PROGRESS_RATIO) is None
    assert stops_at((1.0 - 0.9 * rate) ** k, K, PROGRESS_RATIO) == K


def test_a_constant_decrease_passes_when_a_window_takes_the_share_off_the_start() -> None:
    # e_k = 1 − c k: the window's drop K c is smallest relative to the largest error, e_0.
    k = np.arange(3000)
    c = 1.05 * PROGRESS_RATIO / K
    assert stops_at(1.0 - c * k[k * c < 1.0], K, PROGRESS_RATIO) is None
    assert stops_at(1.0 - 0.95 * c * k, K, PROGRESS_RATIO) == K


def test_chattering_without_a_new_best_stops_one_window_after_the_last_best() -> None:
    # Down by 0.01 a step to 0.30 at step 70, then up and down above it: the best of step
    # 70 + K (0.30) is not r = 0.5 % below the best of step 70, while that of step 69 + K is
    # below 0.995 × 0.31.
    descent = [1.0 - 0.01 * k for k in range(71)]
    chatter = [0.30 + 0.05 * abs(np.sin(k)) for k in range(1, 400)]
    assert stops_at(descent + chatter, K, PROGRESS_RATIO) == 70 + K
    assert stops_at(descent, K, PROGRESS_RATIO) is None
    assert stops_at([0.0] * 200, K, PROGRESS_RATIO) is None  # at the goal: nothing to lose


def test_the_rule_rests_within_ten_times_the_goals_tolerances() -> None:
    params = SPATIAL_CLFCBF_DEFAULTS  # tolerances: 1 mm, 0.01 rad, 0.001 rad a joint
    w = 0.3  # [m/rad]
    position = Goal.position_goal(PANDA, WALL_GOAL)
    pose = Goal.pose_goal(PANDA, WALL_GOAL, np.eye(3), orientation_weight=w)
    orientation = Goal.pose_goal(PANDA, None, np.eye(3), orientation_weight=w)
    configuration = Goal.configuration_goal(PANDA, START)
    assert error_floor(position, params, 7) == pytest.approx(0.01)
    assert error_floor(orientation, params, 7) == pytest.approx(10 * w * 0.01)
    assert error_floor(pose, params, 7) == pytest.approx(10 * math.hypot(1e-3, w * 0.01))
    assert error_floor(configuration, params, 7) == pytest.approx(10 * math.sqrt(7) * 1e-3)
    # A plan stuck just outside the floor stops one window on; one stuck inside never does.
    assert stops_at([0.0101] * 200, K, PROGRESS_RATIO, floor=0.01) == K
    assert stops_at([0.0099] * 200, K, PROGRESS_RATIO, floor=0.01) is None


# A Panda blocked by a wall --------------------------------------------------------------------


@pytest.mark.parametrize("planner", ["clfcbf", "potential"])
def test_a_panda_blocked_by_a_wall_stalls_by_the_rule_long_before_its_step_budget(
    planner: str,
) -> None:
    problem = blocked(planner)
    defaults = SPATIAL_CLFCBF_DEFAULTS if planner == "clfcbf" else SPATIAL_GRADIENT_DEFAULTS
    assert defaults.progress_window == K
    result = planned(planner, problem)
    assert result.status is Status.STALLED and not result.goal_reached, result.reason
    assert result.steps <= 2 * K <= defaults.nb_steps // 10
    # The loop's goal error is the tool's distance to the goal: the rule, run on the distances
    # of the path, stops it at the same point, and the reason gives the same numbers.
    distance = goal_distance(result, problem)
    assert stops_at(distance, K, PROGRESS_RATIO) == result.steps
    best = np.minimum.accumulate(distance)
    at = int(np.argmin(distance))
    assert result.reason.startswith(
        f"stalled after {result.steps} steps: no progress in the last {K} steps: goal error "
        f"{distance[-1]:.3g} m, best {best[-1]:.3g} m at step {at} (less than 0.5% below "
        f"{best[-1 - K]:.4g} m, the best at step {result.steps - K}); "
    ), result.reason
    # Without the rule the plan takes the same steps and spends its whole budget there.
    unruled = planned(planner, problem, replace(defaults, progress_window=None))
    assert unruled.status is Status.MAX_STEPS and unruled.steps == defaults.nb_steps - 1
    np.testing.assert_array_equal(result.path, unruled.path[: result.steps + 1])


class PythonGradient(GradientController):
    """The gradient controller with every step taken by the Python loop."""

    def compiled_loop(self, problem: Problem, params: DescentParams) -> CompiledLoop | None:
        return None


class PythonClfCbf(ClfCbfController):
    """The CLF-CBF controller with every step taken by the Python loop."""

    def compiled_loop(self, problem: Problem, params: DescentParams) -> CompiledLoop | None:
        return None


def loops(case: str) -> tuple[Problem, DescentParams, Controller, Controller]:
    """A stuck problem, its loop parameters and its controller, compiled and in Python."""
    if case == "point":
        world = load_world("sphereworld")
        potential = PotentialParams(Shape.QUADRATIC, 50.0)
        problem = Problem.create(
            robots.load("point"), world, world.starts[1, :2], world.goals[0, :2], potential
        )
        params = DescentParams(epsilon=0.01, nb_steps=5000, progress_window=K)
        return problem, params, GradientController(), PythonGradient()
    if case == "panda potential":
        limited = GradientController(clamps_to_limits=True)
        return blocked("potential"), SPATIAL_GRADIENT_DEFAULTS, limited, PythonGradient(True)
    problem, params, controller = ClfCbfPlanner().prepared(blocked("clfcbf"))
    args = (controller.params, controller.slack_weight, controller.limits)
    python = PythonClfCbf(*args, buffer=controller.buffer)
    return problem, params, controller, python


@pytest.mark.parametrize("case", ["panda clfcbf", "panda potential", "point"])
def test_the_compiled_and_the_python_loop_stop_at_the_same_step_with_the_same_reason(
    case: str,
) -> None:
    problem, params, compiled, python = loops(case)
    loop = compiled.compiled_loop(problem, params)
    assert isinstance(loop, CompiledLoop)
    ours, theirs = descend(problem, compiled, params), descend(problem, python, params)
    assert ours.status is Status.STALLED and "no progress in the last" in ours.reason
    assert (ours.status, ours.steps, ours.reason) == (theirs.status, theirs.steps, theirs.reason)
    np.testing.assert_allclose(ours.path, theirs.path, rtol=0, atol=1e-9)
    # The compiled loop stopped itself there, before computing the control, and kept the best
    # goal error of every point it stepped from.
    buffer = PathBuffer.create(params.nb_steps, problem.robot.nq, problem.robot.task_dim)
    q = problem.start.copy()
    stopped = loop.advance(q, 0, params.nb_steps, None, buffer)
    assert (stopped.step, stopped.velocity) == (ours.steps, None)
    np.testing.assert_array_equal(q, ours.path[-1])
    goal = problem.goal[: problem.robot.task_dim]
    distance = np.linalg.norm(buffer.tool_path[: stopped.step] - goal, axis=1)
    np.testing.assert_allclose(
        buffer.best_error[: stopped.step], np.minimum.accumulate(distance), rtol=1e-12
    )


# Plans that converge --------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("planner", "goal", "bound"),
    [
        ("clfcbf", [0.3, 0.3, 0.5], None),
        # A velocity bound of 0.05 rad/s: the tool nears the goal by about a constant amount
        # per step (1 to 2 mm), slowly, for hundreds of steps.
        ("clfcbf", [0.35, 0.0, 0.2], 0.05),
        # The conic gradient: -J^T e / ||e||, about a constant amount per step too.
        ("potential", [0.2, -0.3, 0.3], None),
    ],
)
def test_a_converging_panda_plan_is_the_same_with_the_rule_on_and_off(
    planner: str, goal: list[float], bound: float | None
) -> None:
    potential = PotentialParams(Shape.CONIC, 1e-3) if planner == "potential" else None
    problem = Problem.create(PANDA, WALL, START, goal, potential, margin=SPATIAL_MARGIN)
    defaults = SPATIAL_CLFCBF_DEFAULTS if planner == "clfcbf" else SPATIAL_GRADIENT_DEFAULTS
    qp = ClfCbfParams(velocity_bound=bound)

    def plan(params: DescentParams) -> PlanResult:
        if planner == "potential":
            return GradientPlanner(params).plan(problem)
        return ClfCbfPlanner(params, qp).plan(problem)

    ruled, unruled = plan(defaults), plan(replace(defaults, progress_window=None))
    assert ruled.status is Status.CONVERGED and ruled.goal_reached, ruled.reason
    assert ruled.steps > 2 * K  # long enough for the rule to be read many times
    assert (ruled.steps, ruled.reason) == (unruled.steps, unruled.reason)
    np.testing.assert_array_equal(ruled.path, unruled.path)
    if bound is not None:
        drop = -np.diff(goal_distance(ruled, problem))
        assert np.median(drop) < 2.5e-3 and np.all(drop[: ruled.steps // 2] > 0.0)


def test_the_rule_is_off_by_default_on_planar_robots_and_for_every_classic_default() -> None:
    assert DescentParams().progress_window is None
    for planner in (GradientPlanner, ClfCbfPlanner):
        assert planner.default_descent(robots.load("point")).progress_window is None
        assert planner.default_descent(robots.load("two_link")).progress_window is None
        assert planner.default_descent(PANDA).progress_window == K


@pytest.mark.parametrize(
    ("changes", "field", "allowed"),
    [
        ({"progress_window": 0}, "progress_window", "an integer >= 1, or None"),
        ({"progress_window": 2.5}, "progress_window", "an integer >= 1, or None"),
        ({"progress_window": True}, "progress_window", "an integer >= 1, or None"),
        ({"progress_ratio": 0.0}, "progress_ratio", "a number in (0, 1)"),
        ({"progress_ratio": 1.0}, "progress_ratio", "a number in (0, 1)"),
        ({"progress_ratio": float("nan")}, "progress_ratio", "a number in (0, 1)"),
    ],
)
def test_bad_rule_parameters_are_refused_naming_the_field(
    changes: dict[str, Any], field: str, allowed: str
) -> None:
    with pytest.raises(InvalidParameterError) as caught:
        DescentParams(**changes)
    value = next(iter(changes.values()))
    assert str(caught.value) == f"{field} = {value!r} is not allowed; {field} must be {allowed}"


# The service: the fallback starts when the local plan stops -----------------------------------


@cache
def executor() -> PlanExecutor:
    return PlanExecutor("no-progress-test")


def plan(**options: Any) -> PlanResponse:
    request = {
        "robot": "panda",
        "planner": "clfcbf",
        "start": START,
        "goal": WALL_GOAL,
        "world": WALL_SPEC,
        "trajectory": False,
        "time_limit": 30.0,
        **options,
    }
    return executor().plan(json.dumps(request).encode())


def test_the_fallback_answers_after_a_local_attempt_stalled_by_the_rule() -> None:
    reply = plan()  # clfcbf with its spatial defaults (1000 steps), the fallback on
    assert reply.status == "converged" and reply.planner_used == "rrtconnect", reply.reason
    local = reply.local_attempt
    assert local is not None and local.planner == "clfcbf" and local.status == "stalled"
    assert local.steps <= 2 * K and local.final_distance is not None
    assert local.final_distance > 0.1
    found = re.match(
        rf"stalled after {local.steps} steps: no progress in the last {K} steps: goal error "
        r"([0-9.]+) m, best ([0-9.]+) m at step ([0-9]+) ",
        local.reason,
    )
    assert found is not None, local.reason
    assert float(found[1]) == pytest.approx(local.final_distance, abs=1e-3)
    assert float(found[2]) < float(found[1]) and int(found[3]) < local.steps
    alone = plan(fallback="none")
    assert (alone.status, alone.steps, alone.reason) == (local.status, local.steps, local.reason)


def test_a_request_sets_the_window_or_turns_the_rule_off() -> None:
    wider = plan(fallback="none", progress_window=2 * K)
    assert wider.status == "stalled" and f"in the last {2 * K} steps" in wider.reason
    default = plan(fallback="none")
    assert default.steps < wider.steps
    off = plan(fallback="none", progress_window=0)
    assert off.status == "max_steps" and off.steps == SPATIAL_CLFCBF_DEFAULTS.nb_steps - 1
    np.testing.assert_array_equal(default.path, off.path[: default.steps + 1])


def test_the_requests_window_is_the_descent_parameters_window() -> None:
    base = {"robot": "panda", "planner": "clfcbf", "start": START, "goal": WALL_GOAL}
    point = {"robot": "point", "planner": "potential", "start": [0.0, 0.0], "goal": [1.0, 0.0]}
    for request, window in (
        (base, K),
        ({**base, "progress_window": 20}, 20),
        ({**base, "progress_window": 0}, None),
        (point, None),
        ({**point, "progress_window": 30}, 30),
    ):
        parsed = PlanRequest.model_validate(request)
        robot = robots.load(str(parsed.robot))
        params = parsed.descent_params(ClfCbfPlanner.default_descent(robot))
        assert params.progress_window == window
        assert params.progress_ratio == PROGRESS_RATIO


@pytest.mark.parametrize("value", [-1, 2.5, True, "50", MAX_NB_STEPS + 1])
def test_a_bad_window_is_an_invalid_request_naming_the_field(value: object) -> None:
    with pytest.raises(Exception) as caught:
        plan(progress_window=value)
    detail = error_detail(caught.value)
    assert (detail.code, detail.field) == (ErrorCode.INVALID_REQUEST, "progress_window")
    assert detail.message
