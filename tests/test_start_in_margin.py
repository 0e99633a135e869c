"""A start clear of contact but inside the margin is planned: the path leaves the margin first.

Only a start that touches or is inside an obstacle (``d <= 0``) is ``start_in_collision``. A
start with ``0 < d <= margin`` gets a plan whose first points move out of the margin, none of
them closer to anything than the start, with a warning in the reply. The claims are checked
independently: the point robot's distances in closed form, the Panda's by
``benchmarks/clearance.py`` (its own Pinocchio and coal models) on the densely sampled path.
"""

from __future__ import annotations

import json
from typing import Any, Final

import numpy as np
import pytest
from benchmark_modules import load

from service.errors import StartInCollisionError
from service.planning import ESCAPE_TIMING_SHARE, PlanExecutor, start_distance
from service.protocol import PlanResponse

clearance = load("clearance")
PANDA_CHECK: Final = clearance.ClearanceChecker(clearance.panda_files("meshes", 0.0))
"""The independent check's Panda (fingers closed, as the plain request's)."""

PANDA_START: Final = [0.0, -0.6, 0.0, -2.0, 0.0, 1.6, 0.8]
PANDA_GOAL: Final = [0.4, 0.3, 0.4]
MARGIN: Final = 0.01
"""The Panda's default margin [m]."""
SAMPLE_STEP: Final = 0.005
"""Joint step of the independent check's samples [rad]."""


@pytest.fixture(scope="module")
def executor() -> PlanExecutor:
    return PlanExecutor("margin-test")


def panda_request(radius: float, planner: str) -> dict[str, Any]:
    """A plain Panda request with one ball 0.25 m above the hand, of ``radius`` [m]."""
    hand = PANDA_CHECK.frame_position(np.array(PANDA_START), "panda_hand")
    center = (hand + np.array([0.0, 0.0, 0.25])).tolist()
    world = {"spheres": [{"center": center, "radius": radius}]}
    return {"robot": "panda", "planner": planner, "start": PANDA_START, "goal": PANDA_GOAL,
            "world": world}  # fmt: skip


def radius_at(executor: PlanExecutor, distance: float) -> float:
    """The ball's radius that puts the Panda's start ``distance`` [m] from it (bisection)."""
    low, high = 0.0, 0.25
    for _ in range(60):
        mid = 0.5 * (low + high)
        _, problem = executor.prepared(json.dumps(panda_request(mid, "clfcbf")).encode())
        if start_distance(problem)[0] > distance:
            low = mid
        else:
            high = mid
    return low


def plan(executor: PlanExecutor, request: dict[str, Any]) -> PlanResponse:
    return executor.plan(json.dumps(request).encode())


def left_at(distances: np.ndarray, margin: float) -> int:
    """Index of the first sample outside the margin."""
    outside = np.flatnonzero(distances > margin)
    assert outside.size, "the path never leaves the margin"
    return int(outside[0])


@pytest.mark.parametrize("planner", ["clfcbf", "potential", "rrtconnect"])
def test_a_panda_start_9_mm_from_a_ball_leaves_the_margin_then_plans(
    executor: PlanExecutor, planner: str
) -> None:
    request = panda_request(radius_at(executor, 0.009), planner)
    reply = plan(executor, request)

    assert reply.status == "converged", reply.reason
    assert reply.path[0] == PANDA_START
    warning = [w for w in reply.warnings if w.startswith("the start is inside the margin")]
    assert len(warning) == 1, reply.warnings
    assert warning[0].startswith(
        "the start is inside the margin 0.01 m (panda_link6_0 / sphere 0 at d = 0.009 m): the "
        "path first leaves the margin, in "
    )
    assert reply.trajectory is not None, reply.trajectory_error
    assert reply.trajectory.points[0].positions == pytest.approx(PANDA_START, abs=1e-12)

    ball = request["world"]["spheres"][0]
    check = clearance.ClearanceChecker(
        clearance.panda_files("meshes", 0.0),
        spheres=[clearance.Sphere(tuple(ball["center"]), ball["radius"])],
    )
    obstacle_rows = slice(check.n_self, None)
    d_start = float(check.distances(np.array(PANDA_START))[obstacle_rows].min())
    assert d_start == pytest.approx(0.009, abs=1e-6)
    samples = clearance.sample_path(np.array(reply.path), SAMPLE_STEP)
    d = np.array([check.distances(q)[obstacle_rows].min() for q in samples])
    leave = left_at(d, MARGIN)
    assert leave > 0
    assert d[:leave].min() >= d_start - 1e-6  # none closer than the start on the way out
    assert d[leave:].min() >= MARGIN - 1e-6  # then the margin holds
    assert check.check(np.array(reply.path), SAMPLE_STEP).self_clearance > 0.0
    # The timed curve is certified by the start's own distance: nothing of it comes closer.
    timed = np.array([p.positions for p in reply.trajectory.points])
    curve = clearance.sample_path(timed, SAMPLE_STEP)
    d_timed = np.array([check.distances(q)[obstacle_rows].min() for q in curve])
    assert d_timed.min() >= ESCAPE_TIMING_SHARE * d_start - 1e-6


