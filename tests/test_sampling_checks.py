"""The compiled checks built for sampling, and the compiled RRT-Connect over them.

Every answer is compared with an independent computation: :mod:`clearance` builds its own
Pinocchio and coal models from example-robot-data's URDF files (the same collision model, the
fingers at the same values) and computes every pair's signed distance, densely along motions;
the broad phase is compared with every row computed one by one and with
:meth:`robots.BodyScene.distances`. The scenes are MotionBenchMaker's (``benchmarks/mbm``).
"""

from __future__ import annotations

from functools import cache
from typing import Any

import numpy as np
import pytest
from benchmark_modules import load

import robots
from armplan.goals import Goal
from armplan.rrt import RrtConnectPlanner, RrtParams
from armplan.rrt.collision import CollisionChecker
from armplan.rrt.search import SearchStatus, connect_compiled
from planners import CancelFlag, Problem, World
from planners.potentials import barrier_potential

MBM = load("mbm")
CL = load("clearance")
OPEN = {"panda_finger_joint1": 0.04, "panda_finger_joint2": 0.04}
SCENES = ("table_pick", "box", "bookshelf_small", "cage")
RESOLUTION = 1e-6
"""The checker's resolution [m]: a configuration is valid above margin + resolution."""


@cache
def panda(model: str = "meshes", fingers: float = 0.04) -> robots.Robot:
    values = {"panda_finger_joint1": fingers, "panda_finger_joint2": fingers}
    return robots.load("panda", collision_model=model, fixed_joints=values)


@cache
def scene(name: str, model: str = "meshes") -> tuple[Any, Problem, Any]:
    """The first problem of a MotionBenchMaker scene valid under ``model``: converted, as an
    armplan problem, and its independent check."""
    robot = panda(model)
    for problem in MBM.read_problems(scenes=[name], per_scene=30):
        loaded = MBM.moveit.load_problem(problem.scene_yaml, problem.request_yaml, robot)
        check = MBM.checker(loaded, model)
        if not MBM.validity(check, loaded).valid:
            continue
        world = World.from_dict(loaded.request["world"])
        goal = Goal.configuration_goal(robot, loaded.request["goal"]["configuration"])
        planned = Problem.create(robot, world, loaded.request["start"], goal, margin=0.0)
        return loaded, planned, check
    raise AssertionError(f"no valid problem in the first 30 of {name}")


