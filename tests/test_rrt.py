"""RRT-Connect (OMPL) and the fallback: certified plans on every robot, seeds, hopeless goals.

Every path is checked by an independent computation densely interpolated: closed-form sphere
distances for the point robot and the two-link arm's tool point (its closed-form forward
kinematics), example-robot-data's models with coal (:mod:`clearance`) for the Panda and the UR5.
"""

from __future__ import annotations

import json
import math
import subprocess
import sys
import time
from functools import cache
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from benchmark_modules import load
from zenoh_fixtures import running, serve_command

import robots
from armplan.figures.data import QUADRATIC_STRONG
from armplan.rrt import RrtConnectPlanner, RrtParams
from clients import PlanClient
from planners.classic import Scenario
from planners.world import World, load_world
from service.planning import PlanExecutor
from service.ports import free_port, tcp_endpoint
from service.protocol import PlanResponse

CL = load("clearance")
LINK = 5.0
"""Length of each link of the two-link arm [m]."""
ALPHA50 = {"shape": "quadratic", "repulsive_weight": 50.0}
"""The classic world's strong repulsion: the gradient planner stalls before g1 from every start."""
START = [0.0, -0.6, 0.0, -2.2, 0.0, 1.6, 0.8]
"""The Panda's start."""
WALL = {
    "spheres": [],
    "obstacles": [
        {"type": "box", "size": [0.04, 0.6, 0.5], "position": [0.48, 0.0, 0.3], "influence": 0.1}
    ],
}
"""A wall between the Panda's tool and its goal behind it."""
WALL_GOAL = [0.62, 0.0, 0.40]
"""The goal behind the wall [m]."""
SLACK_TIME_LIMIT = 30.0
"""Compute deadline of the plans that must succeed [s]: far above their time on an idle machine
(about 1 s), so that a loaded one gives the same answer."""


@cache
def executor() -> PlanExecutor:
    return PlanExecutor("rrt-test")


def plan(request: dict[str, Any]) -> PlanResponse:
    return executor().plan(json.dumps(request).encode())


def world_distance(world: World, points: np.ndarray) -> np.ndarray:
    """Closed-form signed distance of planar points (k, 2) to the world's spheres [m]."""
    out = np.full(len(points), np.inf)
    for sphere in world.spheres:
        r = np.linalg.norm(points - np.asarray(sphere.center)[:2], axis=1)
        d = r - sphere.radius if sphere.radius > 0 else -sphere.radius - r
        out = np.minimum(out, d)
    return out


def two_link_tool(q: np.ndarray) -> np.ndarray:
    """The two-link arm's tool point, closed form, (k, 2) [m]."""
    t1, t12 = q[:, 0], q[:, 0] + q[:, 1]
    tool: np.ndarray = np.c_[LINK * (np.cos(t1) + np.cos(t12)), LINK * (np.sin(t1) + np.sin(t12))]
    return tool


def dense(path: Any, step: float = 1e-3) -> np.ndarray:
    samples: np.ndarray = CL.sample_path(np.asarray(path, dtype=float), step)
    return samples


# RRT-Connect on every robot --------------------------------------------------------------------


@pytest.mark.parametrize("start", range(5))
def test_point_robot_plans_are_clear_and_reach_g1(start: int) -> None:
    world, robot = load_world("sphereworld"), robots.load("point")
    problem = Scenario("point", "potential", start, 0, *QUADRATIC_STRONG).problem(world, robot)
    result = RrtConnectPlanner(RrtParams(seed=3)).plan(problem)
    assert result.status == "converged" and result.goal_reached, result.reason
    samples = dense(result.path)
    assert world_distance(world, samples).min() > 0.0
    assert np.all((robot.lower_limits <= samples) & (samples <= robot.upper_limits))
    np.testing.assert_allclose(result.path[0], world.starts[start, :2])
    assert np.linalg.norm(result.path[-1] - world.goals[0, :2]) <= 0.01


@pytest.mark.parametrize("start", range(5))
def test_two_link_plans_keep_the_tool_clear_and_reach_g2(start: int) -> None:
    world, robot = load_world("sphereworld"), robots.load("two_link")
    problem = Scenario("two_link", "potential", start, 1, *QUADRATIC_STRONG).problem(world, robot)
    result = RrtConnectPlanner(RrtParams(seed=3)).plan(problem)
    assert result.status == "converged" and result.goal_reached, result.reason
    samples = dense(result.path)
    tool = two_link_tool(samples)
    assert world_distance(world, tool).min() > 0.0
    assert np.all((robot.lower_limits <= samples) & (samples <= robot.upper_limits))
    assert np.linalg.norm(tool[-1] - world.goals[1, :2]) <= 0.01


def test_the_two_link_closed_form_is_the_model() -> None:
    robot = robots.load("two_link")
    q = np.random.default_rng(5).uniform(-3, 3, (20, 2))
    expected = two_link_tool(q)
    got = np.array([robot.tool_position(x)[:2] for x in q])
    np.testing.assert_allclose(got, expected, atol=1e-9)


