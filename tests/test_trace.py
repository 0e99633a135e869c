"""Safety traces: the rows that held a plan, checked against independent distances and steps."""

from __future__ import annotations

import json
from functools import cache
from typing import Any

import coal
import numpy as np
import pinocchio as pin
from benchmark_modules import load

from service.planning import PlanExecutor
from service.protocol import PlanResponse

AP = load("arm_problems")
CL = load("clearance")


@cache
def executor() -> PlanExecutor:
    return PlanExecutor("trace-test")


def plan(request: dict[str, Any]) -> PlanResponse:
    return executor().plan(json.dumps(request).encode())


def independent_distance(body: str, sphere: Any, q: np.ndarray) -> float:
    """coal's distance from ``body`` of example-robot-data's Panda to ``sphere`` at ``q``."""
    check = CL.ClearanceChecker(AP.robot_files(), [])  # the problems' collision model
    pin.forwardKinematics(check.model, check.data, q)
    pin.updateGeometryPlacements(check.model, check.data, check.geom, check.geom_data)
    index = check.names.index(body)
    placed = check.geom_data.oMg[index]
    shape = check.geom.geometryObjects[index].geometry
    request, result = coal.DistanceRequest(), coal.DistanceResult()
    request.enable_signed_distance = True
    return float(
        coal.distance(
            shape,
            coal.Transform3s(placed.rotation, placed.translation),
            coal.Sphere(sphere.radius),
            coal.Transform3s(np.eye(3), np.array(sphere.center, dtype=float)),
            request,
            result,
        )
    )


def test_the_panda_trace_names_the_pair_at_the_smallest_clearance() -> None:
    problem = AP.problems()[0]
    reply = plan(AP.request(problem, trace=True))
    trace = reply.trace
    assert trace is not None and reply.status == "converged"
    n = len(reply.path)
    assert len(trace.clf_value) == len(trace.rows) == len(trace.min_barrier) == n
    clearance = np.array(reply.clearance, dtype=float)
    k = int(np.argmin(clearance))
    rows, hs = trace.rows[k], trace.rows_h[k]
    j = int(np.nanargmin(np.array(hs, dtype=float)))
    label = trace.row_labels[rows[j]]
    body, obstacle = label.split(" / ")
    assert obstacle == "sphere 0"
    h = hs[j]
    assert h is not None and h == trace.min_barrier[k]
    assert h + reply.margin == clearance[k]
    q = np.array(reply.path[k], dtype=float)
    truth = independent_distance(body, problem.spheres[0], q)
    assert abs(truth - reply.margin - h) < 1e-6, (truth, h)
    # The step into the smallest clearance was held by that row: tight on the way in.
    tight = [trace.row_labels[r] for r, t in zip(trace.rows[k - 1], trace.rows_tight[k - 1],
                                                strict=True) if t]  # fmt: skip
    assert label in tight
    first, last = trace.clf_value[0], trace.clf_value[-1]
    assert trace.slack[0] is not None and first is not None and last is not None
    assert last < first


def test_a_plan_with_its_trace_is_the_same_plan() -> None:
    problem = AP.problems()[0]
    traced = plan(AP.request(problem, trace=True))
    plain = plan(AP.request(problem))
    assert plain.trace is None
    assert traced.model_dump(exclude={"trace", "planning_time_s"}) == plain.model_dump(
        exclude={"trace", "planning_time_s"}
    )


def test_the_gradient_trace_parts_add_up_to_the_steps_taken() -> None:
    request = {
        "robot": "point",
        "planner": "potential",
        "start": [-7.5, 1.5],
        "goal": [8.25, 0.0],
        "epsilon": 0.01,
        "trace": True,
    }
    reply = plan(request)
    trace = reply.trace
    assert trace is not None and trace.attractive_gradient is not None
    assert trace.repulsive_gradient is not None
    path = np.array(reply.path)
    gradient = np.array(trace.attractive_gradient) + np.array(trace.repulsive_gradient)
    steps = -(path[1:] - path[:-1]) / 0.01
    np.testing.assert_allclose(steps, gradient[:-1], rtol=1e-9, atol=1e-12)
    repelled = [k for k, rows in enumerate(trace.rows) if any(r >= 0 for r in rows)]
    assert repelled  # the path passes inside some sphere's influence
    k = repelled[0]
    assert np.abs(np.array(trace.repulsive_gradient[k], dtype=float)).max() > 0.0
    assert all(h is not None and h > 0.0 for h in trace.rows_h[k] if h is not None)


def test_rrt_connect_plans_have_no_trace() -> None:
    request = {
        "robot": "point",
        "planner": "rrtconnect",
        "start": [-7.5, 1.5],
        "goal": [8.25, 0.0],
        "trace": True,
    }
    reply = plan(request)
    assert reply.status == "converged" and reply.trace is None
