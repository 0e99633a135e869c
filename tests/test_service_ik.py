"""Inverse kinematics through the service over real zenoh: the ik key, plans with ik, the CLI.

A router and one worker run as processes on loopback ports chosen free at run time (multicast
scouting off, the fixtures of conftest.py), stopped by their PIDs when the module ends. Every
answer is checked by a fresh Pinocchio forward kinematics of the Panda, not by the service.
"""

from __future__ import annotations

import json
import re
import subprocess
from typing import Any, Final

import numpy as np
import pinocchio as pin
import pytest
from numpy.typing import NDArray
from zenoh_fixtures import RunningProcess, cli_command

import robots
from clients import PlanClient, PlanError
from service.protocol import MAX_IK_ATTEMPTS, ErrorCode, ErrorReply, IkResponse, schemas

FloatArray = NDArray[np.float64]

READY: Final = np.array([0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785])
"""The Panda's ready configuration: inside its limits and clear of itself."""
POSITION_TOLERANCE: Final = 1e-3
ORIENTATION_TOLERANCE: Final = 0.01
MARGIN: Final = 0.02
FAR_GOAL: Final = [2.0, 0.0, 2.0]
"""A tool position about 2 m beyond the Panda's reach."""
RUN_TIMEOUT_S: Final = 120.0


@pytest.fixture(scope="module")
def panda() -> robots.Robot:
    return robots.load("panda")


def fk(robot: robots.Robot, q: FloatArray | list[float]) -> pin.SE3:
    """The tool frame's pose at ``q`` by a fresh forward kinematics on new model data."""
    data = robot.model.createData()
    pin.framesForwardKinematics(robot.model, data, np.asarray(q, dtype=float))
    pose: pin.SE3 = data.oMf[robot.model.getFrameId(robot.tool_frame)]
    return pose


def angle_between(a: FloatArray, b: FloatArray) -> float:
    """The rotation angle from rotation matrix ``a`` to ``b`` [rad]."""
    return float(np.linalg.norm(pin.log3(a.T @ b)))


def goal_configuration(robot: robots.Robot, seed: int) -> FloatArray:
    """A configuration near the ready one, from ``seed``, inside the joint limits."""
    rng = np.random.default_rng(seed)
    q: FloatArray = READY + rng.uniform(-0.3, 0.3, READY.size)
    assert np.all(q >= robot.lower_limits) and np.all(q <= robot.upper_limits)
    return q


def pose_goal(robot: robots.Robot, q: FloatArray) -> dict[str, list[float]]:
    """The pose goal of the tool frame at ``q``: position and quaternion [qx, qy, qz, qw]."""
    pose = fk(robot, q)
    return {
        "position": pose.translation.tolist(),
        "orientation": pin.Quaternion(pose.rotation).coeffs().tolist(),
    }


def ik_request(goal: Any, **extra: Any) -> dict[str, Any]:
    """A Panda IK request with explicit tolerances and margin."""
    return {
        "robot": "panda",
        "goal": goal,
        "goal_tolerance": POSITION_TOLERANCE,
        "orientation_tolerance": ORIENTATION_TOLERANCE,
        "margin": MARGIN,
        **extra,
    }


def assert_at_pose(robot: robots.Robot, q: list[float], target: pin.SE3) -> None:
    """``q`` is inside the limits and puts the tool at ``target`` within the tolerances."""
    values = np.asarray(q, dtype=float)
    assert values.shape == (robot.nq,)
    assert np.all(values >= robot.lower_limits) and np.all(values <= robot.upper_limits)
    pose = fk(robot, values)
    assert np.linalg.norm(pose.translation - target.translation) <= POSITION_TOLERANCE
    assert angle_between(target.rotation, pose.rotation) <= ORIENTATION_TOLERANCE


def run(command: list[str], stdin: str) -> subprocess.CompletedProcess[str]:
    """Run ``command`` to its end with ``stdin``; its exit code and output."""
    return subprocess.run(
        command, input=stdin, capture_output=True, text=True, timeout=RUN_TIMEOUT_S, check=False
    )


# The ik key through PlanClient.ik.


