"""Crowds of clients against two workers, and a worker killed in the middle of the load.

``armplan serve --workers 2`` runs as a process on a free loopback port (multicast scouting
off); eight clients, each with its own :class:`clients.PlanClient` and zenoh session, send 100
requests each. Every answer is compared with the plan computed in this process by
:class:`service.planning.PlanExecutor`.
"""

from __future__ import annotations

import os
import signal
import threading
import time
from collections.abc import Callable, Iterator
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from typing import Any

import pytest
from reliability_support import comparable, encode
from zenoh_fixtures import RunningProcess, running, serve_command

import planners
from clients import PlanClient
from service.planning import PlanExecutor
from service.ports import free_port, tcp_endpoint
from service.protocol import PlanResponse

CLIENTS = 8
REQUESTS_PER_CLIENT = 100
GATE_AT = 50
"""In the fault test, the index of the request each client waits at until the killed worker is
replaced (the requests before it are sent while the worker dies)."""
WAIT_S = 120.0
"""Longest wait for anything in these tests: a worker, a reply, a restart [s]."""

WORLD = planners.load_world("sphereworld")


def _requests() -> list[dict[str, Any]]:
    """Quick, distinct requests: both planners, both planar robots, every start and goal."""
    found = []
    for i, start in enumerate(WORLD.starts[:, :2].tolist()):
        goal = WORLD.goals[i % 2, :2].tolist()
        found.append({"robot": "point", "planner": "clfcbf", "start": start, "goal": goal})
        found.append(
            {"robot": "point", "planner": "potential", "start": start, "goal": goal, "nb_steps": 60}
        )
    for i, theta in enumerate(WORLD.theta_starts.tolist()):
        goal = WORLD.goals[i % 2, :2].tolist()
        found.append({"robot": "two_link", "planner": "clfcbf", "start": theta, "goal": goal})
    return found


REQUESTS = _requests()


@pytest.fixture(scope="module")
def expected() -> list[dict[str, Any]]:
    """The comparable part of every request's plan, computed in this process."""
    executor = PlanExecutor("in-process")
    return [comparable(executor.plan(encode(r))) for r in REQUESTS]


@pytest.fixture(scope="module")
def pair(tmp_path_factory: pytest.TempPathFactory) -> Iterator[RunningProcess]:
    """``armplan serve`` with two workers."""
    port = free_port()
    log = tmp_path_factory.mktemp("load") / "service.log"
    with running(
        serve_command("--listen", tcp_endpoint(port), "--workers", "2"), log, port
    ) as proc:
        yield proc


def two_workers(client: PlanClient, service: RunningProcess) -> list[str]:
    found = client.workers(2, timeout=WAIT_S)
    if len(found) != 2:
        raise RuntimeError(f"expected two workers, got {found}:\n{service.log_text()}")
    return found


@dataclass(frozen=True)
class Answer:
    """One answered request: who sent it, which request, when, and the reply."""

    client: int
    index: int
    sent_after_kill: bool
    reply: PlanResponse


@dataclass
class Load:
    """Eight clients sending their requests, with the answers and retries they saw."""

    endpoint: str
    killed: threading.Event
    gate: Callable[[PlanClient], None] | None = None

    def __post_init__(self) -> None:
        self.answers: list[Answer] = []
        self.retries: list[int] = []
        self.lock = threading.Lock()

    @property
    def count(self) -> int:
        with self.lock:
            return len(self.answers)

    def run_client(self, client_index: int) -> None:
        with PlanClient(self.endpoint, timeout=60.0, attempts=4) as client:
            if len(client.workers(2, timeout=WAIT_S)) != 2:
                raise RuntimeError("the client did not see two workers")
            for i in range(REQUESTS_PER_CLIENT):
                if i == GATE_AT and self.gate is not None:
                    self.gate(client)
                number = client_index * REQUESTS_PER_CLIENT + i
                after = self.killed.is_set()
                reply = client.plan({**REQUESTS[number % len(REQUESTS)], "id": f"r{number}"})
                with self.lock:
                    self.answers.append(Answer(client_index, i, after, reply))
            with self.lock:
                self.retries.append(client.retries)


