"""Cancelling plans: the loops' cancel flag, and a client that gives up frees its worker."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from long_plans import long_plan
from zenoh_fixtures import RunningProcess, plan_command, running, serve_command

import planners
import robots
from clients import PlanClient, ServiceUnavailableError
from planners import CancelFlag, DescentParams, Status
from planners.compiled import CompiledLoop
from planners.descent import descend
from planners.gradient import GradientController
from planners.params import ClfCbfParams
from planners.sweep import SweepGrid, sweep
from service.cancel import (
    CancelFlags,
    RequestTag,
    new_client_id,
    new_request_id,
    parse_attachment,
    parse_request_id,
    request_attachment,
)
from service.planning import PlanExecutor, parse_request
from service.ports import free_port, tcp_endpoint

LONG: dict[str, Any] = long_plan(20000, fallback="none", trajectory=False)
"""A Panda whole-body CLF-CBF plan among 64 boxes toward a goal beyond its reach, which never
meets its tolerance and takes all its 20,000 steps (a few seconds; each test that needs its
time measures it in the same run)."""
SHORT: dict[str, Any] = {
    "robot": "point",
    "planner": "potential",
    "start": [-7.5, 1.5],
    "goal": [8.25, 0.0],
}
TWO_LINK: dict[str, Any] = {**SHORT, "robot": "two_link", "start": [2.35, 1.27]}
GIVE_UP_SHARE = 0.2
"""When a client gives up on :data:`LONG` (stops waiting, closes, is interrupted or killed),
as a share of the time the same plan takes uncancelled, measured in the same run."""
ANSWERED_SHARE = 0.7
"""The short plan a next client asks for once :data:`LONG` is given up is answered before
this share of :data:`LONG`'s uncancelled time has passed since :data:`LONG` was asked for:
uncancelled, it would hold the one worker for all of that time."""
KILLED_CLIENT = """
import json, sys
from clients import PlanClient
with PlanClient(**json.loads(sys.argv[1]), attempts=1, discovery_timeout=30.0) as client:
    client.workers(1, timeout=30.0)
    print(client.client_id, flush=True)
    client.plan(json.loads(sys.argv[2]), timeout=60.0)
