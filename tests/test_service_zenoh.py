"""The planning service over real zenoh on loopback: a router, services and clients as processes.

Every process is started on ports chosen free at run time, with multicast scouting off, and is
stopped by its PID when its fixture ends.
"""

from __future__ import annotations

import itertools
import json
import os
import signal
import subprocess
import threading
import time
from collections.abc import Iterator
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import zenoh
from zenoh_fixtures import (
    BlockingExecutor,
    RunningProcess,
    plan_command,
    running,
    serve_command,
)

import planners
import robots
from clients import PlanClient, PlanError
from clients.discovery import InFlight
from service.keys import Endpoint, Keys
from service.planning import PlanExecutor
from service.ports import free_port, tcp_endpoint
from service.protocol import (
    MAX_NB_STEPS,
    MAX_OBSTACLES,
    MAX_REQUEST_BYTES,
    ErrorCode,
    ErrorReply,
    PlanRequest,
    PlanResponse,
)
from service.session import SessionSettings
from service.worker import Worker, new_worker_id

WORLD = planners.load_world("sphereworld")
POINT_START = WORLD.starts[0, :2].tolist()
ARM_STARTS = WORLD.theta_starts.tolist()
G1, G2 = WORLD.goals[0, :2].tolist(), WORLD.goals[1, :2].tolist()


def request(
    robot: str,
    planner: str,
    start: list[float],
    goal: list[float],
    alpha: float,
    epsilon: float,
    nb_steps: int,
    tolerance: float = 1e-3,
) -> dict[str, Any]:
    return {
        "robot": robot,
        "planner": planner,
        "start": start,
        "goal": goal,
        "world": "sphereworld",
        "potential": {"shape": "quadratic", "repulsive_weight": alpha},
        "epsilon": epsilon,
        "nb_steps": nb_steps,
        "tolerance": tolerance,
    }


PLAN_CASES = {
    "point-potential": request("point", "potential", POINT_START, G2, 0.1, 0.01, 1000),
    "point-clfcbf": request("point", "clfcbf", POINT_START, G1, 1.0, 0.5, 20),
    "two_link-potential": request("two_link", "potential", ARM_STARTS[0], G2, 0.005, 5e-4, 5000),
    "two_link-clfcbf": request("two_link", "clfcbf", ARM_STARTS[1], G2, 1.0, 0.5, 20),
}
VALID = PLAN_CASES["point-clfcbf"]
SLOW = {
    **request("two_link", "clfcbf", ARM_STARTS[1], G2, 1.0, 0.05, 20000, tolerance=0.0),
    "velocity_bound": 1e3,
}
"""About a fifth of a second of planning: it always uses its 20,000 points (tolerance 0, the
cap), ~9 µs each in the compiled loop, so that a kill finds requests in flight."""


def plan_in_process(req: dict[str, Any]) -> planners.PlanResult:
    """The plan of ``req`` computed with the core, without the service."""
    pot = req["potential"]
    problem = planners.Problem.create(
        robots.load(req["robot"]),
        WORLD,
        req["start"],
        req["goal"],
        planners.PotentialParams(planners.Shape(pot["shape"]), pot["repulsive_weight"]),
    )
    descent = planners.DescentParams(req["epsilon"], req["nb_steps"], req["tolerance"])
    if req["planner"] == "clfcbf":
        params = planners.ClfCbfParams(velocity_bound=req.get("velocity_bound"))
        return planners.ClfCbfPlanner(descent, params).plan(problem)
    return planners.GradientPlanner(descent).plan(problem)


def assert_same_plan(reply: PlanResponse, result: planners.PlanResult) -> None:
    assert (reply.status, reply.reason, reply.steps) == (result.status, result.reason, result.steps)
    np.testing.assert_array_equal(reply.array("path"), result.path)
    np.testing.assert_array_equal(reply.array("tool_path"), result.tool_path)
    np.testing.assert_array_equal(reply.array("potential"), result.potential)
    np.testing.assert_array_equal(reply.array("clearance"), result.clearance)
    assert reply.min_clearance == result.min_clearance
    assert reply.final_distance == result.final_distance
    assert (reply.goal_reached, reply.failed_step) == (result.goal_reached, result.failed_step)
    if result.slack is None:
        assert reply.slack is None
    else:
        np.testing.assert_array_equal(np.array(reply.slack, dtype=float), result.slack)


