"""One worker's meshcat scene: started on first use, drawn one plan at a time, closed with it.

A plan request with ``visualize`` is drawn into the answering worker's scene. The meshcat
server (:class:`viewer.meshcat_server.MeshcatServer`, loopback only, free ports) starts on the
first such request and stops when the worker stops; its child process also exits when the
worker's process dies. The scene shows the last plan drawn.
"""

from __future__ import annotations

import logging
import threading
from dataclasses import dataclass
from typing import Final

from planners import PlanResult, Problem
from viewer.meshcat_server import START_TIMEOUT, MeshcatServer
from viewer.motion import TimedMotion

LOG = logging.getLogger(__name__)

CLOSE_TIMEOUT_S: Final = 3.0
"""How long :meth:`WorkerView.close` waits for a drawing in progress [s]."""


@dataclass(frozen=True)
class ViewOutcome:
    """How drawing a plan went: the page that shows it, or why it could not be drawn.

    Attributes:
        url: Page of the scene, ``http://127.0.0.1:<port>/static/``; ``None`` on failure.
        error: Why the plan could not be drawn; ``None`` on success.
    """

    url: str | None
    error: str | None


class WorkerView:
    """The meshcat scene of one worker.

    Drawing is serialised by a lock (a meshcat client's ZMQ socket is not thread-safe). A
    drawing that fails discards the server, so that the next one starts afresh.

    Args:
        start_timeout: Bound on the wait for the meshcat server to start [s].
    """

    def __init__(self, start_timeout: float = START_TIMEOUT) -> None:
        self.start_timeout = start_timeout
        self._lock = threading.Lock()
        self._server: MeshcatServer | None = None
        self._closed = False

    @property
    def server_pid(self) -> int | None:
        """Process id of the running meshcat server, ``None`` before the first drawing."""
        server = self._server
        return server.pid if server is not None and server.running else None

    def draw(
        self, problem: Problem, result: PlanResult, timed: TimedMotion | None = None
    ) -> ViewOutcome:
        """Draw a plan (world, goal, tool path, robot and its animated motion).

        Never raises: any failure is reported in the outcome, so that the plan is not lost.

        Args:
            problem: What was planned (robot, world, goal).
            result: The plan; a diverged plan is shown up to its last finite point.
            timed: The plan's trajectory: the motion then plays at its own time.

        Returns:
            The page of the scene, or why the plan could not be drawn.
        """
        with self._lock:
            if self._closed:
                return ViewOutcome(None, "the worker is stopping; its meshcat scene is closed")
            try:
                from viewer.scene import draw_plan, finite_prefix

                server = self._running_server()
                path, tool_path = finite_prefix(result.path, result.tool_path)
                robot, world = problem.robot, problem.world
                draw_plan(
                    server.visualizer, robot, world, problem.goal, path, tool_path, timed=timed
                )
            except Exception as exc:  # any drawing failure leaves the plan intact
                LOG.warning("could not draw the plan in meshcat", exc_info=True)
                self._discard()
                return ViewOutcome(
                    None, f"the plan could not be drawn in meshcat: {type(exc).__name__}: {exc}"
                )
            return ViewOutcome(server.url, None)

    def _running_server(self) -> MeshcatServer:
        """The server, started on first use or when the previous one has exited."""
        if self._server is not None and not self._server.running:
            LOG.warning(
                "the meshcat server (pid %d) has exited; starting a new one", self._server.pid
            )
            self._discard()
        if self._server is None:
            self._server = MeshcatServer(self.start_timeout)
            LOG.info("meshcat server (pid %d) at %s", self._server.pid, self._server.url)
        return self._server

    def _discard(self) -> None:
        server, self._server = self._server, None
        if server is not None:
            server.close()

    def close(self, timeout: float = CLOSE_TIMEOUT_S) -> None:
        """Stop the meshcat server, after the drawing in progress (up to ``timeout`` [s]).

        If the drawing does not end in time, the server is left to exit with this process (its
        child exits when its owner dies). Safe to call more than once.
        """
        if not self._lock.acquire(timeout=timeout):
            LOG.warning("a drawing is still in progress; the meshcat server stops on exit")
            self._closed = True
            return
        try:
            self._closed = True
            self._discard()
        finally:
            self._lock.release()