"""
"""A client process, ``PlanClient(**json.loads(argv[1]))``, that asks for the plan
``json.loads(argv[2])`` and prints its client id first (the test kills it while it waits)."""


@dataclass(frozen=True)
class KilledClient:
    """A client process killed while its :data:`LONG` plan was planning.

    Attributes:
        client_id: Its client id.
        asked: When it asked for the plan (``time.monotonic``) [s].
    """

    client_id: str
    asked: float


def uncancelled_time(client: PlanClient) -> float:
    """The wall time [s] of :data:`LONG` through ``client``, planned to its last step.

    The baseline of the cancel tests: a worker that kept planning a given-up :data:`LONG`
    would be busy for this long.
    """
    began = time.monotonic()
    reply = client.plan(LONG, timeout=120.0)
    took = time.monotonic() - began
    assert reply.status is Status.MAX_STEPS and reply.steps == LONG["nb_steps"] - 1, reply.reason
    return took


@contextmanager
def killed_client(client: dict[str, Any], log: Path, after: float) -> Iterator[KilledClient]:
    """Run :data:`KILLED_CLIENT` asking for :data:`LONG`; SIGKILL it ``after`` [s] later.

    Args:
        client: The keyword arguments of its ``PlanClient`` (JSON values).
        log: Where its standard error goes.
        after: How long after it asked it is killed [s].

    Yields:
        It, once it is killed.
    """
    command = [sys.executable, "-c", KILLED_CLIENT, json.dumps(client), json.dumps(LONG)]
    with log.open("wb") as err:
        process = subprocess.Popen(
            command, stdin=subprocess.DEVNULL, stdout=subprocess.PIPE, stderr=err
        )
    try:
        assert process.stdout is not None
        client_id = process.stdout.readline().decode().strip()
        asked = time.monotonic()  # it asks for the plan once it printed its id
        assert client_id, log.read_text()
        time.sleep(after)  # the long plan is planning
        assert process.poll() is None, log.read_text()
        os.kill(process.pid, signal.SIGKILL)  # no cancel message, no close
        process.wait(10.0)
        yield KilledClient(client_id, asked)
    finally:
        if process.poll() is None:
            process.kill()
            process.wait(10.0)
        if process.stdout is not None:
            process.stdout.close()


# --- the loops -------------------------------------------------------------------------------


def _long_problem(executor: PlanExecutor) -> tuple[planners.Problem, DescentParams]:
    request = parse_request(json.dumps(LONG).encode())
    problem = executor.problem(request)
    return problem, request.descent_params(planners.ClfCbfPlanner.default_descent(problem.robot))


@pytest.fixture(scope="module")
def executor() -> PlanExecutor:
    return PlanExecutor("test")


def test_a_set_flag_stops_the_compiled_loop_at_its_first_step(executor: PlanExecutor) -> None:
    problem, descent = _long_problem(executor)
    assert CompiledLoop.applies(problem)
    flag = CancelFlag()
    flag.set("the test cancelled it")
    result = planners.ClfCbfPlanner(descent, ClfCbfParams()).plan(problem, flag)
    assert result.status is Status.CANCELLED
    assert result.steps == 0
    assert result.failed_step == 0
    assert "the test cancelled it" in result.reason
    np.testing.assert_array_equal(result.path[0], problem.start)


def test_a_flag_set_during_a_compiled_plan_stops_it(executor: PlanExecutor) -> None:
    problem, descent = _long_problem(executor)
    flag = CancelFlag()
    set_at: list[float] = []

    def cancel() -> None:
        set_at.append(time.perf_counter())
        flag.set("set by another thread")

    timer = threading.Timer(0.5, cancel)
    began = time.perf_counter()
    timer.start()
    result = planners.ClfCbfPlanner(descent, ClfCbfParams()).plan(problem, flag)
    returned = time.perf_counter()
    timer.join()
    assert result.status is Status.CANCELLED
    assert 0 < result.steps < descent.nb_steps - 1
    assert result.failed_step == result.steps
    assert len(result.path) == result.steps + 1
    # It ends soon after the flag: in less time than it had planned before the flag was set.
    assert set_at and returned - set_at[0] < set_at[0] - began, (began, set_at, returned)
    assert "set by another thread" in result.reason


def test_no_flag_or_an_unset_flag_plans_as_before(executor: PlanExecutor) -> None:
    problem = executor.problem(parse_request(json.dumps(TWO_LINK).encode()))
    planner = planners.GradientPlanner(DescentParams(epsilon=0.0005, nb_steps=5000))
    plain, flagged = planner.plan(problem), planner.plan(problem, CancelFlag())
    assert plain.status is flagged.status is not Status.CANCELLED
    assert plain.reason == flagged.reason
    np.testing.assert_array_equal(plain.path, flagged.path)


class _PythonLoopCancelling(GradientController):
    """The gradient controller without its compiled loop, setting the flag at step ``at``."""

    def __init__(self, flag: CancelFlag, at: int) -> None:
        super().__init__()
        self.flag, self.at, self.step = flag, at, 0

    def compiled_loop(self, problem: planners.Problem, params: DescentParams) -> None:
        return None

    def compute_control(self, state: Any) -> Any:
        if self.step == self.at:
            self.flag.set("set during step 5")
        self.step += 1
        return super().compute_control(state)


def test_the_python_loop_stops_at_the_step_after_the_flag(executor: PlanExecutor) -> None:
    problem = executor.problem(parse_request(json.dumps(TWO_LINK).encode()))
    params = DescentParams(epsilon=0.0005, nb_steps=5000)
    flag = CancelFlag()
    result = descend(problem, _PythonLoopCancelling(flag, 5), params, flag)
    assert result.status is Status.CANCELLED
    assert result.steps == 6
    assert result.failed_step == 6
    assert "set during step 5" in result.reason
    preset = CancelFlag()
    preset.set()
    early = descend(problem, _PythonLoopCancelling(CancelFlag(), -1), params, preset)
    assert (early.status, early.steps) == (Status.CANCELLED, 0)


# --- the attachment and the flags ------------------------------------------------------------


def test_the_attachment_carries_the_request_and_client_ids_and_the_old_form_still_parses() -> None:
    request_id, client_id = new_request_id(), new_client_id()
    both = request_attachment(request_id, client_id)
    assert both == f"{request_id}:{client_id}".encode()
    assert parse_attachment(both) == RequestTag(request_id, client_id)
    assert parse_attachment(request_attachment(request_id)) == RequestTag(request_id, None)
    assert parse_request_id(both) == parse_request_id(request_id.encode()) == request_id
    for other in (None, b"", b"x" * 32, both + b"0", both[:-1], request_id.upper().encode()):
        assert parse_attachment(other) is None
    reads = request_attachment(request_id, client_id, queue_notices=True)
    assert reads == f"{request_id}:{client_id}:queue".encode()
    assert parse_attachment(reads) == RequestTag(request_id, client_id, True)
    assert parse_attachment(both) == RequestTag(request_id, client_id, False)
    assert request_attachment(request_id, queue_notices=True) == request_id.encode()
    for other in (reads + b"0", reads[:-1], both + b":", request_id.encode() + b":queue"):
        assert parse_attachment(other) is None


def test_a_gone_client_s_requests_are_cancelled_and_no_one_else_s() -> None:
    flags = CancelFlags()
    gone, other = new_client_id(), new_client_id()
    mine = [new_request_id() for _ in range(2)]
    theirs, anonymous = new_request_id(), new_request_id()
    own = [flags.register(r, gone) for r in mine]
    kept = [flags.register(theirs, other), flags.register(anonymous), flags.register(None, gone)]
    assert flags.cancel(mine[0], "the client closed")
    assert flags.client_gone(gone, f"the client {gone} went away") == sorted(mine)
    assert [f.is_set for f in own] == [True, True]
    assert own[0].reason == "the client closed"  # a cancel message's reason stays
    assert own[1].reason == f"the client {gone} went away"
    assert not any(f.is_set for f in kept)
    assert flags.cancelled() == 2
    late_id, back_id = new_request_id(), new_request_id()
    assert flags.register(late_id, gone).is_set  # its query overtaken by the token's end
    flags.client_back(gone)
    assert not flags.register(back_id, gone).is_set
    for r in [*mine, late_id]:
        flags.withdraw(r)
    assert flags.client_gone(gone, "again") == [back_id]
    assert len(flags) == 3 and flags.cancelled() == 1


# --- the service -----------------------------------------------------------------------------


@pytest.fixture(scope="module")
def service(tmp_path_factory: pytest.TempPathFactory) -> Iterator[RunningProcess]:
    port = free_port()
    log = tmp_path_factory.mktemp("cancel") / "serve.log"
    command = serve_command("--workers", "1", "--listen", tcp_endpoint(port))
    with running(command, log, port) as proc:
        with PlanClient(proc.listening, discovery_timeout=60.0) as client:
            assert client.workers(1, timeout=90.0), proc.log_text()
        yield proc


@pytest.fixture(scope="module")
def long_s(service: RunningProcess) -> float:
    """:data:`LONG`'s uncancelled wall time on the service's worker [s]."""
    with PlanClient(service.listening, discovery_timeout=30.0) as client:
        return uncancelled_time(client)


def _short_plan_answered(endpoint: str) -> float:
    """Ask a new client's short plan of ``endpoint``; when it was answered (monotonic) [s]."""
    with PlanClient(endpoint, discovery_timeout=30.0) as client:
        reply = client.plan(SHORT, timeout=60.0)
        answered = time.monotonic()
    assert reply.status is Status.CONVERGED
    return answered


