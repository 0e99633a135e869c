"""Goals on spatial arms: pose errors and their Jacobians, goal checks, and plans that reach
poses, orientations and configurations, judged by independent forward kinematics."""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin
import pytest
from numpy.typing import NDArray

import robots
from armplan import goals
from armplan.goals import Goal, GoalKind, residual
from planners import (
    SPATIAL_CLFCBF_DEFAULTS,
    SPATIAL_MARGIN,
    ClfCbfParams,
    ClfCbfPlanner,
    DescentParams,
    PotentialParams,
    Problem,
    Status,
    World,
)
from planners.clfcbf import ClfCbfController
from planners.compiled import CompiledLoop
from planners.descent import descend
from planners.result import PlanResult

FloatArray = NDArray[np.float64]

PANDA = robots.load("panda")
UR5 = robots.load("ur5")
ARMS = {"panda": PANDA, "ur5": UR5}
STARTS = {
    "panda": np.array([0.0, -0.6, 0.0, -2.2, 0.0, 1.6, 0.8]),
    "ur5": np.array([0.0, -1.2, 1.2, -1.5, -1.5, 0.0]),
}
OTHER_FRAME = {"panda": "panda_link7", "ur5": "wrist_2_link"}
EMPTY = World(spheres=())


def sphere_world(center: list[float], radius: float = 0.08) -> World:
    """One filled sphere obstacle."""
    return World.from_dict(
        {
            "spheres": [],
            "obstacles": [
                {"type": "sphere", "position": center, "radius": radius, "influence": 0.1}
            ],
        }
    )


OFF_THE_WAY = {"panda": sphere_world([-0.45, 0.0, 0.6]), "ur5": sphere_world([0.0, 0.6, 0.6])}
"""A sphere behind or beside each arm, away from the starts and goals of these tests."""


def random_configuration(robot: robots.Robot, rng: np.random.Generator) -> FloatArray:
    """A configuration inside the limits (and inside ±2.5 rad)."""
    lo, up = np.maximum(robot.lower_limits, -2.5), np.minimum(robot.upper_limits, 2.5)
    return np.asarray(rng.uniform(lo, up), dtype=float)


def near(robot: robots.Robot, start: FloatArray, rng: np.random.Generator) -> FloatArray:
    """A configuration inside the limits within 0.4 rad of ``start`` on every joint."""
    return np.asarray(robot.clamp(start + rng.uniform(-0.4, 0.4, robot.nq)), dtype=float)


def placement(robot: robots.Robot, q: FloatArray, frame: str) -> pin.SE3:
    """Pose of ``frame`` at ``q``, on a fresh data of the robot's model."""
    data = robot.model.createData()
    pin.framesForwardKinematics(robot.model, data, q)
    return pin.SE3(data.oMf[robot.model.getFrameId(frame)])


def rotated(rotation: FloatArray, angle: float, rng: np.random.Generator) -> FloatArray:
    """``rotation`` turned by ``angle`` [rad] about a random axis of its own frame."""
    axis = rng.normal(size=3)
    axis /= np.linalg.norm(axis)
    return np.asarray(rotation @ pin.exp3(angle * axis), dtype=float)


def angle_between(a: FloatArray, b: FloatArray) -> float:
    """Angle of the rotation from ``a`` to ``b`` [rad]."""
    cos = (np.trace(a.T @ b) - 1.0) / 2.0
    return math.acos(min(1.0, max(-1.0, float(cos))))


def make_goal(
    robot: robots.Robot, name: str, q: FloatArray, kind: str, angle: float, seed: int
) -> Goal:
    """A goal of ``kind`` a small move and a rotation ``angle`` away from ``q``'s pose."""
    rng = np.random.default_rng(seed + 1000)
    if kind == "configuration":
        return Goal.configuration_goal(robot, near(robot, q, rng))
    if kind == "other_frame":
        frame = OTHER_FRAME[name]
        here = placement(robot, q, frame)
        return Goal.position_goal(robot, here.translation + rng.uniform(-0.1, 0.1, 3), frame)
    here = placement(robot, q, robot.tool_frame)
    rotation = rotated(here.rotation, angle, rng)
    if kind == "orientation":
        return Goal.pose_goal(robot, None, rotation)
    return Goal.pose_goal(robot, here.translation + rng.uniform(-0.1, 0.1, 3), rotation)


def error_vector(goal: Goal, robot: robots.Robot, q: FloatArray) -> FloatArray:
    """The goal's error at ``q``."""
    return np.array(residual(goal, robot, robot.kinematics(q)).vector)