@pytest.fixture(scope="module")
def expected() -> dict[str, planners.PlanResult]:
    return {name: plan_in_process(req) for name, req in PLAN_CASES.items()}


@pytest.mark.parametrize("case", sorted(PLAN_CASES))
def test_plan_over_zenoh_equals_the_plan_in_process(
    client: PlanClient, expected: dict[str, planners.PlanResult], case: str
) -> None:
    reply = client.plan(PLAN_CASES[case])
    assert_same_plan(reply, expected[case])
    assert (reply.robot, reply.planner) == (PLAN_CASES[case]["robot"], PLAN_CASES[case]["planner"])
    assert reply.worker in client.workers()


def test_typed_request_gives_the_same_plan(
    client: PlanClient, expected: dict[str, planners.PlanResult]
) -> None:
    model = PlanRequest.model_validate({**PLAN_CASES["two_link-potential"], "id": "typed"})
    reply = client.plan(model)
    assert reply.id == "typed"
    assert_same_plan(reply, expected["two_link-potential"])


def test_plan_command_prints_the_reply_json(
    router: RunningProcess, expected: dict[str, planners.PlanResult], tmp_path: Path
) -> None:
    file = tmp_path / "request.json"
    file.write_text(json.dumps(PLAN_CASES["two_link-clfcbf"]))
    done = subprocess.run(
        plan_command("--connect", router.listening, "--request", str(file), "--json"),
        capture_output=True,
        text=True,
        timeout=120,
        check=False,
    )
    assert done.returncode == 0, done.stderr
    assert_same_plan(PlanResponse.model_validate_json(done.stdout), expected["two_link-clfcbf"])


def test_plan_command_exits_non_zero_on_an_error_reply(router: RunningProcess) -> None:
    done = subprocess.run(
        plan_command("--connect", router.listening, "--request", "-"),
        input=json.dumps({**VALID, "robot": "r2d2"}),
        capture_output=True,
        text=True,
        timeout=120,
        check=False,
    )
    assert done.returncode == 1, done.stderr
    assert done.stdout.startswith("error unknown_robot (field robot): unknown robot 'r2d2'")


def test_plan_command_summary(router: RunningProcess) -> None:
    done = subprocess.run(
        plan_command("--connect", router.listening, "--request", "-"),
        input=json.dumps(PLAN_CASES["point-potential"]),
        capture_output=True,
        text=True,
        timeout=120,
        check=False,
    )
    assert done.returncode == 0, done.stderr
    first = done.stdout.splitlines()[0]
    assert first.startswith("converged: point / potential, worker ")


def payload(**changes: Any) -> bytes:
    return json.dumps({**VALID, **changes}).encode()


NON_FINITE = '{"robot": "point", "planner": "clfcbf", "start": [-7.5, 1.5], "goal": '

ERROR_REQUESTS: dict[str, tuple[bytes, ErrorCode, str | None]] = {
    "malformed_json": (b'{"robot": "point", "planner"', ErrorCode.MALFORMED_JSON, None),
    "invalid_request": (payload(planner="rrt"), ErrorCode.INVALID_REQUEST, "planner"),
    "invalid_request-unknown-field": (payload(alpha=2.0), ErrorCode.INVALID_REQUEST, "alpha"),
    "unknown_robot": (payload(robot="r2d2"), ErrorCode.UNKNOWN_ROBOT, "robot"),
    "unknown_world": (payload(world="mars"), ErrorCode.UNKNOWN_WORLD, "world"),
    "wrong_dimension": (payload(start=[1.0, 2.0, 3.0]), ErrorCode.WRONG_DIMENSION, "start"),
    "non_finite-nan": ((NON_FINITE + "[NaN, 0]}").encode(), ErrorCode.NON_FINITE, "goal[0]"),
    "non_finite-inf": ((NON_FINITE + "[0, Infinity]}").encode(), ErrorCode.NON_FINITE, "goal[1]"),
    "non_finite-1e400": ((NON_FINITE + "[1e400, 0]}").encode(), ErrorCode.NON_FINITE, "goal[0]"),
    "out_of_limits": (payload(start=[-12.5, 0.0]), ErrorCode.OUT_OF_LIMITS, "start"),
    "start_in_collision": (payload(start=[0.0, -5.0]), ErrorCode.START_IN_COLLISION, "start"),
    "too_large-payload": (
        payload(id="x" * MAX_REQUEST_BYTES),
        ErrorCode.TOO_LARGE,
        None,
    ),
    "too_large-nb_steps": (payload(nb_steps=MAX_NB_STEPS + 1), ErrorCode.TOO_LARGE, "nb_steps"),
    "too_large-obstacles": (
        payload(
            world={
                "spheres": [{"center": [0, 9], "radius": 0.1, "influence": 0.5}]
                * (MAX_OBSTACLES + 1)
            }
        ),
        ErrorCode.TOO_LARGE,
        "world",
    ),
}


