"""Whole-body protection, 3-D obstacles and joint limits in the planners."""

from __future__ import annotations

import coal
import numpy as np
import pinocchio as pin

import robots
from planners import (
    ClfCbfParams,
    ClfCbfPlanner,
    DescentParams,
    GradientPlanner,
    PotentialParams,
    Problem,
    Shape,
    Status,
    World,
    load_world,
)
from planners.clfcbf import ClfCbfController
from planners.descent import evaluate
from planners.qp import BARRIER_SLOTS

PANDA = robots.load("panda")
Q_START = np.array([-0.9, 0.2, 0.0, -1.8, 0.0, 2.0, 0.8])
Q_GOAL = np.array([0.9, 0.2, 0.0, -1.8, 0.0, 2.0, 0.8])
BALL = np.array([0.35, 0.0, 0.6])
BALL_WORLD = World.from_dict(
    {
        "spheres": [],
        "obstacles": [
            {"type": "sphere", "radius": 0.08, "position": BALL.tolist(), "influence": 0.1}
        ],
    }
)


def independent_clearance(
    robot: robots.Robot, q: np.ndarray, center: np.ndarray, r: float
) -> float:
    """Smallest signed distance of the robot's own collision model to a ball, by coal directly."""
    data, gdata = robot.model.createData(), pin.GeometryData(robot.collision_model)
    pin.updateGeometryPlacements(robot.model, data, robot.collision_model, gdata, q)
    req, res = coal.DistanceRequest(), coal.DistanceResult()
    ball, tf = coal.Sphere(r), coal.Transform3s(np.eye(3), center)
    out = np.inf
    for geom, placement in zip(robot.collision_model.geometryObjects, gdata.oMg, strict=True):
        res.clear()
        shape = robot.convex_geometries()[robot.collision_model.getGeometryId(geom.name)]
        out = min(out, coal.distance(shape, coal.Transform3s(placement), ball, tf, req, res))
    return float(out)


def test_panda_body_clfcbf_keeps_the_arm_clear_and_reaches_the_goal() -> None:
    goal = PANDA.tool_position(Q_GOAL)
    problem = Problem.create(PANDA, BALL_WORLD, Q_START, goal)
    assert problem.protect == "body"
    result = ClfCbfPlanner().plan(problem)
    assert result.goal_reached and result.final_distance < 0.01
    clearances = [independent_clearance(PANDA, q, BALL, 0.08) for q in result.path[::5]]
    assert min(clearances) >= -1e-6
    assert np.all(result.path >= PANDA.lower_limits) and np.all(result.path <= PANDA.upper_limits)
    tool_only = ClfCbfPlanner().plan(
        Problem.create(PANDA, BALL_WORLD, Q_START, goal, protect="tool")
    )
    assert tool_only.goal_reached and tool_only.min_clearance > 0.0  # the tool stays clear...
    worst = min(independent_clearance(PANDA, q, BALL, 0.08) for q in tool_only.path[::5])
    assert worst < -0.05  # ...but a link passes through the ball


def test_two_link_body_keeps_its_links_out_of_the_spheres() -> None:
    # Every classic two-link start has a link inside a sphere (the classic exercise protects
    # only the tool), so this start is one whose links are clear.
    world = load_world("sphereworld")
    arm = robots.load("two_link")
    start, goal = [-2.951, 1.3], world.goals[1, :2]
    loop = DescentParams(epsilon=0.1, nb_steps=200)
    potential = PotentialParams(Shape.QUADRATIC, 1.0)
    body = ClfCbfPlanner(loop).plan(
        Problem.create(arm, world, start, goal, potential, protect="body")
    )
    assert body.status is not Status.COLLISION and body.min_clearance >= 0.0
    filled = [s for s in world.spheres if not s.hollow]
    for q in body.path[::4]:
        for s in filled:
            assert independent_clearance(arm, q, s.center, s.radius) >= -1e-6
    tool = ClfCbfPlanner(loop).plan(Problem.create(arm, world, start, goal, potential))
    worst = min(
        independent_clearance(arm, q, s.center, s.radius) for q in tool.path[::4] for s in filled
    )
    assert worst < -1.0


def test_gradient_planner_clamps_to_limits_and_says_so() -> None:
    point = robots.load("point")  # prismatic joints limited to [-12, 12] m
    result = GradientPlanner(DescentParams(epsilon=0.1, nb_steps=200), joint_limits=True).plan(
        Problem.create(point, World(spheres=()), [11.0, 0.0], [13.0, 0.0])
    )
    assert np.all(result.path <= 12.0)
    assert result.path[-1, 0] == 12.0
    assert result.status is Status.STALLED
    assert "joint limit blocks 'joint_x' at its upper limit 12" in result.reason


def test_clfcbf_limit_rows_are_barriers_on_each_joint() -> None:
    q = np.array([0.0, 0.0, 0.0, -0.3, 0.0, 1.5, 0.0])
    problem = Problem.create(PANDA, BALL_WORLD, q, [0.5, 0.0, 0.5])
    state = evaluate(problem, problem.total_potential(), problem.start)
    params = ClfCbfParams(c_h=2.0, velocity_bound=1.5)
    controller = ClfCbfController(params, 1e4, (PANDA.lower_limits, PANDA.upper_limits))
    data = controller.build(state)
    n = min(problem.protection.n_rows, BARRIER_SLOTS)  # barrier rows: at most the slots
    assert data.A.shape == (1 + n + 14, 8)
    A = data.A.toarray()
    np.testing.assert_array_equal(A[1 + n : 1 + n + 7, :7], np.eye(7))
    np.testing.assert_allclose(data.lower[1 + n : 1 + n + 7], -2.0 * (q - PANDA.lower_limits))
    np.testing.assert_allclose(data.upper[1 + n : 1 + n + 7], 2.0 * (PANDA.upper_limits - q))
    np.testing.assert_array_equal(data.upper[1 + n + 7 :], 1.5)
    active = state.barrier.active
    assert (~active).any()
    enforced = np.isfinite(data.lower[1 : 1 + n])
    assert enforced.sum() == min(int(active.sum()), n)


def test_infeasible_is_reached_when_a_step_overshoots_a_limit() -> None:
    # ε · c_h = 4 > 1: the first step (u at the velocity bound 3) overshoots the limit x = 12
    # by 2 m; coming back then needs u <= -8, beyond the bound: the QP is infeasible.
    point = robots.load("point")
    result = ClfCbfPlanner(
        DescentParams(epsilon=1.0, nb_steps=10),
        ClfCbfParams(c_v=10.0, c_h=4.0, velocity_bound=3.0, joint_limits=True),
    ).plan(Problem.create(point, World(spheres=()), [11.0, 0.0], [13.0, 0.0]))
    assert result.status is Status.INFEASIBLE
    assert result.failed_step == 1 == result.steps
    assert "primal infeasible" in result.reason