def _wait_until_planning(endpoint: str, bound: float = 30.0) -> None:
    """Wait until a worker of ``endpoint`` holds a request (its health says so)."""
    deadline = time.monotonic() + bound
    with PlanClient(endpoint, discovery_timeout=30.0) as client:
        while time.monotonic() < deadline:
            if any(h.pending >= 1 for h in client.health(timeout=2.0)):
                return
            time.sleep(0.05)
    raise AssertionError(f"no worker of {endpoint} took the request within {bound} s")


def test_a_client_that_stops_waiting_cancels_its_plan(
    service: RunningProcess, long_s: float
) -> None:
    with (
        PlanClient(service.listening, attempts=1, discovery_timeout=30.0) as client,
        pytest.raises(ServiceUnavailableError, match=r"no reply|Timeout"),
    ):
        client.workers(1, timeout=30.0)
        asked = time.monotonic()
        client.plan(LONG, timeout=GIVE_UP_SHARE * long_s)
    answered = _short_plan_answered(service.listening)
    assert answered - asked < ANSWERED_SHARE * long_s, (answered - asked, long_s)
    assert "Traceback" not in service.log_after("the client stopped waiting")


def test_a_client_that_closes_cancels_its_plan(service: RunningProcess, long_s: float) -> None:
    client = PlanClient(service.listening, attempts=1, discovery_timeout=30.0)
    client.open()
    client.workers(1, timeout=30.0)
    failures: list[BaseException] = []

    def ask() -> None:
        try:
            client.plan(LONG, timeout=60.0)
        except Exception as exc:  # the closed session ends the request
            failures.append(exc)

    asking = threading.Thread(target=ask)
    asked = time.monotonic()
    asking.start()
    time.sleep(GIVE_UP_SHARE * long_s)
    client.close()
    asking.join(30.0)
    assert not asking.is_alive()
    answered = _short_plan_answered(service.listening)
    assert answered - asked < ANSWERED_SHARE * long_s, (answered - asked, long_s)
    service.log_after("the client closed")


