"""``armplan serve``: the planning service, a supervisor of N worker processes.

In ``peer`` and ``router`` mode the supervisor opens the service's zenoh session (listening on
``--listen``, connecting to ``--connect``) and an extra loopback endpoint to which its workers
connect as zenoh clients, so that nothing else has to run. In ``client`` mode there is no such
session: every worker connects to the configured routers itself. A worker that dies is
replaced; SIGINT or SIGTERM stops the workers and the session cleanly.
"""

from __future__ import annotations

import logging
import select
import subprocess
import sys
import threading
import time
from dataclasses import dataclass, field
from typing import Final

import zenoh

from armplan.viewer.scene_pages import PageLimits
from service.errors import StartupError
from service.keys import DEFAULT_PREFIX, Keys
from service.ports import free_port, tcp_endpoint
from service.session import (
    SessionOpenError,
    SessionSettings,
    open_session,
    read_config,
    zenoh_message,
)
from service.signals import StopRequest
from service.urdf_robots import ALLOW_OPTION, UrdfAccess
from service.worker import MAX_SCENES_OPTION, READY_LINE, SCENE_TTL_OPTION

LOG = logging.getLogger(__name__)

STARTUP_TIMEOUT_S: Final = 60.0
"""Longest wait for a worker process to answer queries [s]."""
STOP_TIMEOUT_S: Final = 10.0
"""Longest wait for a worker to exit after SIGTERM before it is killed [s]."""
SUPERVISE_POLL_S: Final = 0.2
"""How often the supervisor checks its workers [s]."""
MAX_QUICK_FAILURES: Final = 3
"""A worker slot whose process fails this many times in a row before serving stops the
service."""


@dataclass(frozen=True)
class ServiceOptions:
    """What ``armplan serve`` runs.

    Attributes:
        session: The service's zenoh session (see :meth:`SessionSettings.for_service`).
        prefix: Key prefix.
        workers: Number of planner processes.
        log_level: Logging level name of the workers.
        allow_urdf: Folders whose URDF files requests may use (resolved on construction);
            none: requests may name registered robots only.
        scenes: How long and how many pages of plans drawn for ``visualize`` each worker
            keeps.
    """

    session: SessionSettings = field(default_factory=SessionSettings.for_service)
    prefix: str = DEFAULT_PREFIX
    workers: int = 1
    log_level: str = "INFO"
    allow_urdf: tuple[str, ...] = ()
    scenes: PageLimits = field(default_factory=PageLimits)

    def __post_init__(self) -> None:
        """Check the options.

        Raises:
            ValueError: A bad prefix or number of workers, or an allowed URDF folder that does
                not exist.
        """
        Keys(self.prefix)
        if not (isinstance(self.workers, int) and self.workers >= 1):
            raise ValueError(f"workers = {self.workers!r} is not allowed; workers must be >= 1")
        access = UrdfAccess.create(self.allow_urdf)
        object.__setattr__(self, "allow_urdf", tuple(str(f) for f in access.folders))


@dataclass
class _Slot:
    """One worker place: its current process, whether it got ready, its failures in a row."""

    index: int
    process: subprocess.Popen[str] | None = None
    ready: bool = False
    quick_failures: int = 0