@pytest.mark.parametrize("case", sorted(ERROR_REQUESTS))
def test_bad_request_gets_its_error_code_and_the_next_is_answered(
    client: PlanClient, expected: dict[str, planners.PlanResult], case: str
) -> None:
    body, code, field = ERROR_REQUESTS[case]
    with pytest.raises(PlanError) as caught:
        client.plan(body)
    assert (caught.value.code, caught.value.field) == (code, field), str(caught.value)
    assert caught.value.worker in client.workers()
    assert_same_plan(client.plan(VALID), expected["point-clfcbf"])


def test_unknown_robot_error_lists_the_known_ones(client: PlanClient) -> None:
    with pytest.raises(PlanError) as caught:
        client.plan(payload(robot="r2d2"))
    assert caught.value.allowed == robots.names()
    assert "point" in str(caught.value) and "two_link" in str(caught.value)


def test_internal_error_is_a_reply_and_the_worker_keeps_serving(
    router: RunningProcess,
    monkeypatch: pytest.MonkeyPatch,
    expected: dict[str, planners.PlanResult],
) -> None:
    calls = itertools.count()
    plan = planners.ClfCbfPlanner.plan
    armed = threading.Event()  # set once the worker has started (and warmed up)

    def fail_once(
        self: planners.ClfCbfPlanner,
        problem: planners.Problem,
        cancel: planners.CancelFlag | None = None,
    ) -> Any:
        if armed.is_set() and next(calls) == 0:
            raise RuntimeError("solver crashed")
        return plan(self, problem, cancel)

    monkeypatch.setattr(planners.ClfCbfPlanner, "plan", fail_once)
    settings = SessionSettings.for_client(connect=(router.listening,))
    keys = Keys("armplan_internal_test")
    with (
        Worker(settings, keys, PlanExecutor(new_worker_id())) as worker,
        PlanClient(router.listening, prefix=keys.prefix) as plan_client,
    ):
        armed.set()
        assert plan_client.workers(1, timeout=30.0) == [worker.worker_id]
        with pytest.raises(PlanError) as caught:
            plan_client.plan(VALID)
        assert caught.value.code is ErrorCode.INTERNAL
        assert "RuntimeError: solver crashed" in str(caught.value)
        assert_same_plan(plan_client.plan(VALID), expected["point-clfcbf"])
        health = plan_client.health()
    assert [(h.worker, h.answered, h.rejected) for h in health] == [(worker.worker_id, 1, 1)]


ECHO_PAYLOADS = {
    "plan request": json.dumps(VALID).encode(),
    "binary": bytes(range(256)) * 3,
    "one byte": b"\x00",
    "at the cap": b"x" * MAX_REQUEST_BYTES,
}


def test_echo_returns_exactly_the_bytes_sent(router: RunningProcess, client: PlanClient) -> None:
    keys = Keys()
    (worker,) = client.workers()
    counts = [(h.answered, h.rejected) for h in client.health()]
    session = zenoh.open(SessionSettings.for_client(connect=(router.listening,)).config())
    try:
        for key in (keys.shared(Endpoint.ECHO), keys.worker(worker, Endpoint.ECHO)):
            for name, payload in ECHO_PAYLOADS.items():
                text_encoding = zenoh.Encoding("text/plain")
                replies = list(session.get(key, payload=payload, encoding=text_encoding))
                assert [r.ok is not None for r in replies] == [True], (key, name)
                sample = replies[0].ok
                assert sample is not None
                assert sample.payload.to_bytes() == payload, (key, name)
                assert (str(sample.key_expr), str(sample.encoding)) == (key, "text/plain")
            (empty,) = session.get(key)
            assert empty.ok is not None and empty.ok.payload.to_bytes() == b""
            (above,) = session.get(key, payload=b"x" * (MAX_REQUEST_BYTES + 1))
            assert above.err is not None
            error = ErrorReply.model_validate_json(above.err.payload.to_bytes())
            assert (error.error.code, error.worker) == (ErrorCode.TOO_LARGE, worker)
    finally:
        session.close()  # type: ignore[no-untyped-call]
    assert [(h.answered, h.rejected) for h in client.health()] == counts


