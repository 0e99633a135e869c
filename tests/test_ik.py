"""Inverse kinematics on the real Panda and UR5: answers checked by independent FK and coal."""

from __future__ import annotations

import math
import time

import coal
import numpy as np
import pinocchio as pin
import pytest
from numpy.typing import NDArray

import robots
from armplan.goals import Goal
from armplan.ik import IkParams, IkResult, IkStatus, reach, solve_ik
from planners import CancelFlag, InvalidParameterError, World
from robots import Robot

FloatArray = NDArray[np.float64]

MARGIN = 0.03
RADIUS = 0.05


@pytest.fixture(scope="module")
def panda() -> Robot:
    return robots.load("panda")


@pytest.fixture(scope="module")
def ur5() -> Robot:
    return robots.load("ur5")


def _fk(robot: Robot, q: FloatArray) -> pin.SE3:
    data = robot.model.createData()
    pin.framesForwardKinematics(robot.model, data, q)
    return data.oMf[robot.tool_frame_id]


def _target(robot: Robot, seed: int) -> tuple[FloatArray, pin.SE3]:
    rng = np.random.default_rng(seed)
    q = rng.uniform(robot.lower_limits, robot.upper_limits)
    return q, _fk(robot, q)


def _obstacle(position: FloatArray) -> FloatArray:
    """A sphere center 0.25 m above the goal position (near it, not on it)."""
    center: FloatArray = np.asarray(position, dtype=float) + np.array([0.0, 0.0, 0.25])
    return center


def _world(center: FloatArray) -> World:
    return World.from_dict(
        {"spheres": [{"center": center.tolist(), "radius": RADIUS, "influence": 0.1}]}
    )


def _coal_distances(robot: Robot, q: FloatArray, center: FloatArray) -> tuple[float, float]:
    """Smallest body-obstacle and self-pair distances by a fresh coal/Pinocchio check."""
    geom = pin.GeometryModel()
    convex = robot.convex_geometries()
    for k, obj in enumerate(robot.collision_model.geometryObjects):
        geom.addGeometryObject(
            pin.GeometryObject(
                f"body{k}", obj.parentJoint, obj.parentFrame, obj.placement, convex[k]
            )
        )
    n = len(convex)
    sphere = pin.GeometryObject("obstacle", 0, 0, pin.SE3(np.eye(3), center), coal.Sphere(RADIUS))
    obstacle = geom.addGeometryObject(sphere)
    for k in range(n):
        geom.addCollisionPair(pin.CollisionPair(k, obstacle))
    for i, j in robot.self_pairs:
        geom.addCollisionPair(pin.CollisionPair(i, j))
    gdata = geom.createData()
    data = robot.model.createData()
    pin.computeDistances(robot.model, data, geom, gdata, q)
    body, own = math.inf, math.inf
    for pair, res in zip(geom.collisionPairs, gdata.distanceResults, strict=True):
        if int(pair.second) == obstacle:
            body = min(body, res.min_distance)
        else:
            own = min(own, res.min_distance)
    return body, own


def _check_answer(robot: Robot, result: IkResult, goal_pose: pin.SE3, center: FloatArray) -> None:
    assert result.status is IkStatus.SOLVED, result.reason
    assert result.found
    q = result.configuration
    assert q is not None
    assert np.all(q >= robot.lower_limits) and np.all(q <= robot.upper_limits)
    pose = _fk(robot, q)
    assert np.linalg.norm(pose.translation - goal_pose.translation) <= 1e-3
    body, own = _coal_distances(robot, q, center)
    assert body >= MARGIN - 1e-6, body
    assert own >= MARGIN - 1e-6, own
    assert result.min_clearance >= MARGIN
    assert result.min_clearance == pytest.approx(min(body, own), abs=1e-4)


def _angle(a: FloatArray, b: FloatArray) -> float:
    return float(np.linalg.norm(pin.log3(a.T @ b)))


def test_panda_pose_goal_is_solved_and_verified(panda: Robot) -> None:
    _, pose = _target(panda, 101)
    center = _obstacle(pose.translation)
    goal = Goal.pose_goal(panda, pose.translation, pose.rotation)
    began = time.perf_counter()
    result = solve_ik(panda, _world(center), goal, margin=MARGIN)
    took = time.perf_counter() - began
    _check_answer(panda, result, pose, center)
    q = result.configuration
    assert q is not None
    assert _angle(pose.rotation, _fk(panda, q).rotation) <= 1e-2
    assert 0.0 < result.elapsed <= took  # the solve's own time, within the call
    assert 1 <= len(result.attempts) <= IkParams().attempts
    assert "attempt" in result.reason and "clearance" in result.reason


def test_ur5_position_goal_is_solved_and_verified(ur5: Robot) -> None:
    _, pose = _target(ur5, 101)
    center = _obstacle(pose.translation)
    goal = Goal.position_goal(ur5, pose.translation)
    result = solve_ik(ur5, _world(center), goal, margin=MARGIN)
    _check_answer(ur5, result, pose, center)
    assert math.isnan(result.orientation_error)


