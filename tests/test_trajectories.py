"""Executable trajectories: certified checks, simplification, TOPP-RA timing on real plans."""

from __future__ import annotations

import json
from functools import cache
from typing import Any

import numpy as np
import pytest
import toppra
import toppra.algorithm
import toppra.constraint
from benchmark_modules import load as load_benchmark

import robots
from armplan.trajectories import (
    InvalidLimitError,
    JointLimits,
    RowGroup,
    SegmentChecker,
    TimingStatus,
    Trajectory,
    simplify,
    time_path,
)
from armplan.trajectories.limits import PANDA_ACCELERATION, UR5_ACCELERATION
from planners import Problem
from service.planning import PlanExecutor, parse_request

UR5_START = [0.0, -1.2, 1.2, -1.5, -1.5, 0.0]
UR5_GOAL = [0.27797286, 0.4512332, 0.39463961]
UR5_SPHERE = [0.4564, 0.2831, 0.4457]


AP = load_benchmark("arm_problems")
CL = load_benchmark("clearance")


@cache
def executor() -> PlanExecutor:
    return PlanExecutor("w")


def sphere_request(robot: str, start: list[float], goal: list[float], spheres: list[Any]) -> Any:
    return {
        "robot": robot,
        "planner": "clfcbf",
        "start": start,
        "goal": goal,
        "world": {
            "spheres": [],
            "obstacles": [
                {"type": "sphere", "position": list(c), "radius": r, "influence": 0.1}
                for c, r in spheres
            ],
        },
    }


def ur5_request(planner: str) -> Any:
    req = sphere_request("ur5", UR5_START, UR5_GOAL, [(UR5_SPHERE, 0.06)])
    req["planner"] = planner
    req["fallback"] = "none"  # the local plan itself is what these tests time
    return req


def problem_of(request: Any) -> Problem:
    return executor().problem(parse_request(json.dumps(request).encode()))


@cache
def planned(key: str) -> tuple[Problem, np.ndarray, float, Any]:
    """(problem, path, planning time, independent checker) of a named plan."""
    if key.startswith("ur5"):
        request = ur5_request(key.split("-")[1])
        checker = CL.ClearanceChecker(CL.ur5_files(), [CL.Sphere(tuple(UR5_SPHERE), 0.06)])
    else:
        name, planner = key.split("-")
        problem = next(p for p in AP.problems() if p.name == name)
        options: dict[str, Any] = {"planner": planner, "fallback": "none"}
        if name == "P2" and planner == "potential":
            options.update(epsilon=0.0003, nb_steps=1000)
        request = AP.request(problem, **options)
        checker = AP.checker(problem)
    reply = executor().plan(json.dumps(request).encode())
    return problem_of(request), np.array(reply.path, dtype=float), reply.planning_time_s, checker


@cache
def timed(key: str) -> Trajectory:
    problem, path, _, _ = planned(key)
    return time_path(problem, path, JointLimits.for_robot(problem.robot))


KEYS = ["P1-clfcbf", "P2-clfcbf", "P3-clfcbf", "P1-potential", "P2-potential"]
KEYS += ["ur5-clfcbf", "ur5-potential"]


# Limits ---------------------------------------------------------------------------------------


def test_limits_defaults_of_the_shipped_arms() -> None:
    panda = JointLimits.for_robot(robots.load("panda"))
    np.testing.assert_allclose(panda.acceleration, PANDA_ACCELERATION)
    np.testing.assert_allclose(panda.velocity, [2.175] * 4 + [2.61] * 3)
    assert panda.jerk is not None and panda.jerk[1] == 3750.0
    ur5 = JointLimits.for_robot(robots.load("ur5"))
    np.testing.assert_allclose(ur5.acceleration, UR5_ACCELERATION)
    np.testing.assert_allclose(ur5.velocity, robots.load("ur5").velocity_limits)
    half = JointLimits.for_robot(robots.load("panda"), velocity_scale=0.5, acceleration_scale=0.2)
    np.testing.assert_allclose(half.velocity, panda.velocity / 2)
    np.testing.assert_allclose(half.acceleration, panda.acceleration * 0.2)
    own = JointLimits.for_robot(robots.load("point"), acceleration=[2.0, 3.0])
    np.testing.assert_allclose(own.acceleration, [2.0, 3.0])


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [
        ({"acceleration": [15, 7.5, -1, 12.5, 15, 20, 20]}, "acceleration_limits[2] = -1.0"),
        ({"acceleration": [15, 7.5, 10, float("nan"), 15, 20, 20]}, "acceleration_limits[3]"),
        ({"velocity": [1.0, 1.0]}, "velocity_limits = [1.0, 1.0] is not allowed; it must be 7"),
        ({"velocity": [1, 1, 1, 1, 1, 0, 1]}, "velocity_limits[5] = 0.0"),
        ({"velocity_scale": 0.0}, "velocity_scale = 0.0"),
        ({"acceleration_scale": 1.5}, "acceleration_scale = 1.5"),
    ],
)
def test_bad_limits_name_the_field(kwargs: dict[str, Any], field: str) -> None:
    with pytest.raises(InvalidLimitError) as err:
        JointLimits.for_robot(robots.load("panda"), **kwargs)
    assert field in str(err.value)
    assert "it must be" in str(err.value)