def test_robots_schema_and_health_keys(client: PlanClient) -> None:
    listed = {r.name: r for r in client.robots().robots}
    assert {"point", "two_link"} <= set(listed)
    arm = robots.load("two_link")
    assert [j.name for j in listed["two_link"].joints] == arm.joint_names
    assert [j.upper for j in listed["two_link"].joints] == arm.upper_limits.tolist()
    assert listed["two_link"].tool_frame == arm.tool_frame
    schema = client.schema()
    assert schema["request"] == PlanRequest.model_json_schema()
    assert schema["response"] == PlanResponse.model_json_schema()
    assert schema["caps"]["max_nb_steps"] == MAX_NB_STEPS
    health = client.health()
    assert [h.worker for h in health] == client.workers()
    assert all(h.status == "ok" for h in health)


@pytest.fixture(scope="module")
def pair(logs: Path) -> Iterator[RunningProcess]:
    """Two workers behind the embedded peer (no router)."""
    port = free_port()
    args = ("--listen", tcp_endpoint(port), "--workers", "2")
    with running(serve_command(*args), logs / "pair.log", port) as proc:
        yield proc


def two_workers(plan_client: PlanClient, service: RunningProcess) -> list[str]:
    found = plan_client.workers(2, timeout=60.0)
    if len(found) != 2:
        raise RuntimeError(f"expected two workers, got {found}:\n{service.log_text()}")
    return found


def test_concurrent_clients_are_answered_by_both_workers(
    pair: RunningProcess, expected: dict[str, planners.PlanResult]
) -> None:
    with PlanClient(pair.listening) as probe:
        workers = two_workers(probe, pair)

    def run_client(_: int) -> list[PlanResponse]:
        with PlanClient(pair.listening) as plan_client:
            two_workers(plan_client, pair)
            return [plan_client.plan(PLAN_CASES["point-potential"]) for _ in range(4)]

    with ThreadPoolExecutor(4) as pool:
        replies = [r for batch in pool.map(run_client, range(4)) for r in batch]
    assert len(replies) == 16
    for reply in replies:
        assert_same_plan(reply, expected["point-potential"])
    assert {r.worker for r in replies} == set(workers)


MAX_REQUESTS_PER_CLIENT = 40
"""Bound on the requests one client of the failover test sends."""


@dataclass
class _Outcome:
    worker: str
    sent_after_kill: bool
    reply: PlanResponse


@pytest.mark.parametrize("signum", [signal.SIGKILL, signal.SIGTERM], ids=["SIGKILL", "SIGTERM"])
def test_a_worker_dying_mid_run_loses_no_request(pair: RunningProcess, signum: int) -> None:
    reference = plan_in_process(SLOW)
    killed = threading.Event()
    outcomes: list[_Outcome] = []
    retries: list[int] = []
    lock = threading.Lock()

    def run_client() -> None:
        # Requests until two have been sent after the kill (bounded by MAX_REQUESTS_PER_CLIENT).
        with PlanClient(pair.listening) as plan_client:
            two_workers(plan_client, pair)
            after_kill = 0
            for _ in range(MAX_REQUESTS_PER_CLIENT):
                after = killed.is_set()
                reply = plan_client.plan(SLOW)
                with lock:
                    outcomes.append(_Outcome(reply.worker, after, reply))
                after_kill += after
                if after_kill == 2:
                    break
            with lock:
                retries.append(plan_client.retries)

    with PlanClient(pair.listening) as probe:
        victim = two_workers(probe, pair)[0]
        with ThreadPoolExecutor(4) as pool:
            futures = [pool.submit(run_client) for _ in range(4)]
            for _ in range(600):
                state = {h.worker: h for h in probe.health()}.get(victim)
                if state is not None and state.pending >= 2:
                    break
                time.sleep(0.05)
            assert state is not None and state.pending >= 2, "the worker never got busy"
            assert state.pid in pair.children(), "health reports a pid that is not a worker"
            os.kill(state.pid, signum)
            killed.set()
            for future in futures:
                future.result(timeout=180)
        replacement = two_workers(probe, pair)

    seen = [(o.worker, o.sent_after_kill) for o in outcomes]
    assert sum(o.sent_after_kill for o in outcomes) == 4 * 2, seen  # every client, twice
    for outcome in outcomes:
        assert_same_plan(outcome.reply, reference)
    if signum == signal.SIGKILL:
        # The plan in flight died with the worker: its client asked the other one. A SIGTERM'd
        # worker answers the plan it is making and its queue "unavailable" (asked again), but
        # whether anything is still queued when it stops depends on timing: not asserted.
        assert sum(retries) >= 1, (retries, seen)
    assert all(o.worker != victim for o in outcomes if o.sent_after_kill), (victim, seen)
    assert victim not in replacement, (victim, replacement)


