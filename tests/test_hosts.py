"""Four hosts in network namespaces: a worker host cut off, and the router restarted, under load.

The router runs on one namespace (which holds the LAN's bridge), ``armplan serve --mode client``
with one worker on each of two others, and four clients (``tests/host_load.py``, one
:class:`clients.PlanClient` per thread, 50 small plans each) on a fourth; every address is
inside those namespaces. Every process is started with ``ip netns exec`` and stopped by its
PID; the namespaces are deleted at the end, also when a test fails.
"""

from __future__ import annotations

import json
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Iterator
from contextlib import ExitStack, contextmanager
from functools import partial
from pathlib import Path
from typing import IO, Any, Final

import pytest
from netns_fixtures import NetnsHost, star, wait_listening_in
from zenoh_fixtures import (
    START_TIMEOUT_S,
    STOP_TIMEOUT_S,
    RunningProcess,
    running,
    serve_command,
)

from service.ports import free_port
from service.protocol import ErrorCode

ROLES: Final = ("router", "worker-a", "worker-b", "client")
CLIENTS: Final = 4
REQUESTS: Final = 50
GATE: Final = 25
"""The index of the request each client waits at until the test lets it go on."""
CUT_AFTER: Final = 20
"""Answers before the fault (a cut link, a killed router)."""
WAIT_S: Final = 30.0
"""Longest wait for any one step of these tests [s]."""
RESUME_S: Final = 10.0
"""How soon after the router's restart a plan must be answered again [s]."""
LOAD_SCRIPT: Final = Path(__file__).resolve().parent / "host_load.py"

pytestmark = pytest.mark.skipif(
    sys.platform != "linux", reason="network namespaces are a Linux feature"
)


@pytest.fixture(scope="module")
def network() -> Iterator[dict[str, NetnsHost]]:
    with star(ROLES) as hosts:
        yield hosts


class Router:
    """The router process on the router host, which a test may kill and start again.

    Args:
        host: Where it runs.
        port: Its port there.
        logs: Folder of its logs (one per start).
    """

    def __init__(self, host: NetnsHost, port: int, logs: Path) -> None:
        self.host = host
        self.port = port
        self.endpoint = f"tcp/{host.address}:{port}"
        self.logs = logs
        self.starts = 0
        self.proc: RunningProcess | None = None
        self._stack = ExitStack()

    def start(self) -> None:
        """Start it and wait until it listens."""
        self.starts += 1
        command = self.host.command(
            sys.executable, "-m", "service.router", "--listen", self.endpoint
        )
        log = self.logs / f"router-{self.starts}.log"
        self.proc = self._stack.enter_context(running(command, log))
        wait_listening_in(self.proc, self.port)

    def kill(self) -> None:
        """SIGKILL it, by its PID, and reap it."""
        if self.proc is not None:
            self.proc.signal(signal.SIGKILL)
            self.proc.wait()

    def close(self) -> None:
        """Stop every process it ran (by PID)."""
        self._stack.close()


@pytest.fixture(scope="module")
def router(
    network: dict[str, NetnsHost], tmp_path_factory: pytest.TempPathFactory
) -> Iterator[Router]:
    found = Router(network["router"], free_port(), tmp_path_factory.mktemp("hosts-router"))
    try:
        found.start()
        yield found
    finally:
        found.close()


@pytest.fixture(scope="module")
def services(
    network: dict[str, NetnsHost], router: Router, tmp_path_factory: pytest.TempPathFactory
) -> Iterator[dict[str, RunningProcess]]:
    """``armplan serve --mode client`` with one worker on each worker host."""
    logs = tmp_path_factory.mktemp("hosts-workers")
    args = ("--mode", "client", "--connect", router.endpoint, "--workers", "1")
    with ExitStack() as stack:
        found = {
            role: stack.enter_context(
                running(network[role].command(*serve_command(*args)), logs / f"{role}.log")
            )
            for role in ("worker-a", "worker-b")
        }
        for proc in found.values():
            until(partial(ready, proc), "service ready", START_TIMEOUT_S, proc)
        yield found


def ready(service: RunningProcess) -> bool:
    """Whether ``armplan serve`` says its workers are ready."""
    return "armplan service ready" in service.log_text()


def until(
    condition: Callable[[], bool], what: str, timeout: float, p: RunningProcess | None = None
) -> None:
    """Wait up to ``timeout`` [s] for ``condition``.

    Raises:
        AssertionError: It did not hold in time (with ``p``'s log, if given).
    """
    deadline = time.monotonic() + timeout
    while not condition():
        if time.monotonic() > deadline:
            log = f":\n{p.log_text()}" if p else ""
            raise AssertionError(f"no {what} within {timeout:g} s{log}")
        time.sleep(0.02)