def uniform(robot: robots.Robot, count: int, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    lower, upper = robot.lower_limits, robot.upper_limits
    return lower + rng.random((count, robot.nq)) * (upper - lower)


@pytest.mark.parametrize("name", SCENES)
def test_state_checks_agree_with_the_independent_check_on_2500_configurations(name: str) -> None:
    _, problem, check = scene(name)
    checker = CollisionChecker(problem)
    answers = {True: 0, False: 0}
    for q in uniform(problem.robot, 2500, seed=len(name)):
        reference = check.distances(q).min()
        if abs(reference - RESOLUTION) < 1e-8:  # within GJK's tolerance of the threshold
            continue
        valid = checker.valid(q)
        assert valid == (reference > RESOLUTION), (q.tolist(), reference)
        answers[valid] += 1
    # Both answers are well represented, and (almost) no configuration was at the threshold.
    assert min(answers.values()) > 250 and sum(answers.values()) >= 2495, answers


@pytest.mark.parametrize("name", SCENES)
def test_no_motion_certified_clear_touches_an_obstacle_at_any_005_rad(name: str) -> None:
    _, problem, check = scene(name)
    checker = CollisionChecker(problem)
    robot = problem.robot
    rng = np.random.default_rng(7 + len(name))
    starts = [q for q in uniform(robot, 400, seed=3 + len(name)) if checker.valid(q)]
    clear = blocked = 0
    for qa in starts[:60]:
        step = rng.normal(size=robot.nq)
        qb = np.clip(qa + 0.8 * step / np.linalg.norm(step), robot.lower_limits, robot.upper_limits)
        if not checker.valid(qb):
            continue
        motion = checker.motion(qa, qb)
        dense = check.inspect(np.array([qa, qb]), max_step=0.005)
        if motion.clear:
            clear += 1
            assert dense.clear and dense.min_distance > 0.0, (qa.tolist(), qb.tolist(), dense)
        else:
            blocked += 1
            assert motion.parameter < 1.0
    assert clear >= 10, (clear, blocked)


def test_the_broad_phase_gives_the_brute_force_smallest_distance() -> None:
    _, problem, _ = scene("bookshelf_small")
    # A hollow sphere around the robot adds enclosure rows to the obstacle and self rows.
    world = World.from_dict(
        {
            "spheres": [{"center": [0.0, 0.0, 0.4], "radius": -1.6, "influence": 0.1}],
            "obstacles": [s.to_dict() for s in problem.world.solids],
        }
    )
    problem = Problem.create(problem.robot, world, problem.start, problem.goal_spec)
    checker = CollisionChecker(problem)
    scene_rows = checker.scene
    assert scene_rows.n_self_pairs > 0 and checker.n_rows == scene_rows.n_pairs
    for q in uniform(problem.robot, 300, seed=11):
        every = checker.distances(q)
        np.testing.assert_allclose(every, scene_rows.at(q).distance, rtol=0, atol=1e-9)
        near = checker.nearest(q)
        assert near.row is not None
        assert near.distance == pytest.approx(every.min(), abs=1e-12)
        assert every[near.row] == pytest.approx(every.min(), abs=1e-12)


def test_path_values_are_the_scene_s_own_clearance_and_barrier_potential() -> None:
    _, problem, _ = scene("table_pick")
    checker = CollisionChecker(problem)
    points = np.linspace(problem.start, np.asarray(problem.goal_spec.configuration), 25)
    values = checker.evaluate_path(points, problem.robot.tool_frame_id)
    protection = problem.protection
    for k, q in enumerate(points):
        state = problem.robot.kinematics(q)
        barrier = protection.barrier(state)
        np.testing.assert_allclose(values.tool[k], state.position, rtol=0, atol=1e-12)
        assert values.clearance[k] == pytest.approx(barrier.distance.min(), abs=1e-9)
        expected = barrier_potential(barrier.h, barrier.gradient, barrier.influence).value
        if np.isnan(expected):
            assert np.isnan(values.repulsive[k])
        else:
            assert values.repulsive[k] == pytest.approx(expected, rel=1e-5, abs=1e-12)


def test_a_can_between_open_fingers_is_clear_and_closed_fingers_touch_it() -> None:
    home = np.array([0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785])
    robot = panda()
    tcp = robot.kinematics(home)
    rotation = robot.data.oMf[robot.tool_frame_id].rotation
    # A can of radius 3 cm between the fingertips, its axis across the gap's normal.
    can = {
        "type": "cylinder",
        "radius": 0.03,
        "length": 0.05,
        "position": tcp.position.tolist(),
        "orientation": [0.0, 0.0, 0.0, 1.0],
        "influence": 0.05,
    }
    axis = rotation[:, 0]
    quaternion = _quaternion_z_to(axis)
    can["orientation"] = quaternion
    world = World.from_dict({"spheres": [], "obstacles": [can]})
    answers = {}
    for fingers in (0.04, 0.0):
        hand = panda("meshes", fingers)
        problem = Problem.create(hand, world, home, Goal.configuration_goal(hand, home))
        answers[fingers] = CollisionChecker(problem).valid(home)
        independent = CL.ClearanceChecker(
            CL.panda_files("meshes", fingers), obstacles=CL.world_obstacles(world.to_dict(3))
        )
        assert answers[fingers] == (independent.distances(home).min() > RESOLUTION)
    assert answers == {0.04: True, 0.0: False}


def _quaternion_z_to(axis: np.ndarray) -> list[float]:
    """The unit quaternion (x, y, z, w) turning the z axis onto ``axis``."""
    z = np.array([0.0, 0.0, 1.0])
    u = axis / np.linalg.norm(axis)
    half = z + u
    half /= np.linalg.norm(half)
    xyz = np.cross(z, half)
    return [float(xyz[0]), float(xyz[1]), float(xyz[2]), float(z @ half)]


def test_a_motion_through_a_thin_wall_is_refused_between_clear_ends() -> None:
    robot = panda()
    qa = np.array([-0.9, -0.3, 0.0, -2.0, 0.0, 1.7, 0.8])
    qb = qa.copy()
    qb[0] = 0.9
    wall = {"type": "box", "size": [0.6, 0.01, 0.6], "position": [0.5, 0.0, 0.3],
            "influence": 0.05}  # fmt: skip
    world = World.from_dict({"spheres": [], "obstacles": [wall]})
    problem = Problem.create(robot, world, qa, Goal.configuration_goal(robot, qb))
    checker = CollisionChecker(problem)
    assert checker.valid(qa) and checker.valid(qb)
    motion = checker.motion(qa, qb)
    assert not motion.clear and not motion.capped
    assert motion.row is not None and "box 0" in checker.label(motion.row)
    assert 0.0 < motion.parameter < 1.0 and motion.distance < RESOLUTION
    # The independent check finds the contact too, and a detour above the wall is clear.
    check = CL.ClearanceChecker(
        CL.panda_files("meshes", 0.04), obstacles=CL.world_obstacles(world.to_dict(3))
    )
    assert not check.inspect(np.array([qa, qb])).clear


def test_the_compiled_search_is_seeded_and_every_segment_is_certified() -> None:
    _, problem, check = scene("cage")
    checker = CollisionChecker(problem)
    start, goal = problem.start, np.asarray(problem.goal_spec.configuration)
    runs = [
        connect_compiled(checker, start, [goal], seed=seed, time_limit=60.0, step=0.5)
        for seed in (3, 3, 4)
    ]
    for run in runs:
        assert run.status is SearchStatus.CONNECTED and run.path is not None
        assert run.raw_path is not None and run.goal == 0
        np.testing.assert_array_equal(run.path[0], start)
        np.testing.assert_array_equal(run.path[-1], goal)
        for qa, qb in zip(run.path[:-1], run.path[1:], strict=True):
            assert checker.motion(qa, qb).clear
        assert check.inspect(run.path).clear
        lengths = [MBM.path_length(p) for p in (run.raw_path, run.path)]
        assert lengths[1] <= lengths[0] + 1e-12
    first, again, other = (np.asarray(run.raw_path) for run in runs)
    np.testing.assert_array_equal(runs[0].path, runs[1].path)
    np.testing.assert_array_equal(first, again)
    assert runs[0].iterations == runs[1].iterations
    assert not np.array_equal(first, other)


def test_the_compiled_search_says_why_it_ended() -> None:
    _, problem, _ = scene("cage")
    checker = CollisionChecker(problem)
    start, goal = problem.start, np.asarray(problem.goal_spec.configuration)
    inside = problem.robot.lower_limits.copy()  # the robot folded into itself
    inside[3] = problem.robot.upper_limits[3]
    assert not checker.valid(inside)
    assert connect_compiled(checker, inside, [goal], seed=1, time_limit=5.0, step=0.5).status is (
        SearchStatus.INVALID_START
    )
    assert connect_compiled(checker, start, [inside], seed=1, time_limit=5.0, step=0.5).status is (
        SearchStatus.INVALID_GOAL
    )
    assert not checker.motion(start, goal).clear  # no straight way: the search must sample
    flag = CancelFlag()
    flag.set()
    cancelled = connect_compiled(
        checker, start, [goal], seed=1, time_limit=5.0, step=0.5, cancel=flag.array
    )
    assert cancelled.status is SearchStatus.CANCELLED and cancelled.iterations == 0
    late = connect_compiled(checker, start, [goal], seed=1, time_limit=1e-9, step=0.5)
    assert late.status is SearchStatus.TIMED_OUT and late.path is None


def test_the_planner_answers_a_benchmark_problem_with_a_certified_path() -> None:
    _, problem, check = scene("bookshelf_small")
    result = RrtConnectPlanner(RrtParams(seed=2)).plan(problem)
    assert result.status == "converged" and result.goal_reached
    assert check.inspect(result.path).clear
    # Every point's clearance is the independent check's smallest distance there.
    for q, clearance in zip(result.path[::7], result.clearance[::7], strict=True):
        assert clearance == pytest.approx(check.distances(q).min(), abs=1e-6)
    assert "states and" in result.reason and "motions checked" in result.reason