def test_a_worker_gone_between_its_reservation_and_the_query_is_retried_elsewhere(
    router: RunningProcess,
    expected: dict[str, planners.PlanResult],
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    settings = SessionSettings.for_client(connect=(router.listening,))
    keys = Keys("armplan_vanish_test")
    workers = {
        w.worker_id: w
        for w in (
            Worker(settings, keys, PlanExecutor(new_worker_id())),
            Worker(settings, keys, PlanExecutor(new_worker_id())),
        )
    }
    vanished: list[str] = []
    try:
        for worker in workers.values():
            worker.start()
        with PlanClient(router.listening, prefix=keys.prefix, timeout=10.0) as plan_client:
            assert len(plan_client.workers(2, timeout=30.0)) == 2
            registry = plan_client.registry
            reserve = registry.reserve

            def reserve_then_lose(tried: set[str]) -> InFlight | None:
                # The first reserved worker stops before the client sends its query.
                flight = reserve(tried)
                if flight is not None and not vanished and flight.worker is not None:
                    vanished.append(flight.worker)
                    workers[flight.worker].stop()
                    for _ in range(300):
                        if flight.token.is_cancelled:
                            break
                        time.sleep(0.01)
                    assert flight.token.is_cancelled, "the stopped worker's token is still live"
                return flight

            monkeypatch.setattr(registry, "reserve", reserve_then_lose)
            reply = plan_client.plan(VALID)
            retries = plan_client.retries
    finally:
        for worker in workers.values():
            worker.stop()
    assert len(vanished) == 1 and reply.worker not in vanished, (vanished, reply.worker)
    assert reply.worker in workers
    assert retries == 1
    assert_same_plan(reply, expected["point-clfcbf"])


def test_a_request_to_a_stuck_worker_times_out_and_goes_to_another(
    router: RunningProcess, expected: dict[str, planners.PlanResult]
) -> None:
    settings = SessionSettings.for_client(connect=(router.listening,))
    keys = Keys("armplan_timeout_test")
    release = threading.Event()
    stuck = Worker(settings, keys, BlockingExecutor(new_worker_id(), release))
    healthy = Worker(settings, keys, PlanExecutor(new_worker_id()))
    try:
        stuck.start()
        healthy.start()
        with PlanClient(router.listening, prefix=keys.prefix, timeout=2.0) as plan_client:
            assert len(plan_client.workers(2, timeout=30.0)) == 2
            replies = [plan_client.plan(VALID) for _ in range(2)]
            retries = plan_client.retries
    finally:
        release.set()
        stuck.stop()
        healthy.stop()
    assert [r.worker for r in replies] == [healthy.worker_id] * 2
    assert retries >= 1
    for reply in replies:
        assert_same_plan(reply, expected["point-clfcbf"])


@pytest.mark.parametrize("signum", [signal.SIGINT, signal.SIGTERM], ids=["SIGINT", "SIGTERM"])
def test_a_signal_stops_the_service_and_its_workers(logs: Path, signum: int) -> None:
    port = free_port()
    args = ("--listen", tcp_endpoint(port), "--workers", "1")
    with running(serve_command(*args), logs / f"signal-{signum}.log", port) as proc:
        with PlanClient(tcp_endpoint(port)) as probe:
            assert probe.workers(1, timeout=60.0)
            worker_pids = [h.pid for h in probe.health()]
        assert worker_pids and set(worker_pids) <= set(proc.children())
        proc.signal(signum)
        assert proc.wait() == 0, proc.log_text()
        assert not any(Path(f"/proc/{pid}").exists() for pid in worker_pids)
        assert "armplan service stopped" in proc.log_text()