def test_pose_goal_is_solved_and_verified_by_fresh_kinematics(
    client: PlanClient, panda: robots.Robot
) -> None:
    q_goal = goal_configuration(panda, 3)
    target = fk(panda, q_goal)
    reply = client.ik(ik_request(pose_goal(panda, q_goal), seed=5))
    assert (reply.status, reply.found, reply.robot) == ("solved", True, "panda")
    assert reply.configuration is not None and reply.tool_position is not None
    assert_at_pose(panda, reply.configuration, target)
    pose = fk(panda, reply.configuration)
    np.testing.assert_allclose(reply.tool_position, pose.translation, rtol=0.0, atol=1e-9)
    assert reply.margin == MARGIN
    assert reply.min_clearance is not None and reply.min_clearance >= MARGIN
    assert reply.position_error is not None and reply.position_error <= POSITION_TOLERANCE
    assert reply.attempts and reply.attempts[-1].status == "verified"


def test_the_same_request_gives_the_same_configuration(
    client: PlanClient, panda: robots.Robot
) -> None:
    request = ik_request(pose_goal(panda, goal_configuration(panda, 11)), seed=2, attempts=8)
    first, second = client.ik(request), client.ik(request)
    assert first.found and first.configuration is not None
    assert second.configuration == first.configuration
    assert [a.status for a in second.attempts] == [a.status for a in first.attempts]


def test_initial_guess_is_the_first_seed(client: PlanClient, panda: robots.Robot) -> None:
    """An initial guess at the goal configuration is answered by attempt 1."""
    q_goal = goal_configuration(panda, 4)
    reply = client.ik(ik_request(pose_goal(panda, q_goal), initial=q_goal.tolist()))
    assert reply.found and reply.configuration is not None
    assert reply.attempts[0].status == "verified" and len(reply.attempts) == 1
    assert_at_pose(panda, reply.configuration, fk(panda, q_goal))


def test_goal_out_of_reach_is_not_reached_with_the_least_error(client: PlanClient) -> None:
    reply = client.ik(ik_request(FAR_GOAL, attempts=2, time_limit=30.0))
    assert (reply.status, reply.found) == ("not_reached", False)
    assert reply.configuration is None and reply.tool_position is None
    assert reply.attempts == []  # beyond the sum of the arm's links: no seed is tried
    assert reply.position_error is not None and reply.position_error > 1.0
    assert "beyond the reach of panda_hand_tcp" in reply.reason
    assert f"{reply.position_error * 1e3:.3g} mm" in reply.reason


BAD_REQUESTS: Final[dict[str, tuple[dict[str, Any], ErrorCode, str]]] = {
    "attempts-0": ({"attempts": 0}, ErrorCode.INVALID_REQUEST, "attempts"),
    "attempts-above-cap": (
        {"attempts": MAX_IK_ATTEMPTS + 1},
        ErrorCode.INVALID_REQUEST,
        "attempts",
    ),
    "time-limit-100": ({"time_limit": 100}, ErrorCode.TOO_LARGE, "time_limit"),
    "unknown-robot": ({"robot": "no_such_robot"}, ErrorCode.UNKNOWN_ROBOT, "robot"),
    "orientation-and-rpy": (
        {"goal": {"position": [0.4, 0.0, 0.4], "orientation": [0, 0, 0, 1], "rpy": [0, 0, 0]}},
        ErrorCode.INVALID_REQUEST,
        "goal.orientation",
    ),
    "initial-out-of-limits": (
        {"initial": [0.0] * 7},
        ErrorCode.OUT_OF_LIMITS,
        "initial",
    ),
}


@pytest.mark.parametrize("case", sorted(BAD_REQUESTS))
def test_bad_request_is_a_structured_error_and_the_worker_keeps_serving(
    client: PlanClient, case: str
) -> None:
    changes, code, field = BAD_REQUESTS[case]
    with pytest.raises(PlanError) as raised:
        client.ik({**ik_request([0.4, 0.0, 0.4]), **changes})
    assert (raised.value.code, raised.value.field) == (code, field)
    assert raised.value.worker is not None
    # A configuration goal at the ready configuration: answered at once.
    reply = client.ik(ik_request({"configuration": READY.tolist()}))
    assert reply.found and reply.configuration is not None
    np.testing.assert_allclose(reply.configuration, READY, rtol=0.0, atol=1e-3)


# The schema key.