class Service:
    """The planning service: the supervisor's session and N worker processes.

    Use as a context manager, or call :meth:`start` and :meth:`stop`.

    Args:
        options: What to run.
    """

    def __init__(self, options: ServiceOptions) -> None:
        self.options = options
        self.keys = Keys(options.prefix)
        self._hub: zenoh.Session | None = None
        self._worker_settings = options.session
        self._slots = [_Slot(i) for i in range(options.workers)]
        self._stopping = False

    def __enter__(self) -> Service:
        self.start()
        return self

    def __exit__(self, *_exc: object) -> None:
        self.stop()

    @property
    def worker_pids(self) -> list[int]:
        """Process ids of the running workers."""
        return [s.process.pid for s in self._slots if s.process and s.process.poll() is None]

    def start(self) -> None:
        """Open the session and start every worker; return once they all answer.

        Raises:
            StartupError: The session could not be opened or a worker did not start.
        """
        session = self.options.session
        try:
            read_config(session)  # a missing or invalid config file, named
            if session.effective_mode() != "client":
                internal = tcp_endpoint(free_port())
                self._hub = open_session(session.with_extra_listen(internal))
                self._worker_settings = session.as_client_of(internal)
        except zenoh.ZError as exc:
            raise StartupError(
                f"cannot open the service's zenoh session: {zenoh_message(exc)}"
            ) from exc
        except SessionOpenError as exc:
            raise StartupError(str(exc)) from exc
        try:
            for slot in self._slots:
                self._spawn(slot)
            for slot in self._slots:
                self._await_ready(slot)
        except BaseException:
            self.stop()
            raise
        LOG.info(
            "armplan service ready: %d worker(s), keys %s/*, listening on %s; URDF robots %s",
            len(self._slots),
            self.keys.prefix,
            ", ".join(session.listen_endpoints()) or "nothing (zenoh client)",
            f"from {', '.join(self.options.allow_urdf)}"
            if self.options.allow_urdf
            else f"not allowed (see {ALLOW_OPTION})",
        )

    def _spawn(self, slot: _Slot) -> None:
        command = [
            sys.executable,
            "-m",
            "service.worker",
            "--settings",
            self._worker_settings.to_json(),
            "--prefix",
            self.keys.prefix,
            "--log-level",
            self.options.log_level,
        ]
        for folder in self.options.allow_urdf:
            command += [ALLOW_OPTION, folder]
        scenes = self.options.scenes
        command += [SCENE_TTL_OPTION, repr(scenes.ttl_s), MAX_SCENES_OPTION, str(scenes.max_pages)]
        slot.process = subprocess.Popen(
            command, stdin=subprocess.DEVNULL, stdout=subprocess.PIPE, text=True
        )
        slot.ready = False

    @staticmethod
    def _await_ready(slot: _Slot) -> None:
        """Wait for the ready line of ``slot``'s process.

        Raises:
            StartupError: It exited or took more than :data:`STARTUP_TIMEOUT_S`.
        """
        process = slot.process
        if process is None or process.stdout is None:
            raise StartupError(f"worker {slot.index} was not started")
        deadline = time.monotonic() + STARTUP_TIMEOUT_S
        while time.monotonic() < deadline:
            readable, _, _ = select.select([process.stdout], [], [], SUPERVISE_POLL_S)
            line = process.stdout.readline() if readable else ""
            if line.startswith(READY_LINE):
                slot.ready = True
                LOG.info("worker %d (pid %d) ready: %s", slot.index, process.pid, line.strip())
                return
            if process.poll() is not None:
                raise StartupError(
                    f"worker {slot.index} exited with code {process.returncode} while starting; "
                    "see its log above"
                )
        raise StartupError(f"worker {slot.index} did not start within {STARTUP_TIMEOUT_S:g} s")

    def supervise(self, stop: StopRequest | threading.Event) -> None:
        """Replace workers that die until ``stop`` is set.

        Raises:
            StartupError: A worker slot failed :data:`MAX_QUICK_FAILURES` times in a row.
        """
        while not stop.wait(SUPERVISE_POLL_S):
            for slot in self._slots:
                self._check(slot)

    def _check(self, slot: _Slot) -> None:
        process = slot.process
        if process is None or process.poll() is None or self._stopping:
            return
        slot.quick_failures = 0 if slot.ready else slot.quick_failures + 1
        LOG.warning(
            "worker %d (pid %d) exited with code %s; starting a new one",
            slot.index,
            process.pid,
            process.returncode,
        )
        self._release(process)
        if slot.quick_failures >= MAX_QUICK_FAILURES:
            raise StartupError(
                f"worker {slot.index} failed to start {slot.quick_failures} times in a row"
            )
        self._spawn(slot)
        self._await_ready(slot)

    @staticmethod
    def _release(process: subprocess.Popen[str]) -> None:
        if process.stdout is not None:
            process.stdout.close()

    def stop(self) -> None:
        """Stop every worker (SIGTERM, then SIGKILL after :data:`STOP_TIMEOUT_S`), close."""
        self._stopping = True
        running = [s.process for s in self._slots if s.process is not None]
        for process in running:
            if process.poll() is None:
                process.terminate()
        deadline = time.monotonic() + STOP_TIMEOUT_S
        for process in running:
            try:
                process.wait(max(0.0, deadline - time.monotonic()))
            except subprocess.TimeoutExpired:
                LOG.warning("worker pid %d did not stop; killing it", process.pid)
                process.kill()
                process.wait()
            self._release(process)
        for slot in self._slots:
            slot.process = None
        if self._hub is not None:
            self._hub.close()  # type: ignore[no-untyped-call]
            self._hub = None


def serve(options: ServiceOptions) -> int:
    """Run the service until SIGINT or SIGTERM.

    Returns:
        The process exit code: 0 after a clean stop, 1 if the service could not run.
    """
    stop = StopRequest()
    try:
        with stop.handling_signals(), Service(options) as service:
            service.supervise(stop)
    except StartupError as exc:
        LOG.error("%s", exc)
        return 1
    finally:
        stop.close()
    LOG.info("armplan service stopped")
    return 0