def arm_checks(name: str, spheres: list[tuple[tuple[float, float, float], float]]) -> Any:
    files = CL.panda_files() if name == "panda" else CL.ur5_files()
    return CL.ClearanceChecker(files, [CL.Sphere(c, r) for c, r in spheres])


ARM_SCENES = {
    "panda": (START, [0.45, 0.40, 0.35], [((0.5, 0.12, 0.5), 0.08), ((0.45, 0.3, 0.45), 0.06)]),
    "ur5": ([0.0, -1.2, 1.2, -1.5, -1.5, 0.0], [0.12, 0.63, 0.4], [((0.46, 0.45, 0.4), 0.07)]),
}


def arm_request(name: str, **options: Any) -> dict[str, Any]:
    start, goal, spheres = ARM_SCENES[name]
    return {
        "robot": name,
        "planner": "rrtconnect",
        "start": start,
        "goal": goal,
        "time_limit": SLACK_TIME_LIMIT,
        "world": {
            "spheres": [],
            "obstacles": [
                {"type": "sphere", "position": list(c), "radius": r, "influence": 0.1}
                for c, r in spheres
            ],
        },
        **options,
    }


@pytest.mark.parametrize("name", ["panda", "ur5"])
def test_arm_plans_are_clear_by_the_margin_within_limits_and_reach_the_goal(name: str) -> None:
    reply = plan(arm_request(name, seed=2))
    assert reply.status == "converged" and reply.planner_used == "rrtconnect", reply.reason
    assert reply.final_distance is not None and reply.final_distance <= 1e-3
    check = arm_checks(name, ARM_SCENES[name][2]).check(np.array(reply.path), max_step=0.004)
    margin = reply.margin
    assert check.within_limits
    assert check.obstacle >= margin - 1e-6, check
    assert check.self_clearance >= margin - 1e-6, check
    assert reply.trajectory is not None and reply.trajectory.status in ("optimal", "polyline")
    timed = np.array([p.positions for p in reply.trajectory.points])
    assert arm_checks(name, ARM_SCENES[name][2]).check(timed, 0.004).obstacle >= margin - 1e-6


def test_the_same_seed_gives_the_same_path_and_another_seed_another() -> None:
    first = plan(arm_request("panda", seed=11, trajectory=False))
    again = plan(arm_request("panda", seed=11, trajectory=False))
    other = plan(arm_request("panda", seed=12, trajectory=False))
    assert first.status == again.status == other.status == "converged"
    assert first.path == again.path
    assert first.path != other.path


# The fallback ----------------------------------------------------------------------------------


def classic_alpha50(start: int, **options: Any) -> dict[str, Any]:
    world = load_world("sphereworld")
    return {
        "robot": "point",
        "planner": "potential",
        "potential": ALPHA50,
        "epsilon": 0.01,
        "nb_steps": 5000,
        "start": world.starts[start, :2].tolist(),
        "goal": world.goals[0, :2].tolist(),
        **options,
    }


@pytest.mark.parametrize("start", range(5))
def test_the_fallback_takes_the_five_stalled_classic_plans_to_g1(start: int) -> None:
    alone = plan(classic_alpha50(start))
    assert alone.status == "stalled" and alone.planner_used == "potential"
    assert alone.local_attempt is None
    reply = plan(classic_alpha50(start, fallback="rrtconnect"))
    assert reply.status == "converged" and reply.planner_used == "rrtconnect", reply.reason
    assert reply.planner == "potential"
    local = reply.local_attempt
    assert local is not None and local.status == "stalled" and local.planner == "potential"
    assert local.reason == alone.reason and local.steps == alone.steps
    world = load_world("sphereworld")
    assert np.linalg.norm(np.array(reply.path[-1]) - world.goals[0, :2]) <= 0.01
    assert world_distance(world, dense(reply.path)).min() > 0.0


def test_a_clfcbf_plan_blocked_by_a_wall_is_solved_by_the_fallback() -> None:
    base = {
        "robot": "panda",
        "planner": "clfcbf",
        "start": START,
        "goal": WALL_GOAL,
        "time_limit": SLACK_TIME_LIMIT,
    }
    alone = plan({**base, "world": WALL, "fallback": "none", "trajectory": False})
    assert alone.status in ("stalled", "max_steps") and not alone.goal_reached
    assert alone.final_distance is not None and alone.final_distance > 0.1
    reply = plan({**base, "world": WALL})  # the fallback is on by default on a spatial arm
    assert reply.status == "converged" and reply.planner_used == "rrtconnect", reply.reason
    assert reply.local_attempt is not None and reply.local_attempt.status == alone.status
    assert reply.local_attempt.reason == alone.reason
    wall = CL.ClearanceChecker(CL.panda_files(), [])
    check = wall.check(np.array(reply.path), max_step=0.004)
    assert check.self_clearance >= reply.margin - 1e-6
    # The wall itself by coal, independently of the service's scene.
    import coal
    import pinocchio as pin

    box = coal.Box(0.04, 0.6, 0.5)
    placement = coal.Transform3s(np.eye(3), np.array([0.48, 0.0, 0.3]))
    request, result = coal.DistanceRequest(), coal.DistanceResult()
    worst = math.inf
    for q in CL.sample_path(np.array(reply.path), 0.004):
        pin.forwardKinematics(wall.model, wall.data, q)
        pin.updateGeometryPlacements(wall.model, wall.data, wall.geom, wall.geom_data)
        for obj, placed in zip(wall.geom.geometryObjects, wall.geom_data.oMg, strict=True):
            result.clear()
            tf = coal.Transform3s(placed.rotation, placed.translation)
            worst = min(worst, coal.distance(obj.geometry, tf, box, placement, request, result))
    assert worst >= reply.margin - 1e-6