class Load:
    """``tests/host_load.py`` running on the client host, its events read as they come."""

    def __init__(self, process: subprocess.Popen[bytes]) -> None:
        self.process = process
        self.events: list[dict[str, Any]] = []
        self._lock = threading.Lock()
        self._reader = threading.Thread(target=self._read, daemon=True)
        self._reader.start()

    def _read(self) -> None:
        stdout = self.process.stdout
        if stdout is None:
            return
        for line in stdout:
            event = json.loads(line)
            with self._lock:
                self.events.append(event)

    def of(self, kind: str) -> list[dict[str, Any]]:
        """The events of one kind so far."""
        with self._lock:
            return [e for e in self.events if e["event"] == kind]

    def wait(self, condition: Callable[[], bool], what: str) -> None:
        """Wait up to :data:`WAIT_S` for ``condition`` (the load's events in the message)."""
        deadline = time.monotonic() + WAIT_S
        while not condition():
            if time.monotonic() > deadline or (self.process.poll() is not None and not condition()):
                with self._lock:
                    tail = self.events[-10:]
                raise AssertionError(f"no {what} within {WAIT_S:g} s; last events: {tail}")
            time.sleep(0.02)

    def live(self) -> list[str]:
        """The live workers the clients last reported."""
        changes = self.of("workers")
        return list(changes[-1]["workers"]) if changes else []

    def go(self) -> None:
        """Let the clients go on past the gate."""
        stdin: IO[bytes] | None = self.process.stdin
        if stdin is not None:
            stdin.write(b"go\n")
            stdin.flush()

    def finish(self) -> None:
        """Wait for every client to be done and for the process to exit 0."""
        self.wait(lambda: len(self.of("done")) == CLIENTS and bool(self.of("health")), "end")
        assert self.process.wait(WAIT_S) == 0
        self._reader.join(WAIT_S)

    def outcomes(self) -> dict[tuple[int, int], dict[str, Any]]:
        """Every request's answer or error, by (client, index); duplicates fail the test."""
        found: dict[tuple[int, int], dict[str, Any]] = {}
        for event in self.of("answer") + self.of("error"):
            key = (event["client"], event["index"])
            assert key not in found, f"request {key} ended twice"
            found[key] = event
        return found


@contextmanager
def load_on(host: NetnsHost, router: Router, log: Path) -> Iterator[Load]:
    """Run the clients on ``host``; stop them by their PID when the block ends."""
    with log.open("wb") as errors:
        process = subprocess.Popen(
            host.command(
                sys.executable,
                "-u",
                str(LOAD_SCRIPT),
                "--connect",
                router.endpoint,
                "--clients",
                str(CLIENTS),
                "--requests",
                str(REQUESTS),
                "--gate",
                str(GATE),
            ),
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            stderr=errors,
        )
    load = Load(process)
    try:
        load.wait(lambda: bool(load.of("ready")), "two workers seen by the clients")
        yield load
    finally:
        if process.poll() is None:
            process.kill()
        process.wait(STOP_TIMEOUT_S)
        for pipe in (process.stdin, process.stdout):
            if pipe is not None:
                pipe.close()


def worker_of(load: Load, service: RunningProcess) -> str:
    """The id of the worker that ``service`` runs (its child's pid, as its health says)."""
    pids = service.children()
    found = [w for w, pid in load.of("ready")[0]["workers"].items() if pid in pids]
    assert len(found) == 1, f"{found} among {load.of('ready')}, children {pids}"
    return str(found[0])


def every_request() -> set[tuple[int, int]]:
    return {(c, i) for c in range(CLIENTS) for i in range(REQUESTS)}


def test_a_worker_host_cut_off_under_load_loses_no_request_and_serves_again(
    network: dict[str, NetnsHost],
    router: Router,
    services: dict[str, RunningProcess],
    tmp_path: Path,
) -> None:
    host = network["worker-a"]
    with load_on(network["client"], router, tmp_path / "load.log") as load:
        cut = worker_of(load, services["worker-a"])
        load.wait(lambda: len(load.of("answer")) >= CUT_AFTER, f"{CUT_AFTER} answers")
        host.set_link(False)
        try:
            load.wait(lambda: cut not in load.live(), "cut-off worker gone from the clients")
        finally:
            host.set_link(True)
        load.wait(lambda: cut in load.live(), "cut-off worker back")
        load.go()
        load.finish()
        outcomes = load.outcomes()
        retries = sum(e["retries"] for e in load.of("done"))

    assert set(outcomes) == every_request()
    assert load.of("error") == []
    assert all(a["id"] == f"c{a['client']}-r{a['index']}" for a in outcomes.values())
    assert retries >= 1, "no request was sent again after the link was cut"
    after_gate = {a["worker"] for a in outcomes.values() if a["index"] >= GATE}
    assert cut in after_gate, f"the worker whose link came back took no request: {after_gate}"
    assert len(after_gate) == 2


def test_a_router_restarted_under_load_answers_or_says_unavailable_and_resumes(
    network: dict[str, NetnsHost],
    router: Router,
    services: dict[str, RunningProcess],
    tmp_path: Path,
) -> None:
    children = {role: proc.children() for role, proc in services.items()}
    with load_on(network["client"], router, tmp_path / "load.log") as load:
        before = load.of("ready")[0]["workers"]
        load.wait(lambda: len(load.of("answer")) >= CUT_AFTER, f"{CUT_AFTER} answers")
        router.kill()
        router.start()
        restarted = time.monotonic()
        load.go()
        load.finish()
        outcomes = load.outcomes()
        after = load.of("health")[0]["workers"]

    assert set(outcomes) == every_request()
    codes = {e["code"] for e in load.of("error")}
    assert codes <= {ErrorCode.UNAVAILABLE.value}, load.of("error")
    resumed = [a["t"] - restarted for a in load.of("answer") if a["t"] > restarted]
    assert resumed, "no plan was answered after the router's restart"
    assert min(resumed) <= RESUME_S, f"first plan {min(resumed):.1f} s after the restart"
    assert after == before, "the workers are not the same processes"
    assert {role: proc.children() for role, proc in services.items()} == children
    assert all(proc.process.poll() is None for proc in services.values())