def assert_every_request_answered_as_in_process(load: Load, expected: list[dict[str, Any]]) -> None:
    assert len(load.answers) == CLIENTS * REQUESTS_PER_CLIENT
    seen = {(a.client, a.index) for a in load.answers}
    assert len(seen) == CLIENTS * REQUESTS_PER_CLIENT
    for answer in load.answers:
        number = answer.client * REQUESTS_PER_CLIENT + answer.index
        assert answer.reply.id == f"r{number}"
        want = {**expected[number % len(REQUESTS)], "id": f"r{number}"}
        assert comparable(answer.reply) == want, f"request r{number}"


def test_eight_clients_get_every_plan_from_two_workers(
    pair: RunningProcess, expected: list[dict[str, Any]]
) -> None:
    with PlanClient(pair.listening) as probe:
        workers = two_workers(probe, pair)
    load = Load(pair.listening, threading.Event())
    with ThreadPoolExecutor(CLIENTS) as pool:
        for future in [pool.submit(load.run_client, c) for c in range(CLIENTS)]:
            future.result(timeout=300)
    assert_every_request_answered_as_in_process(load, expected)
    assert {a.reply.worker for a in load.answers} == set(workers)
    assert sum(load.retries) == 0


def wait_until(condition: Callable[[], bool], what: str) -> None:
    deadline = time.monotonic() + WAIT_S
    while not condition():
        if time.monotonic() > deadline:
            raise AssertionError(f"{what} within {WAIT_S:g} s")
        time.sleep(0.01)


def test_a_worker_killed_under_load_loses_no_request_and_its_replacement_serves(
    pair: RunningProcess, expected: list[dict[str, Any]]
) -> None:
    killed = threading.Event()
    replaced = threading.Event()

    def gate(client: PlanClient) -> None:
        if not replaced.wait(WAIT_S):
            raise RuntimeError("the killed worker was not replaced")
        if len(client.workers(2, timeout=WAIT_S)) != 2:
            raise RuntimeError("the client did not see the new worker")

    load = Load(pair.listening, killed, gate)
    with PlanClient(pair.listening) as probe:
        before = two_workers(probe, pair)
        victim, survivor = before
        with ThreadPoolExecutor(CLIENTS) as pool:
            futures = [pool.submit(load.run_client, c) for c in range(CLIENTS)]
            try:
                wait_until(lambda: load.count >= 100, "100 answers")
                state = None
                for _ in range(500):
                    state = {h.worker: h for h in probe.health()}.get(victim)
                    if state is not None and state.pending >= 2:
                        break
                assert state is not None and state.pending >= 2, "the worker never got busy"
                victim_pid = state.pid
                assert victim_pid in pair.children(), "health reports a pid that is not a worker"
                os.kill(victim_pid, signal.SIGKILL)
                killed.set()
                wait_until(
                    lambda: len(probe.workers()) == 2 and victim not in probe.workers(),
                    "a new worker",
                )
                replacement = next(w for w in probe.workers() if w != survivor)
                new_pid = {h.worker: h.pid for h in probe.health()}[replacement]
            finally:
                replaced.set()
            for future in futures:
                future.result(timeout=300)

    assert_every_request_answered_as_in_process(load, expected)
    assert sum(load.retries) >= 1, "no request was sent again after the kill"
    assert all(a.reply.worker != victim for a in load.answers if a.sent_after_kill)
    assert any(a.sent_after_kill for a in load.answers)
    after_gate = [a for a in load.answers if a.index >= GATE_AT]
    assert {a.reply.worker for a in after_gate} == {survivor, replacement}
    assert new_pid != victim_pid and new_pid in pair.children()
    assert {a.reply.worker for a in load.answers} == {victim, survivor, replacement}