def test_a_panda_start_in_contact_is_refused_with_its_distance(executor: PlanExecutor) -> None:
    request = panda_request(radius_at(executor, -0.001), "clfcbf")
    with pytest.raises(StartInCollisionError) as caught:
        plan(executor, request)
    assert caught.value.args[0] == (
        "start is in collision: panda_link6_0 / sphere 0 (signed distance -0.001 m <= 0)"
        "; choose a start in free space (signed distance > 0)"
    )


def test_a_panda_start_outside_the_margin_gets_no_warning(executor: PlanExecutor) -> None:
    reply = plan(executor, panda_request(radius_at(executor, 0.02), "clfcbf"))
    assert reply.status == "converged"
    assert not [w for w in reply.warnings if "inside the margin" in w]


def test_the_point_robot_leaves_a_margin_by_the_closed_form_distance(
    executor: PlanExecutor,
) -> None:
    """The tool point 0.05 m from a ball under a 0.2 m margin; ``d = |x − c| − r`` exactly."""
    center, radius, margin = np.array([1.0, 0.0]), 0.5, 0.2
    start = [1.55, 0.0]
    request = {"robot": "point", "planner": "clfcbf", "start": start, "goal": [3.0, 1.0],
               "margin": margin, "nb_steps": 5000,
               "world": {"spheres": [{"center": [1.0, 0.0, 0.0], "radius": radius}]}}  # fmt: skip
    reply = plan(executor, request)

    # The point robot's CLF-CBF plan stalls short of this goal on its CLF slack (the classic
    # behaviour); what is checked is the way out and the margin after it.
    assert reply.status in ("converged", "stalled"), reply.reason
    assert any(w.startswith("the start is inside the margin 0.2 m (sphere 0 at d = 0.05 m)")
               for w in reply.warnings), reply.warnings  # fmt: skip
    path = np.array(reply.path)
    assert path[0].tolist() == start
    samples = clearance.sample_path(path, 1e-3)
    d = np.linalg.norm(samples - center, axis=1) - radius
    leave = left_at(d, margin)
    assert leave > 0
    assert d[:leave].min() >= 0.05 - 1e-9
    assert d[leave:].min() >= margin - 1e-6
    assert np.array(reply.clearance) == pytest.approx(
        np.linalg.norm(path - center, axis=1) - radius
    )


def test_the_trace_and_the_raw_length_count_the_way_out(executor: PlanExecutor) -> None:
    request = {**panda_request(radius_at(executor, 0.009), "clfcbf"), "trace": True}
    reply = plan(executor, request)
    assert reply.trace is not None
    assert len(reply.trace.slack) == len(reply.path) == len(reply.clearance)
    rrt = plan(executor, panda_request(radius_at(executor, 0.009), "rrtconnect"))
    path = np.array(rrt.path)
    length = float(np.linalg.norm(np.diff(path, axis=0), axis=1).sum())
    assert rrt.raw_path_length is not None and rrt.raw_path_length >= length - 1e-9