def central_difference(goal: Goal, robot: robots.Robot, q: FloatArray, h: float) -> FloatArray:
    """``de/dq`` by central differences."""
    columns = []
    for j in range(q.size):
        dq = np.zeros(q.size)
        dq[j] = h
        columns.append((error_vector(goal, robot, q + dq) - error_vector(goal, robot, q - dq)) / h)
    return np.array(columns).T / 2.0


JACOBIAN_CASES = [
    (name, seed, kind, angle)
    for name in ("panda", "ur5")
    for seed in (0, 1, 2)
    for kind, angle in (
        ("pose", 0.7),
        ("pose", math.radians(179.0)),
        ("pose", math.radians(179.9)),
        ("orientation", 0.7),
        ("orientation", math.radians(179.0)),
        ("orientation", math.radians(179.9)),
        ("other_frame", 0.0),
        ("configuration", 0.0),
    )
]


@pytest.mark.parametrize(("name", "seed", "kind", "angle"), JACOBIAN_CASES)
def test_goal_jacobian_matches_central_differences(
    name: str, seed: int, kind: str, angle: float
) -> None:
    robot = ARMS[name]
    q = random_configuration(robot, np.random.default_rng(seed))
    goal = make_goal(robot, name, q, kind, angle, seed)
    res = residual(goal, robot, robot.kinematics(q))
    fd = central_difference(goal, robot, q, 1e-6)
    scale = max(1.0, float(np.abs(res.jacobian).max()))
    np.testing.assert_allclose(res.jacobian, fd, rtol=0, atol=1e-6 * scale)
    if kind in ("pose", "orientation"):
        # The angle is the one built in, the rotation part its weighted log.
        assert res.orientation_error == pytest.approx(angle, abs=1e-9)
        w = goal.orientation_weight
        assert float(np.linalg.norm(res.vector[-3:])) == pytest.approx(w * angle, abs=1e-9)
    if kind == "configuration":
        assert goal.configuration is not None
        np.testing.assert_allclose(res.vector, q - goal.configuration, rtol=0, atol=1e-15)
        assert res.joint_error == pytest.approx(float(np.abs(q - goal.configuration).max()))
    if kind == "other_frame":
        assert goal.position is not None
        here = placement(robot, q, goal.frame).translation
        np.testing.assert_allclose(res.vector, here - goal.position, rtol=0, atol=1e-12)


def test_rotation_from_quaternion_normalizes_and_refuses_a_zero_norm() -> None:
    half = 0.4
    quaternion = 3.0 * np.array([0.0, 0.0, math.sin(half), math.cos(half)])
    c, s = math.cos(2 * half), math.sin(2 * half)
    rz = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    np.testing.assert_allclose(goals.rotation_from_quaternion(quaternion), rz, atol=1e-12)
    rng = np.random.default_rng(7)
    for _ in range(5):
        q = rng.normal(size=4) * rng.uniform(0.1, 10.0)
        unit = q / np.linalg.norm(q)
        expected = pin.Quaternion(unit[3], unit[0], unit[1], unit[2]).matrix()
        np.testing.assert_allclose(goals.rotation_from_quaternion(q), expected, atol=1e-12)
    with pytest.raises(goals.InvalidGoalError) as caught:
        goals.rotation_from_quaternion([0.0, 0.0, 0.0, 0.0])
    assert caught.value.field == "goal.orientation"
    assert "goal.orientation" in str(caught.value) and "norm" in str(caught.value)
    with pytest.raises(goals.InvalidGoalError) as named:
        goals.rotation_from_quaternion([0.0, 0.0, 0.0, 1e-12], field="target.q")
    assert named.value.field == "target.q"
    with pytest.raises(goals.InvalidGoalError) as short:
        goals.rotation_from_quaternion([0.0, 0.0, 1.0])
    assert short.value.field == "goal.orientation"


def test_rotation_from_rpy_is_pinocchios_rz_ry_rx() -> None:
    rng = np.random.default_rng(3)
    for _ in range(10):
        r, p, y = rng.uniform(-math.pi, math.pi, 3).tolist()
        expected = pin.rpy.rpyToMatrix(r, p, y)
        np.testing.assert_allclose(goals.rotation_from_rpy([r, p, y]), expected, atol=1e-12)
        composed = pin.exp3(np.array([0, 0, y])) @ pin.exp3(np.array([0, p, 0]))
        composed = composed @ pin.exp3(np.array([r, 0, 0]))
        np.testing.assert_allclose(goals.rotation_from_rpy([r, p, y]), composed, atol=1e-12)
    with pytest.raises(goals.InvalidGoalError) as caught:
        goals.rotation_from_rpy([0.0, math.nan, 0.0])
    assert caught.value.field == "goal.rpy"