def test_goal_out_of_reach_is_not_reached_within_the_limit(panda: Robot) -> None:
    goal = Goal.position_goal(panda, [2.0, 0.0, 0.5])
    params = IkParams(attempts=3, time_limit=2.0)
    world = _world(np.array([0.0, 0.6, 0.4]))
    result = solve_ik(panda, world, goal, params=params)
    assert result.status is IkStatus.NOT_REACHED, result.reason
    assert result.configuration is None and not result.found
    assert result.attempts == ()  # beyond the sum of the links: no seed is tried
    # Said at once: sooner than one attempt at a goal in reach takes in the same world.
    _, pose = _target(panda, 101)
    one = solve_ik(panda, world, Goal.position_goal(panda, pose.translation), params=params)
    assert one.attempts and result.elapsed < one.elapsed, (result.elapsed, one.elapsed)
    bound = reach(panda, goal.frame_id)
    assert bound is not None and bound.joint == "panda_joint1"
    distance = float(np.linalg.norm(np.array([2.0, 0.0, 0.5]) - bound.origin))
    assert result.position_error == pytest.approx(distance - bound.radius)
    assert "beyond the reach" in result.reason
    assert f"{result.position_error * 1e3:.3g} mm" in result.reason


def test_reach_bounds_every_configuration(panda: Robot) -> None:
    bound = reach(panda, int(panda.tool_frame_id))
    assert bound is not None
    rng = np.random.default_rng(12)
    data = panda.model.createData()
    farthest = 0.0
    for _ in range(2000):
        q = rng.uniform(panda.lower_limits, panda.upper_limits)
        pin.framesForwardKinematics(panda.model, data, q)
        position = data.oMf[panda.tool_frame_id].translation
        farthest = max(farthest, float(np.linalg.norm(position - bound.origin)))
    assert farthest <= bound.radius
    assert farthest > 0.8 * bound.radius  # a bound, not a wild overestimate


def test_goal_within_reach_but_blocked_is_not_reached_with_the_best_error(
    panda: Robot,
) -> None:
    # a goal inside a filled sphere: within the arm's reach, but no clear configuration
    center = np.array([0.5, 0.0, 0.4])
    sphere = {"center": list(center), "radius": 0.1, "influence": 0.1}
    world = World.from_dict({"spheres": [sphere]})
    goal = Goal.position_goal(panda, center)
    params = IkParams(attempts=2, time_limit=10.0)
    result = solve_ik(panda, world, goal, params=params, margin=0.01)
    assert result.status is IkStatus.NOT_REACHED, result.reason
    assert len(result.attempts) == 2
    assert result.position_error > 0.1
    assert "best attempt ended" in result.reason


def test_tiny_time_limit_times_out_or_solves(panda: Robot) -> None:
    _, pose = _target(panda, 101)
    goal = Goal.pose_goal(panda, pose.translation, pose.rotation)
    params = IkParams(time_limit=1e-3)
    world = _world(_obstacle(pose.translation))
    result = solve_ik(panda, world, goal, params=params)
    assert result.status in (IkStatus.TIMED_OUT, IkStatus.SOLVED), result.reason
    if result.status is IkStatus.TIMED_OUT:
        assert "time limit" in result.reason
        assert result.elapsed >= params.time_limit  # never before its limit
        # Cut short: fewer steps than the same solve takes with the default limit.
        full = solve_ik(panda, world, goal)
        assert full.status is IkStatus.SOLVED, full.reason
        steps = sum(a.steps for a in result.attempts)
        assert steps < sum(a.steps for a in full.attempts), (result.attempts, full.attempts)


def test_same_seed_same_answer(panda: Robot) -> None:
    _, pose = _target(panda, 101)
    world = _world(_obstacle(pose.translation))
    goal = Goal.pose_goal(panda, pose.translation, pose.rotation)
    first = solve_ik(panda, world, goal, params=IkParams(seed=4), margin=MARGIN)
    again = solve_ik(panda, world, goal, params=IkParams(seed=4), margin=MARGIN)
    other = solve_ik(panda, world, goal, params=IkParams(seed=5), margin=MARGIN)
    assert first.found and again.found and other.found
    assert first.configuration is not None and again.configuration is not None
    np.testing.assert_array_equal(first.configuration, again.configuration)
    assert [a.status for a in first.attempts] == [a.status for a in again.attempts]
    seeds = [a.seed for a in other.attempts]
    assert not np.array_equal(first.attempts[0].seed, seeds[0])


def test_initial_guess_is_the_first_seed(panda: Robot) -> None:
    q_goal, pose = _target(panda, 101)
    goal = Goal.position_goal(panda, pose.translation)
    result = solve_ik(panda, World.from_dict({"spheres": []}), goal, initial=q_goal)
    assert result.found, result.reason
    np.testing.assert_array_equal(result.attempts[0].seed, q_goal)
    assert len(result.attempts) == 1


@pytest.mark.parametrize(
    ("field", "value"),
    [
        ("attempts", 0),
        ("seed", -1),
        ("time_limit", 0.0),
        ("epsilon", math.nan),
        ("nb_steps", 0),
        ("position", -1e-3),
        ("orientation", math.inf),
        ("joint", 0.0),
        ("c_v", 0.0),
        ("c_h", -1.0),
        ("refine_steps", -1),
    ],
)
def test_invalid_params_name_the_field(field: str, value: float) -> None:
    with pytest.raises(InvalidParameterError, match=field):
        IkParams(**{field: value})  # type: ignore[arg-type]


def test_cancelled_before_any_attempt(panda: Robot) -> None:
    _, pose = _target(panda, 101)
    goal = Goal.pose_goal(panda, pose.translation, pose.rotation)
    cancel = CancelFlag()
    cancel.set("client went away")
    result = solve_ik(panda, _world(_obstacle(pose.translation)), goal, cancel=cancel)
    assert result.status is IkStatus.CANCELLED
    assert "client went away" in result.reason and not result.attempts