# Goals that cannot be reached ------------------------------------------------------------------


def test_a_goal_inside_an_obstacle_ends_without_a_goal_configuration_in_time() -> None:
    request = arm_request("panda", goal=[0.5, 0.12, 0.5], time_limit=3.0)
    reply = plan(request)
    assert reply.status in ("unreachable", "timed_out"), reply.reason
    assert reply.reason.startswith("no goal configuration")
    assert reply.path == [START] and not reply.goal_reached
    # The time limit bounds the search for a goal configuration: a third of it ends sooner.
    quick = plan({**request, "time_limit": 1.0})
    assert quick.status in ("unreachable", "timed_out"), quick.reason
    assert quick.reason.startswith("no goal configuration")
    if reply.status == "timed_out":
        assert quick.status == "timed_out", quick.reason
        assert quick.planning_time_s < reply.planning_time_s


def test_a_boxed_in_start_times_out_within_the_time_limit() -> None:
    walls = [
        {"type": "box", "size": list(size), "position": [x, y, 0.0], "influence": 0.5}
        for size, x, y in (
            ((0.2, 3.0, 1.0), -1.5, 0.0),
            ((0.2, 3.0, 1.0), 1.5, 0.0),
            ((3.2, 0.2, 1.0), 0.0, -1.5),
            ((3.2, 0.2, 1.0), 0.0, 1.5),
        )
    ]
    request = {
        "robot": "point",
        "planner": "rrtconnect",
        "start": [0.0, 0.0],
        "goal": [5.0, 5.0],
        "world": {"spheres": [], "obstacles": walls},
        "time_limit": 1.5,
    }
    began = time.perf_counter()
    reply = plan(request)
    elapsed = time.perf_counter() - began
    assert reply.status == "timed_out", reply.reason
    assert "no path found" in reply.reason and "states" in reply.reason
    assert elapsed >= 1.5  # it searched until its limit, never less
    assert reply.path == [[0.0, 0.0]]
    # It ends at its limit: the same search with a third of it ends sooner.
    quick = plan({**request, "time_limit": 0.5})
    assert quick.status == "timed_out" and "no path found" in quick.reason, quick.reason
    assert quick.planning_time_s < reply.planning_time_s


def test_bad_seed_and_fallback_are_invalid_requests_naming_the_field() -> None:
    from service.errors import error_detail

    for options, field in (({"seed": -1}, "seed"), ({"fallback": "prm"}, "fallback")):
        with pytest.raises(Exception) as caught:
            plan(classic_alpha50(0, **options))
        detail = error_detail(caught.value)
        assert detail.code == "invalid_request" and detail.field == field, detail
    with pytest.raises(Exception) as caught:
        plan(classic_alpha50(0, fallback="prm"))
    assert error_detail(caught.value).allowed == ["rrtconnect", "none"]


# Over zenoh and at exit -----------------------------------------------------------------------


def test_over_zenoh_a_fallback_plan_equals_the_in_process_one(client: PlanClient) -> None:
    request = classic_alpha50(2, fallback="rrtconnect", seed=5)
    remote = client.plan(request)
    local = plan(request)
    assert remote.planner_used == "rrtconnect" and remote.status == "converged"
    assert remote.path == local.path
    assert remote.local_attempt is not None and local.local_attempt is not None
    assert remote.local_attempt.reason == local.local_attempt.reason


def test_ompl_prints_nothing_while_planning_or_at_exit() -> None:
    code = (
        "import json\n"
        "from service.planning import PlanExecutor\n"
        f"r = PlanExecutor('x').plan(json.dumps({arm_request('panda', seed=1)!r}).encode())\n"
        "print(r.status)\n"
    )
    done = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, timeout=120, check=False
    )
    assert done.returncode == 0, done.stderr
    assert done.stdout == "converged\n"
    assert done.stderr == ""


def test_a_stopped_service_prints_no_exit_time_warnings(tmp_path: Path) -> None:
    port = free_port()
    command = serve_command("--listen", tcp_endpoint(port), "--workers", "1")
    with (
        running(command, tmp_path / "serve.log", port) as proc,
        PlanClient(tcp_endpoint(port)) as client,
    ):
        assert client.workers(1, timeout=60.0)
        reply = client.plan(arm_request("panda", seed=1, trajectory=False))
        assert reply.planner_used == "rrtconnect" and reply.status == "converged"
    assert proc.process.returncode == 0, proc.log_text()
    text = proc.log_text()
    assert "armplan service stopped" in text
    assert "nanobind" not in text and "leaked" not in text, text[-2000:]
