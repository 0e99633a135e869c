"""Real zenoh processes on loopback ports for the service tests: routers and services.

Every process is started with explicit loopback endpoints (multicast scouting off) and stopped
by its own PID when the ``with`` block ends, also on failure: SIGTERM, then SIGKILL.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Final

from clients import PlanClient
from planners import CancelFlag
from service.planning import PlanExecutor
from service.ports import free_port, port_is_free, tcp_endpoint
from service.progress import ProgressSink
from service.protocol import PlanResponse

STOP_TIMEOUT_S: Final = 20.0
"""How long a stopped process may take to exit before it is killed [s]."""
START_TIMEOUT_S: Final = 60.0
"""How long a process may take to listen on its port [s]."""


def children_of(pid: int) -> list[int]:
    """PIDs of the live direct children of process ``pid`` (from /proc), zombies excluded."""
    found = []
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            stat = (entry / "stat").read_text()
        except OSError:
            continue
        fields = stat[stat.rindex(")") + 2 :].split()
        if int(fields[1]) == pid and fields[0] != "Z":
            found.append(int(entry.name))
    return sorted(found)


def command_line(pid: int) -> list[str]:
    """The command line of process ``pid`` (empty once it has exited)."""
    try:
        raw = Path(f"/proc/{pid}/cmdline").read_bytes()
    except OSError:
        return []
    return [part.decode(errors="replace") for part in raw.split(b"\0") if part]


def is_alive(pid: int) -> bool:
    """Whether process ``pid`` exists and is not a zombie."""
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return False
    return stat[stat.rindex(")") + 2 :].split()[0] != "Z"


@dataclass
class RunningProcess:
    """A process started by a test, with its combined output in a log file.

    Attributes:
        process: The process.
        log: Its standard output and error.
        endpoint: Where it listens, if it does.
    """

    process: subprocess.Popen[bytes]
    log: Path
    endpoint: str | None = None

    @property
    def listening(self) -> str:
        """Where it listens.

        Raises:
            RuntimeError: The process does not listen.
        """
        if self.endpoint is None:
            raise RuntimeError("this process does not listen")
        return self.endpoint

    @property
    def pid(self) -> int:
        """The process id."""
        return self.process.pid

    def log_text(self) -> str:
        """Everything the process wrote so far."""
        return self.log.read_text(errors="replace")

    def log_after(self, text: str, timeout: float = 10.0) -> str:
        """The log once it holds ``text`` (threads of the process log in their own order).

        Raises:
            AssertionError: ``text`` did not appear within ``timeout`` [s].
        """
        deadline = time.monotonic() + timeout
        while text not in (log := self.log_text()):
            if time.monotonic() > deadline:
                raise AssertionError(f"{text!r} not logged within {timeout} s:\n{log[-2000:]}")
            time.sleep(0.05)
        return log

    def signal(self, signum: int) -> None:
        """Send ``signum`` to this process (by its PID) if it still runs."""
        if self.process.poll() is None:
            os.kill(self.process.pid, signum)

    def wait(self, timeout: float = STOP_TIMEOUT_S) -> int:
        """Wait for the exit code."""
        return self.process.wait(timeout)

    def stop(self) -> int:
        """SIGTERM, then SIGKILL if it has not exited after :data:`STOP_TIMEOUT_S`."""
        self.signal(signal.SIGTERM)
        try:
            return self.process.wait(STOP_TIMEOUT_S)
        except subprocess.TimeoutExpired:
            self.signal(signal.SIGKILL)
            return self.process.wait(STOP_TIMEOUT_S)

    def children(self) -> list[int]:
        """PIDs of this process's direct children (from /proc)."""
        return children_of(self.process.pid)

    def wait_listening(self, port: int) -> None:
        """Wait until the process listens on ``port`` of the loopback address.

        Raises:
            RuntimeError: The process exited or took more than :data:`START_TIMEOUT_S`.
        """
        deadline = time.monotonic() + START_TIMEOUT_S
        while port_is_free(port):
            if self.process.poll() is not None:
                raise RuntimeError(
                    f"process exited ({self.process.returncode}):\n{self.log_text()}"
                )
            if time.monotonic() > deadline:
                raise RuntimeError(f"process does not listen on {port}:\n{self.log_text()}")
            time.sleep(0.1)


@contextmanager
def running(command: Sequence[str], log: Path, port: int | None = None) -> Iterator[RunningProcess]:
    """Run ``command`` for the duration of the block; wait until it listens on ``port``."""
    with log.open("wb") as out:
        process = subprocess.Popen(
            list(command), stdin=subprocess.DEVNULL, stdout=out, stderr=subprocess.STDOUT
        )
    proc = RunningProcess(process, log, tcp_endpoint(port) if port is not None else None)
    try:
        if port is not None:
            proc.wait_listening(port)
        yield proc
    finally:
        proc.stop()


@contextmanager
def serving(
    log: Path, *args: str, wait_s: float = 60.0
) -> Iterator[tuple[RunningProcess, PlanClient]]:
    """A one-worker service started with ``args``, and a client that has seen its worker.

    Raises:
        RuntimeError: No worker appeared within ``wait_s`` [s].
    """
    port = free_port()
    command = serve_command("--listen", tcp_endpoint(port), "--workers", "1", *args)
    with running(command, log, port) as proc, PlanClient(tcp_endpoint(port)) as client:
        if not client.workers(1, timeout=wait_s):
            raise RuntimeError(f"no worker appeared:\n{proc.log_text()}")
        yield proc, client


def router_command(port: int) -> list[str]:
    """A zenoh router listening on ``port`` of the loopback address."""
    return [sys.executable, "-m", "service.router", "--listen", tcp_endpoint(port)]


def configured_router_command(config: Path, endpoint: str) -> list[str]:
    """A zenoh router from the config file ``config``, listening on ``endpoint``."""
    return [sys.executable, "-m", "service.router", "--config", str(config), "--listen", endpoint]


def plan_with_config(config: Path, request: str) -> subprocess.CompletedProcess[str]:
    """``armplan plan --config config --request - --json`` given ``request`` on its input."""
    return subprocess.run(
        plan_command("--config", str(config), "--request", "-", "--json"),
        input=request,
        capture_output=True,
        text=True,
        timeout=120,
        check=False,
    )


def serve_command(*args: str) -> list[str]:
    """``armplan serve`` with ``args``."""
    return [sys.executable, "-m", "armplan.cli.main", "serve", *args]


def cli_command(command: str, *args: str) -> list[str]:
    """``armplan <command>`` with ``args``."""
    return [sys.executable, "-m", "armplan.cli.main", command, *args]


def plan_command(*args: str) -> list[str]:
    """``armplan plan`` with ``args``."""
    return cli_command("plan", *args)


class BlockingExecutor(PlanExecutor):
    """Plans only once released: a worker that stops answering, or keeps its queue full."""

    def __init__(self, worker_id: str, release: threading.Event) -> None:
        super().__init__(worker_id)
        self.release = release

    def plan(
        self,
        payload: bytes,
        cancel: CancelFlag | None = None,
        progress: ProgressSink | None = None,
    ) -> PlanResponse:
        """Wait for ``release`` (at most 120 s), then plan."""
        self.release.wait(120.0)
        return super().plan(payload, cancel, progress)