def test_schema_key_describes_ik_request_and_response(client: PlanClient) -> None:
    schema = client.schema()
    assert schema["ik_request"] == schemas()["ik_request"]
    assert schema["ik_response"] == schemas()["ik_response"]
    request = schema["ik_request"]["properties"]
    assert request["attempts"]["maximum"] == MAX_IK_ATTEMPTS
    assert request["time_limit"]["maximum"] == schema["caps"]["max_time_limit_s"]
    assert {"goal", "robot"} <= set(schema["ik_request"]["required"])
    response = schema["ik_response"]["properties"]
    assert {"status", "configuration", "tool_position", "min_clearance"} <= set(response)


# "ik": true on a plan request.


def test_plan_with_ik_goes_to_the_solved_configuration(
    client: PlanClient, panda: robots.Robot
) -> None:
    q_goal = goal_configuration(panda, 3)
    target = fk(panda, q_goal)
    joint_tolerance = 1e-3
    reply = client.plan(
        {
            **ik_request(pose_goal(panda, q_goal)),
            "planner": "clfcbf",
            "start": READY.tolist(),
            "joint_tolerance": joint_tolerance,
            "ik": True,
        }
    )
    assert reply.ik_configuration is not None
    assert_at_pose(panda, reply.ik_configuration, target)
    assert (reply.status, reply.succeeded, reply.goal_reached) == ("converged", True, True)
    assert reply.goal_kind == "configuration"
    path = reply.array("path")
    np.testing.assert_array_equal(path[0], READY)
    assert np.max(np.abs(path[-1] - np.asarray(reply.ik_configuration))) <= joint_tolerance
    # The end of the path is at the pose goal too (the joint tolerance moves the tool < 1 mm).
    end = fk(panda, path[-1])
    assert np.linalg.norm(end.translation - target.translation) <= 2 * POSITION_TOLERANCE
    assert angle_between(target.rotation, end.rotation) <= 2 * ORIENTATION_TOLERANCE


def test_plan_with_ik_to_a_goal_out_of_reach_is_unreachable(client: PlanClient) -> None:
    reply = client.plan(
        {
            **ik_request({"position": FAR_GOAL}),
            "planner": "clfcbf",
            "start": READY.tolist(),
            "ik": True,
        }
    )
    assert (reply.status, reply.succeeded, reply.goal_reached) == ("unreachable", False, False)
    assert reply.steps == 0 and reply.ik_configuration is None
    np.testing.assert_array_equal(reply.array("path"), READY.reshape(1, -1))
    assert "inverse kinematics" in reply.reason


# armplan ik, as its own process.


def test_cli_ik_prints_the_solution(
    router: RunningProcess, client: PlanClient, panda: robots.Robot
) -> None:
    request = ik_request(pose_goal(panda, goal_configuration(panda, 3)), seed=5)
    command = cli_command("ik", "--connect", router.listening, "--request", "-")
    done = run(command, json.dumps(request))
    assert done.returncode == 0, done.stderr
    assert done.stdout.startswith("solved: panda, worker ")
    found = re.search(r"^  configuration \[([^\]]*)\]$", done.stdout, re.MULTILINE)
    assert found is not None, done.stdout
    printed = [float(v) for v in found.group(1).split(",")]
    expected = client.ik(request).configuration
    assert expected is not None
    np.testing.assert_allclose(printed, expected, rtol=1e-5, atol=1e-6)


def test_cli_ik_json_is_an_ik_response(router: RunningProcess, panda: robots.Robot) -> None:
    q_goal = goal_configuration(panda, 11)
    request = ik_request(pose_goal(panda, q_goal), seed=2)
    done = run(
        cli_command("ik", "--connect", router.listening, "--request", "-", "--json"),
        json.dumps(request),
    )
    assert done.returncode == 0, done.stderr
    reply = IkResponse.model_validate_json(done.stdout)
    assert reply.found and reply.configuration is not None
    assert_at_pose(panda, reply.configuration, fk(panda, q_goal))


@pytest.mark.parametrize("as_json", [False, True])
def test_cli_ik_error_reply_exits_1(router: RunningProcess, as_json: bool) -> None:
    args = ("--json",) if as_json else ()
    done = run(
        cli_command("ik", "--connect", router.listening, "--request", "-", *args),
        json.dumps(ik_request([0.4, 0.0, 0.4], attempts=0)),
    )
    assert done.returncode == 1, done.stderr
    if as_json:
        error = ErrorReply.model_validate_json(done.stdout).error
        assert (error.code, error.field) == (ErrorCode.INVALID_REQUEST, "attempts")
    else:
        assert done.stdout.startswith("error invalid_request (field attempts): ")
