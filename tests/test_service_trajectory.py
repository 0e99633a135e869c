"""Plan replies with a trajectory: the request's limits, the ROS-shaped points, and errors."""

from __future__ import annotations

import json
from typing import Any

import numpy as np
import pytest
from benchmark_modules import load as load_benchmark

import robots
from service.errors import error_detail
from service.planning import PlanExecutor
from service.protocol import ErrorCode, PlanResponse, schemas

PANDA = robots.load("panda")
FRANKA_ACCELERATION = [15.0, 7.5, 10.0, 12.5, 15.0, 20.0, 20.0]
"""The Panda's joint acceleration limits in Franka's datasheet [rad/s²]."""


ARM_PROBLEMS = load_benchmark("arm_problems")


@pytest.fixture(scope="module")
def executor() -> PlanExecutor:
    return PlanExecutor("trajectory-test")


def plan(executor: PlanExecutor, **options: Any) -> PlanResponse:
    request = ARM_PROBLEMS.request(ARM_PROBLEMS.problems()[0], **options)
    return executor.plan(json.dumps(request).encode())


def arrays(reply: PlanResponse) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    trajectory = reply.trajectory
    assert trajectory is not None
    points = trajectory.points
    return (
        np.array([p.time_from_start for p in points]),
        np.array([p.positions for p in points]),
        np.array([p.velocities for p in points]),
        np.array([p.accelerations for p in points]),
    )


def test_a_panda_plan_with_a_trajectory_keeps_the_datasheet_limits(executor: PlanExecutor) -> None:
    reply = plan(executor, trajectory=True)
    trajectory = reply.trajectory
    assert reply.status == "converged" and trajectory is not None
    assert trajectory.status == "optimal", trajectory.reason
    assert trajectory.joint_names == PANDA.joint_names
    np.testing.assert_array_equal(trajectory.velocity_limits, PANDA.velocity_limits)
    np.testing.assert_array_equal(trajectory.acceleration_limits, FRANKA_ACCELERATION)
    times, q, v, a = arrays(reply)
    assert times[0] == 0.0 and np.all(np.diff(times) > 0.0)
    assert times[-1] == pytest.approx(trajectory.duration)
    path = reply.array("path")
    np.testing.assert_allclose(q[0], path[0], atol=1e-9)
    np.testing.assert_allclose(q[-1], path[-1], atol=1e-9)
    np.testing.assert_allclose(v[[0, -1]], 0.0, atol=1e-9)
    assert np.all(np.abs(v) <= np.array(trajectory.velocity_limits) * (1 + 1e-6))
    assert np.all(np.abs(a) <= np.array(FRANKA_ACCELERATION) * (1 + 1e-6))
    assert np.all(np.abs(v).max(axis=0) <= np.array(trajectory.peak_velocity) + 1e-9)
    assert np.all(q >= PANDA.lower_limits - 1e-9) and np.all(q <= PANDA.upper_limits + 1e-9)
    assert trajectory.min_clearance is not None and trajectory.min_clearance >= reply.margin
    # the points follow the timed curve: finite differences of positions are the velocities
    mid = slice(1, -2)
    step = np.diff(q, axis=0) / np.diff(times)[:, None]
    np.testing.assert_allclose(step[mid], 0.5 * (v[:-1] + v[1:])[mid], atol=0.05)


def test_the_request_s_own_limits_are_kept(executor: PlanExecutor) -> None:
    full = plan(executor, trajectory=True)
    slow = plan(executor, trajectory=True, velocity_scale=0.5, acceleration_scale=0.25)
    own = [0.3] * 7
    given = plan(executor, trajectory=True, velocity_limits=own, trajectory_rate=250.0)
    assert full.trajectory is not None and slow.trajectory is not None
    assert given.trajectory is not None
    np.testing.assert_allclose(
        slow.trajectory.velocity_limits, 0.5 * np.array(full.trajectory.velocity_limits)
    )
    assert np.all(
        np.array(slow.trajectory.peak_velocity)
        <= np.array(slow.trajectory.velocity_limits) * (1 + 1e-6)
    )
    assert slow.trajectory.duration > 1.5 * full.trajectory.duration
    assert given.trajectory.velocity_limits == own
    assert max(given.trajectory.peak_velocity) <= 0.3 * (1 + 1e-6)
    times = arrays(given)[0]
    assert np.median(np.diff(times)) == pytest.approx(1 / 250.0)