def test_limits_of_the_wrong_robot_are_refused() -> None:
    problem, path, _, _ = planned("P1-clfcbf")
    with pytest.raises(InvalidLimitError, match="limits"):
        time_path(problem, path, JointLimits.for_robot(robots.load("ur5")))


# Timed plans ----------------------------------------------------------------------------------


@pytest.mark.parametrize("key", KEYS)
def test_trajectory_keeps_the_limits_at_1khz(key: str) -> None:
    problem, path, _, _ = planned(key)
    traj = timed(key)
    limits = traj.limits
    t = np.append(np.arange(0.0, traj.duration, 1e-3), traj.duration)
    q, v, a = traj.sample(t)
    assert np.all(np.abs(v) <= limits.velocity * (1 + 1e-6))
    assert np.all(np.abs(a) <= limits.acceleration * (1 + 1e-6))
    robot = problem.robot
    assert np.all(q >= robot.lower_limits - 1e-9) and np.all(q <= robot.upper_limits + 1e-9)
    np.testing.assert_allclose(traj.positions[0], path[0], atol=1e-9)
    np.testing.assert_allclose(traj.velocities[0], 0.0, atol=1e-9)
    np.testing.assert_allclose(traj.velocities[-1], 0.0, atol=1e-9)
    np.testing.assert_allclose(v[-1], 0.0, atol=1e-6)
    assert traj.times[-1] == traj.duration
    if traj.status is not TimingStatus.PATH_NOT_CLEAR:
        np.testing.assert_allclose(traj.positions[-1], path[-1], atol=1e-9)
        np.testing.assert_allclose(q[-1], path[-1], atol=1e-9)
    assert traj.min_clearance >= problem.margin


@pytest.mark.parametrize("key", ["P1-clfcbf", "P2-clfcbf", "P2-potential", "ur5-clfcbf"])
def test_trajectory_is_clear_by_the_independent_check(key: str) -> None:
    problem, _, _, checker = planned(key)
    traj = timed(key)
    q, _, _ = traj.sample(np.append(np.arange(0.0, traj.duration, 1e-3), traj.duration))
    c = checker.check(q, max_step=0.004)
    assert c.obstacle >= problem.margin - 1e-6, c
    assert c.self_clearance >= problem.margin - 1e-6, c
    assert c.within_limits


def test_potential_plans_that_collide_are_timed_on_their_certified_prefix() -> None:
    _, _, _, checker = planned("P1-potential")
    traj = timed("P1-potential")
    assert traj.status is TimingStatus.PATH_NOT_CLEAR
    assert "not clear" in traj.reason
    assert checker.check(traj.positions).collision_free()


@pytest.mark.parametrize("key", ["P1-clfcbf", "P3-clfcbf", "ur5-clfcbf"])
def test_duration_is_near_toppra_optimum(key: str) -> None:
    traj = timed(key)
    assert traj.status is TimingStatus.OPTIMAL
    limits = traj.limits
    path = toppra.SplineInterpolator(traj.knots, traj.waypoints, bc_type="clamped")
    constraints = [
        toppra.constraint.JointVelocityConstraint(np.c_[-limits.velocity, limits.velocity]),
        toppra.constraint.JointAccelerationConstraint(
            np.c_[-limits.acceleration, limits.acceleration]
        ),
    ]
    algo = toppra.algorithm.TOPPRA(constraints, path, gridpoints=np.linspace(0, 1, 500))
    reference = algo.compute_trajectory(0.0, 0.0)
    assert reference is not None
    assert abs(traj.duration - reference.duration) <= 0.1 * reference.duration


