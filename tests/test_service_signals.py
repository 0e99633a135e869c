"""Ctrl-C of ``armplan serve``: SIGINT to its whole process group stops it as fast as SIGTERM."""

from __future__ import annotations

import os
import signal
import subprocess
import threading
import time
from pathlib import Path

import pytest
from zenoh_fixtures import (
    STOP_TIMEOUT_S,
    RunningProcess,
    children_of,
    is_alive,
    serve_command,
)

from clients import PlanClient
from service.ports import free_port, tcp_endpoint
from service.signals import StopRequest

WORKERS = 2
HANG_S = 60.0
"""Longest wait for the service to exit, only so that a hung stop ends the test [s]; past
the supervisor's own wait for its workers (``service.server.STOP_TIMEOUT_S``)."""


def _start_in_own_group(command: list[str], log: Path) -> subprocess.Popen[bytes]:
    with log.open("wb") as out:
        return subprocess.Popen(
            command,
            stdin=subprocess.DEVNULL,
            stdout=out,
            stderr=subprocess.STDOUT,
            start_new_session=True,
        )


@pytest.mark.parametrize("attempt", range(3))
def test_sigint_to_the_group_stops_every_worker_at_once(tmp_path: Path, attempt: int) -> None:
    port = free_port()
    endpoint = tcp_endpoint(port)
    log = tmp_path / "serve.log"
    service = _start_in_own_group(
        serve_command("--workers", str(WORKERS), "--listen", endpoint), log
    )
    workers: list[int] = []
    try:
        RunningProcess(service, log, endpoint).wait_listening(port)
        with PlanClient(endpoint, discovery_timeout=60.0) as client:
            assert len(client.workers(WORKERS, timeout=90.0)) == WORKERS, log.read_text()
            assert len(client.health()) == WORKERS
        workers = children_of(service.pid)
        assert len(workers) == WORKERS
        time.sleep(1.0)  # idle, as a service waiting for requests
        os.killpg(service.pid, signal.SIGINT)  # what Ctrl-C in a terminal does
        code = service.wait(HANG_S)
    finally:
        if service.poll() is None:
            service.kill()
            service.wait(STOP_TIMEOUT_S)
        for pid in workers:
            if is_alive(pid):
                os.kill(pid, signal.SIGKILL)
    text = log.read_text()
    assert code == 0, text
    # Every worker exited on its own signal, before the supervisor's wait for it ran out (a
    # worker that slept through the signal is killed after that wait, logging "did not stop").
    assert "did not stop" not in text
    assert "Traceback" not in text
    assert text.count("stopped") >= WORKERS + 1, text
    assert not [pid for pid in workers if is_alive(pid)]


def test_a_signal_taken_by_another_thread_wakes_the_wait() -> None:
    """The kernel may hand the signal to any thread; the main thread's wait wakes anyway."""
    stop = StopRequest()
    release = threading.Event()
    other = threading.Thread(target=release.wait, args=(10.0,), daemon=True)
    other.start()
    try:
        with stop.handling_signals():
            assert not stop.wait(0.05)
            assert other.ident is not None
            sent: list[float] = []

            def signal_other(ident: int = other.ident) -> None:
                sent.append(time.monotonic())
                signal.pthread_kill(ident, signal.SIGTERM)

            threading.Timer(0.2, signal_other).start()
            assert stop.wait()  # no timeout: woken by the socket the C-level handler wrote to
            woke = time.monotonic()
            assert sent and sent[0] <= woke  # woken by the signal, not before it
            signal.pthread_kill(other.ident, signal.SIGINT)  # a second signal is harmless
            time.sleep(0.3)
            assert stop.is_set()
        # once a stop was asked for, late signals are ignored
        assert signal.getsignal(signal.SIGINT) is signal.SIG_IGN
        assert signal.getsignal(signal.SIGTERM) is signal.SIG_IGN
    finally:
        signal.signal(signal.SIGINT, signal.default_int_handler)
        signal.signal(signal.SIGTERM, signal.SIG_DFL)
        release.set()
        stop.close()