@pytest.mark.parametrize(
    ("options", "field"),
    [
        ({"acceleration_limits": [1.0, 2.0]}, "acceleration_limits"),
        ({"velocity_limits": [1.0] * 6 + [-1.0]}, "velocity_limits[6]"),
        ({"velocity_scale": 0.0}, "velocity_scale"),
        ({"acceleration_scale": 1.5}, "acceleration_scale"),
        ({"trajectory_rate": 5000.0}, "trajectory_rate"),
        ({"velocity_limits": [1.0] * 6 + [float("nan")]}, "velocity_limits[6]"),
    ],
)
def test_bad_limits_are_invalid_requests_naming_the_field(
    executor: PlanExecutor, options: dict[str, Any], field: str
) -> None:
    request = ARM_PROBLEMS.request(ARM_PROBLEMS.problems()[0], trajectory=True, **options)
    with pytest.raises(Exception) as caught:
        executor.plan(json.dumps(request).encode())
    detail = error_detail(caught.value)
    assert detail.code in (ErrorCode.INVALID_REQUEST, ErrorCode.NON_FINITE), detail
    assert detail.field is not None and detail.field.startswith(field), detail


def test_spatial_plans_are_timed_by_default_and_planar_ones_are_not(
    executor: PlanExecutor,
) -> None:
    request = ARM_PROBLEMS.request(ARM_PROBLEMS.problems()[0])
    del request["trajectory"]  # the benchmark's requests leave it out; the default is on
    default = executor.plan(json.dumps(request).encode())
    assert default.trajectory is not None and default.trajectory.status == "optimal"
    assert plan(executor, trajectory=False).trajectory is None
    planar = {"robot": "point", "planner": "potential", "start": [-7.5, 1.5], "goal": [8.25, 0.0]}
    assert executor.plan(json.dumps(planar).encode()).trajectory is None
    timed = executor.plan(json.dumps({**planar, "trajectory": True}).encode())
    assert timed.trajectory is not None and timed.trajectory.points


def test_a_plan_without_trajectory_has_none_and_the_schema_names_the_fields(
    executor: PlanExecutor,
) -> None:
    assert plan(executor, trajectory=False).trajectory is None
    request = schemas()["request"]["properties"]
    for name in (
        "trajectory",
        "velocity_scale",
        "acceleration_scale",
        "velocity_limits",
        "acceleration_limits",
        "trajectory_rate",
    ):
        assert name in request, name
    assert "trajectory" in schemas()["response"]["properties"]


def test_a_path_that_cannot_be_timed_keeps_its_plan_and_says_why(executor: PlanExecutor) -> None:
    # ε = 50 throws the point robot far outside its joint limits (the classic world has none)
    request = {
        "robot": "point",
        "planner": "potential",
        "start": [-7.5, 1.5],
        "goal": [8.25, 0.0],
        "epsilon": 50.0,
        "nb_steps": 30,
        "trajectory": True,
    }
    reply = executor.plan(json.dumps(request).encode())
    assert reply.status == "collision" and reply.trajectory is None
    assert reply.trajectory_error is not None
    assert "outside its limits" in reply.trajectory_error and "joint_x" in reply.trajectory_error


def test_a_one_point_plan_is_a_still_trajectory(executor: PlanExecutor) -> None:
    reply = plan(executor, trajectory=True, nb_steps=1, fallback="none")
    assert reply.trajectory is not None and reply.trajectory.status == "still"
    assert reply.trajectory.duration == 0.0 and len(reply.trajectory.points) == 1
    np.testing.assert_array_equal(reply.trajectory.points[0].positions, reply.path[0])