def test_request_limits_are_respected() -> None:
    problem, path, _, _ = planned("P1-clfcbf")
    full = JointLimits.for_robot(problem.robot)
    base = time_path(problem, path, full)
    slow = time_path(problem, path, full.scaled(velocity_scale=0.5, acceleration_scale=0.25))
    assert np.all(slow.peak_velocity <= full.velocity * 0.5 * (1 + 1e-6))
    np.testing.assert_allclose(slow.peak_velocity, 0.5 * base.peak_velocity, rtol=0.03)
    assert slow.duration == pytest.approx(2 * base.duration, rel=0.03)
    tiny = time_path(problem, path, JointLimits.for_robot(problem.robot, acceleration=[0.5] * 7))
    assert tiny.duration > 2 * base.duration
    assert np.all(tiny.peak_acceleration <= 0.5 * (1 + 1e-6))


# Simplification -------------------------------------------------------------------------------

QA = np.array([0.0, -0.6, 0.0, -2.2, 0.0, 1.6, 0.8])
QB = np.array([1.2, -0.3, 0.0, -2.0, 0.0, 1.8, 0.8])


def test_straight_path_loses_its_inner_points() -> None:
    problem = problem_of(
        sphere_request("panda", QA.tolist(), [0.3, 0.3, 0.5], [((-0.6, -0.6, 1.2), 0.05)])
    )
    path = np.linspace(QA, QB, 40)
    out = simplify(SegmentChecker(problem), path)
    assert len(out.points) == 2
    np.testing.assert_array_equal(out.points[0], QA)
    np.testing.assert_array_equal(out.points[-1], QB)


def test_simplification_keeps_the_detour_around_a_placed_obstacle() -> None:
    robot = robots.load("panda")
    tool_mid = robot.tool_position((QA + QB) / 2)
    detour = (QA + QB) / 2 + np.array([0.0, -0.7, 0.0, -0.5, 0.0, 0.0, 0.0])
    sphere = (tuple(float(v) for v in tool_mid), 0.04)
    problem = problem_of(sphere_request("panda", QA.tolist(), [0.3, 0.3, 0.5], [sphere]))
    path = np.concatenate([np.linspace(QA, detour, 20), np.linspace(detour, QB, 20)[1:]])
    independent = CL.ClearanceChecker(CL.panda_files(), [CL.Sphere(*sphere)])
    assert independent.check(path).obstacle > problem.margin  # the detour is clear
    assert independent.check(np.array([QA, QB])).obstacle < 0.0  # the naive shortcut collides
    checker = SegmentChecker(problem)
    assert SegmentChecker(problem).check_polyline(path).clear
    for shortcuts in ("greedy", "random"):
        out = simplify(checker, path, shortcuts=shortcuts, seed=3)
        assert len(out.points) >= 3
        assert independent.check(out.points).obstacle >= problem.margin - 1e-6
    traj = time_path(problem, path, JointLimits.for_robot(robot))
    q, _, _ = traj.sample(np.linspace(0, traj.duration, 2000))
    assert independent.check(q, max_step=0.004).obstacle >= problem.margin - 1e-6


# The certified checker against the independent dense check -----------------------------------


@pytest.mark.parametrize("share", [0.5, 8.0])
@pytest.mark.parametrize("offset", [0.003, -0.003])
def test_certified_check_agrees_with_the_dense_check_on_a_grazing_segment(
    offset: float, share: float
) -> None:
    robot = robots.load("panda")
    center = tuple(
        float(v) for v in robot.tool_position((QA + QB) / 2) + np.array([0.0, 0.0, -0.2])
    )
    probe = CL.ClearanceChecker(CL.panda_files(), [CL.Sphere(center, 0.01)])
    d0 = probe.check(np.array([QA, QB]), max_step=0.001).obstacle
    margin = 0.01
    radius = 0.01 + d0 - margin - offset  # the segment's closest approach: margin + offset
    request = sphere_request("panda", QA.tolist(), [0.3, 0.3, 0.5], [(center, radius)])
    request["margin"] = margin
    problem = problem_of(request)
    dense = CL.ClearanceChecker(CL.panda_files(), [CL.Sphere(center, radius)])
    truth = dense.check(np.array([QA, QB]), max_step=0.0005).obstacle
    assert truth == pytest.approx(margin + offset, abs=2e-4)
    result = SegmentChecker(problem, share=share).check_segment(QA, QB)  # long steps too
    assert result.clear is (truth >= margin)
    if not result.clear:
        assert 0.0 <= result.parameter <= 1.0
        assert "sphere" in result.label
        assert result.distance - margin < 1e-5  # stops at (or just before) the margin