def test_ctrl_c_of_armplan_plan_exits_130_and_frees_the_worker(
    service: RunningProcess, long_s: float, tmp_path: Path
) -> None:
    command = plan_command("--request", "-", "--connect", service.listening)
    request = tmp_path / "long.json"
    request.write_text(json.dumps(LONG))
    with request.open("rb") as stdin:
        process = subprocess.Popen(
            command, stdin=stdin, stdout=subprocess.PIPE, stderr=subprocess.PIPE
        )
    try:
        _wait_until_planning(service.listening)  # the command sent it and waits for the reply
        planning = time.monotonic()  # at most one health poll after the plan began
        assert process.poll() is None
        process.send_signal(signal.SIGINT)
        out, err = process.communicate(timeout=10.0)
    finally:
        if process.poll() is None:
            process.kill()
            process.wait(10.0)
    assert process.returncode == 130, err
    lines = err.decode().strip().splitlines()
    assert len(lines) == 1, err
    assert "interrupted" in lines[0]
    assert b"Traceback" not in err + out
    answered = _short_plan_answered(service.listening)
    assert answered - planning < ANSWERED_SHARE * long_s, (answered - planning, long_s)
    service.log_after("the client was interrupted")


def test_a_killed_client_s_plan_is_cancelled_when_its_token_disappears(
    service: RunningProcess, long_s: float, tmp_path: Path
) -> None:
    connect = {"connect": service.listening}
    with killed_client(connect, tmp_path / "client.log", GIVE_UP_SHARE * long_s) as killed:
        answered = _short_plan_answered(service.listening)
    assert answered - killed.asked < ANSWERED_SHARE * long_s, (answered - killed.asked, long_s)
    service.log_after(f"the client {killed.client_id} went away: cancelled request(s)")
    assert "Traceback" not in service.log_after("answered cancelled request")


def test_a_set_flag_cancels_the_cells_a_sweep_plans_one_at_a_time() -> None:
    world = planners.load_world("sphereworld")
    grid = SweepGrid((0.005,), (0.0005,), nb_steps=5000)
    flag = CancelFlag()
    flag.set("the sweep's client went away")
    arm = sweep(robots.load("two_link"), world, grid, cancel=flag)
    assert arm.cells
    assert {c.status for c in arm.cells} == {Status.CANCELLED}
    assert {c.steps for c in arm.cells} == {0}
    plain = sweep(robots.load("two_link"), world, grid, starts=[0], goals=[0])
    assert plain.cells[0].status is not Status.CANCELLED