def test_invalid_goals_are_refused_with_their_field() -> None:
    two_link = robots.load("two_link")
    with pytest.raises(goals.InvalidGoalError) as planar:
        Goal.pose_goal(two_link, [1.0, 1.0], np.eye(3))
    assert planar.value.field == "goal.orientation" and "planar" in str(planar.value)
    with pytest.raises(goals.InvalidGoalError) as neither:
        Goal.pose_goal(PANDA, None, None)
    assert neither.value.field == "goal"
    with pytest.raises(goals.InvalidGoalError) as skew:
        Goal.pose_goal(PANDA, [0.4, 0.0, 0.4], np.diag([1.0, 1.0, 2.0]))
    assert skew.value.field == "goal.orientation"
    with pytest.raises(goals.UnknownGoalFrameError) as frame:
        Goal.position_goal(PANDA, [0.4, 0.0, 0.4], "no_such_frame")
    known = [str(f.name) for f in PANDA.model.frames]
    assert frame.value.field == "tool_frame" and frame.value.value == "no_such_frame"
    assert list(frame.value.known) == known
    assert all(name in str(frame.value) for name in ("panda_link7", "panda_hand_tcp"))
    with pytest.raises(goals.UnknownGoalFrameError):
        Goal.pose_goal(PANDA, None, np.eye(3), "no_such_frame")
    beyond = PANDA.upper_limits.copy()
    beyond[3] += 0.1
    with pytest.raises(robots.OutOfLimitsError) as limits:
        Goal.configuration_goal(PANDA, beyond)
    assert limits.value.field == "goal.configuration"
    with pytest.raises(goals.InvalidGoalError) as weight:
        Goal.pose_goal(PANDA, None, np.eye(3), orientation_weight=0.0)
    assert weight.value.field == "orientation_weight"


def in_limits(robot: robots.Robot, path: FloatArray) -> bool:
    """Whether every point of ``path`` is inside the joint limits."""
    return bool(np.all(path >= robot.lower_limits) and np.all(path <= robot.upper_limits))


def spatial_plan(robot: robots.Robot, world: World, start: FloatArray, goal: Goal) -> PlanResult:
    """The CLF-CBF plan with the spatial defaults (margin included)."""
    problem = Problem.create(robot, world, start, goal, margin=SPATIAL_MARGIN)
    return ClfCbfPlanner().plan(problem)


@pytest.mark.parametrize("world_name", ["empty", "sphere"])
@pytest.mark.parametrize("name", ["panda", "ur5"])
def test_pose_goals_converge_within_the_tolerances(name: str, world_name: str) -> None:
    robot = ARMS[name]
    start = STARTS[name]
    world = EMPTY if world_name == "empty" else OFF_THE_WAY[name]
    rng = np.random.default_rng(11)
    for _ in range(4):
        target = placement(robot, near(robot, start, rng), robot.tool_frame)
        goal = Goal.pose_goal(robot, target.translation, target.rotation)
        result = spatial_plan(robot, world, start, goal)
        assert result.status is Status.CONVERGED, result.reason
        end = placement(robot, result.path[-1], robot.tool_frame)
        assert float(np.linalg.norm(end.translation - target.translation)) <= 1e-3
        assert angle_between(end.rotation, target.rotation) <= 0.01
        assert in_limits(robot, result.path)
        assert result.min_clearance > SPATIAL_MARGIN


@pytest.mark.parametrize("name", ["panda", "ur5"])
def test_configuration_and_orientation_goals_converge(name: str) -> None:
    robot = ARMS[name]
    start = STARTS[name]
    rng = np.random.default_rng(5)
    for _ in range(3):
        q_goal = near(robot, start, rng)
        result = spatial_plan(robot, EMPTY, start, Goal.configuration_goal(robot, q_goal))
        assert result.status is Status.CONVERGED, result.reason
        assert (
            float(np.abs(result.path[-1] - q_goal).max()) <= SPATIAL_CLFCBF_DEFAULTS.joint_tolerance
        )
        assert in_limits(robot, result.path)
        target = placement(robot, near(robot, start, rng), robot.tool_frame).rotation
        result = spatial_plan(robot, EMPTY, start, Goal.pose_goal(robot, None, target))
        assert result.status is Status.CONVERGED, result.reason
        end = placement(robot, result.path[-1], robot.tool_frame)
        assert angle_between(end.rotation, target) <= 0.01
        assert in_limits(robot, result.path)


class PythonClfCbf(ClfCbfController):
    """The CLF-CBF controller with every step taken by the Python loop."""

    def compiled_loop(self, problem: Problem, params: DescentParams) -> CompiledLoop | None:
        return None