@pytest.mark.parametrize("key", ["P1-clfcbf", "P3-clfcbf"])
def test_every_simplified_segment_is_certified_by_a_fresh_checker(key: str) -> None:
    problem, path, _, checker = planned(key)
    out = simplify(SegmentChecker(problem), path)
    assert len(out.points) < len(path)
    assert SegmentChecker(problem).check_polyline(out.points).clear
    assert checker.check(out.points, max_step=0.004).obstacle >= problem.margin - 1e-6


def test_self_rows_are_certified_on_their_own() -> None:
    problem, path, _, _ = planned("P1-clfcbf")
    checker = SegmentChecker(problem)
    assert len(checker.groups) == 2  # obstacle rows, then self rows
    rows = np.concatenate([g.rows for g in checker.groups])
    np.testing.assert_array_equal(np.sort(rows), np.arange(problem.protection.n_rows))
    h, _ = checker.h(path[0])
    for group in checker.groups:
        hg, _ = group.evaluate(path[0])
        np.testing.assert_array_equal(hg, h[group.rows])
    assert checker.check_segment(path[0], path[1]).clear
    # The same segment is not clear once a self row is not (self rows moved into the margin).
    obstacles, selves = checker.groups
    shift = float(h[selves.rows].min()) + 1e-3

    def closer(q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        hs, ds = selves.evaluate(q)
        return hs - shift, ds - shift

    checker.groups = (obstacles, RowGroup.of_function(selves.rows, selves.weights, closer))
    result = checker.check_segment(path[0], path[1])
    assert not result.clear
    assert result.row is not None and problem.protection.is_self(result.row)
    assert "inside the margin" in result.reason


@pytest.mark.parametrize("share", [0.5, 1.0, 8.0])
def test_a_long_step_is_certified_only_if_its_ends_cover_its_motion(share: float) -> None:
    # One synthetic row, 1-Lipschitz in q0, inside the margin only near q0 = 0.5: both ends of
    # the segment q0 = 0 → 1 are clear (h = 0.499) but together do not cover its motion (1).
    problem, _, _, _ = planned("P1-clfcbf")
    checker = SegmentChecker(problem, share=share)
    weights = np.zeros((1, 7))
    weights[0, 0] = 1.0

    def barrier(q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        h = np.array([abs(float(q[0]) - 0.5) - 0.001])
        return h, h + problem.margin

    checker.groups = (RowGroup.of_function(np.array([0]), weights, barrier, share=share),)
    qa, qb = np.zeros(7), np.zeros(7)
    qb[0] = 1.0
    result = checker.check_segment(qa, qb)
    assert not result.clear
    assert result.parameter == pytest.approx(0.5, abs=0.01)
    assert result.certified <= 0.5
    qb[0] = 0.4  # ends 0.499 and 0.099 cover the motion 0.4: clear
    assert checker.check_segment(qa, qb).clear


def test_a_kept_segment_of_the_path_that_is_not_clear_times_only_the_certified_prefix() -> None:
    # The path QA → QB goes through the sphere and nothing shortcuts it: its own segment is
    # kept, certified then, refused, and only the part before the sphere is timed.
    robot = robots.load("panda")
    sphere = (tuple(float(v) for v in robot.tool_position((QA + QB) / 2)), 0.04)
    problem = problem_of(sphere_request("panda", QA.tolist(), [0.3, 0.3, 0.5], [sphere]))
    independent = CL.ClearanceChecker(CL.panda_files(), [CL.Sphere(*sphere)])
    path = np.array([QA, QB])
    assert independent.check(path).obstacle < 0.0
    traj = time_path(problem, path, JointLimits.for_robot(robot))
    assert traj.status is TimingStatus.PATH_NOT_CLEAR
    assert "certified prefix" in traj.reason and "sphere" in traj.reason
    np.testing.assert_array_equal(traj.positions[0], QA)
    q, v, _ = traj.sample(np.linspace(0, traj.duration, 2000))
    assert independent.check(q, max_step=0.004).obstacle >= problem.margin - 1e-6
    assert np.linalg.norm(q[-1] - QA) > 0.1  # it does move, up to the sphere
    np.testing.assert_allclose(v[-1], 0.0, atol=1e-9)