def python_plan(problem: Problem, params: DescentParams) -> PlanResult:
    """What :meth:`ClfCbfPlanner.plan` does on a spatial arm, in the Python loop."""
    qp = ClfCbfParams()
    shape = qp.clf_shape_for(problem.potential.shape, True)
    problem = problem.with_potential(PotentialParams(shape, problem.potential.repulsive_weight))
    limits = (problem.robot.lower_limits, problem.robot.upper_limits)
    controller = PythonClfCbf(qp, qp.slack_weight(problem.potential.repulsive_weight, True), limits)
    return descend(problem, controller, params)


@pytest.mark.parametrize("kind", ["pose", "configuration"])
def test_compiled_loop_equals_the_python_loop_for_goals(kind: str) -> None:
    start = STARTS["panda"]
    # A goal whose plan passes within the ball's influence (its rows active) and converges.
    q_goal = near(PANDA, start, np.random.default_rng(3))
    if kind == "pose":
        target = placement(PANDA, q_goal, PANDA.tool_frame)
        goal = Goal.pose_goal(PANDA, target.translation, target.rotation)
    else:
        goal = Goal.configuration_goal(PANDA, q_goal)
    world = sphere_world([0.5, 0.12, 0.5])
    problem = Problem.create(PANDA, world, start, goal, margin=0.02, self_collision=True)
    assert problem.self_collision and CompiledLoop.applies(problem)
    params = SPATIAL_CLFCBF_DEFAULTS
    compiled = ClfCbfPlanner(params).plan(problem)
    python = python_plan(problem, params)
    assert (compiled.status, compiled.steps, compiled.reason) == (
        python.status,
        python.steps,
        python.reason,
    )
    assert compiled.status is Status.CONVERGED
    assert compiled.min_clearance < 0.02 + 0.1  # the ball's rows were enforced
    np.testing.assert_allclose(compiled.path, python.path, rtol=0, atol=1e-9)
    np.testing.assert_allclose(compiled.clearance, python.clearance, rtol=0, atol=1e-9)
    np.testing.assert_allclose(compiled.potential, python.potential, rtol=1e-9, atol=1e-12)
    assert compiled.final_distance == pytest.approx(python.final_distance, abs=1e-9)


def test_a_plan_short_of_steps_ends_max_steps_with_its_distance() -> None:
    start = STARTS["panda"]
    target = placement(PANDA, near(PANDA, start, np.random.default_rng(2)), PANDA.tool_frame)
    goal = Goal.pose_goal(PANDA, target.translation, target.rotation)
    assert goal.kind is GoalKind.POSE
    problem = Problem.create(PANDA, EMPTY, start, goal, margin=SPATIAL_MARGIN)
    short = DescentParams(
        epsilon=0.05, nb_steps=10, goal_tolerance=1e-3, stop_at_goal=True, tolerance=1e-3
    )
    result = ClfCbfPlanner(short).plan(problem)
    assert result.status is Status.MAX_STEPS
    assert not result.goal_reached
    end = placement(PANDA, result.path[-1], PANDA.tool_frame)
    error = float(np.linalg.norm(end.translation - target.translation))
    assert error > 1e-3
    assert f"{error * 1e3:.3g} mm from the goal position" in result.reason
    assert "outside the tolerances" in result.reason


@pytest.mark.parametrize("tolerance", [1e-3, 0.05, 10.0])
def test_converged_only_within_the_tolerances(tolerance: float) -> None:
    # A large control tolerance stops the loop early: the stop must then be a stall, not a
    # convergence, unless the end point is within every goal tolerance.
    start = STARTS["panda"]
    rng = np.random.default_rng(9)
    for stop_at_goal in (True, False):
        target = placement(PANDA, near(PANDA, start, rng), PANDA.tool_frame)
        goal = Goal.pose_goal(PANDA, target.translation, target.rotation)
        problem = Problem.create(PANDA, EMPTY, start, goal, margin=SPATIAL_MARGIN)
        params = DescentParams(
            epsilon=0.05,
            nb_steps=400,
            tolerance=tolerance,
            goal_tolerance=1e-3,
            stop_at_goal=stop_at_goal,
        )
        result = ClfCbfPlanner(params).plan(problem)
        end = placement(PANDA, result.path[-1], PANDA.tool_frame)
        within = (
            float(np.linalg.norm(end.translation - target.translation)) <= 1e-3
            and angle_between(end.rotation, target.rotation) <= 0.01
        )
        assert (result.status is Status.CONVERGED) == within, result.reason
        assert result.goal_reached == within
        if tolerance == 10.0:
            assert result.status is Status.STALLED and result.steps == 0
