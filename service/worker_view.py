"""One worker's pages of plans: each plan drawn gets a page of its own, kept for a time.

A plan request with ``visualize`` is drawn, animated, by the answering worker into its meshcat
server (:class:`armplan.viewer.meshcat_server.MeshcatServer`, loopback only, free ports, started
on the first such request), whose scene is cleared before each plan; the scene is then exported
as a self-contained page and kept by the worker's :class:`armplan.viewer.scene_pages.ScenePages`
at an
address of its own, ``http://127.0.0.1:<port>/scenes/<scene id>``, which shows exactly that plan
until it expires (:class:`viewer.scene_pages.PageLimits`: ``armplan serve --scene-ttl`` and
``--max-scenes``) and then answers ``410 Gone``. Both stop when the worker stops (the meshcat
server by its PID; its child process also exits when the worker's process dies), and the pages'
files are deleted with them.
"""

from __future__ import annotations

import logging
import threading
from dataclasses import dataclass
from enum import StrEnum
from typing import Final

from armplan.viewer.meshcat_server import START_TIMEOUT, MeshcatServer
from armplan.viewer.motion import TimedMotion
from armplan.viewer.scene_pages import PageLimits, ScenePages, ScenePagesClosedError
from planners import PlanResult, Problem

LOG = logging.getLogger(__name__)

CLOSE_TIMEOUT_S: Final = 3.0
"""How long :meth:`WorkerView.close` waits for a drawing in progress [s]."""


class ViewStatus(StrEnum):
    """How drawing a plan went."""

    DRAWN = "drawn"
    """The plan has a page of its own."""
    FAILED = "failed"
    """Drawing or keeping the page failed; the plan is answered all the same."""
    CLOSED = "closed"
    """The worker is stopping; nothing is drawn any more."""


@dataclass(frozen=True)
class ViewOutcome:
    """How drawing a plan went: the page that shows it, or why it could not be drawn.

    Attributes:
        status: Drawn, failed or closed.
        url: The plan's own page, ``http://127.0.0.1:<port>/scenes/<scene id>``; ``None``
            unless drawn.
        error: Why the plan could not be drawn; ``None`` when drawn.
        ttl_s: How long the page is kept from now [s] (unless newer plans expire it
            first); ``None`` unless drawn.
    """

    status: ViewStatus
    url: str | None
    error: str | None
    ttl_s: float | None = None


class WorkerView:
    """The pages of the plans one worker draws.

    Drawing is serialised by a lock (a meshcat client's ZMQ socket is not thread-safe). A
    drawing that fails discards the meshcat server, so that the next one starts afresh; the
    pages already kept stay.

    Args:
        start_timeout: Bound on the wait for the meshcat server to start [s].
        limits: How long and how many pages are kept (the defaults of
            :class:`viewer.scene_pages.PageLimits` if omitted).
    """

    def __init__(
        self, start_timeout: float = START_TIMEOUT, limits: PageLimits | None = None
    ) -> None:
        self.start_timeout = start_timeout
        self.limits = limits if limits is not None else PageLimits()
        self._lock = threading.Lock()
        self._server: MeshcatServer | None = None
        self._pages: ScenePages | None = None
        self._closed = False

    @property
    def server_pid(self) -> int | None:
        """Process id of the running meshcat server, ``None`` before the first drawing."""
        server = self._server
        return server.pid if server is not None and server.running else None

    @property
    def pages(self) -> ScenePages | None:
        """The kept pages, ``None`` before the first plan drawn."""
        return self._pages

    def draw(
        self, problem: Problem, result: PlanResult, timed: TimedMotion | None = None
    ) -> ViewOutcome:
        """Draw a plan (world, goal, tool path, robot and its animated motion) on a new page.

        Never raises: any failure is reported in the outcome, so that the plan is not lost.

        Args:
            problem: What was planned (robot, world, goal).
            result: The plan; a diverged plan is shown up to its last finite point.
            timed: The plan's trajectory: the motion then plays at its own time.

        Returns:
            The plan's own page and how long it is kept, or why the plan could not be drawn.
        """
        with self._lock:
            if self._closed:
                return ViewOutcome(
                    ViewStatus.CLOSED, None, "the worker is stopping; its meshcat scene is closed"
                )
            try:
                from armplan.viewer.scene import clear_scene, finite_prefix, plan_html

                server = self._running_server()
                path, tool_path = finite_prefix(result.path, result.tool_path)
                clear_scene(server.visualizer)
                page = plan_html(
                    problem.robot,
                    problem.world,
                    problem.goal,
                    path,
                    tool_path,
                    server=server,
                    timed=timed,
                )
                kept = self._running_pages().add(page)
            except Exception as exc:  # any drawing failure leaves the plan intact
                LOG.warning("could not draw the plan in meshcat", exc_info=True)
                self._discard()
                return ViewOutcome(
                    ViewStatus.FAILED,
                    None,
                    f"the plan could not be drawn in meshcat: {type(exc).__name__}: {exc}",
                )
            return ViewOutcome(ViewStatus.DRAWN, kept.url, None, kept.ttl_s)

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

    def _running_pages(self) -> ScenePages:
        """The pages, started on first use.

        Raises:
            ScenePagesClosedError: The view was closed while this plan was drawn.
        """
        if self._closed:
            raise ScenePagesClosedError("the worker is stopping; its pages are closed")
        if self._pages is None:
            self._pages = ScenePages(self.limits)
            LOG.info(
                "pages of plans at %s<scene id>, kept %g s each, the last %d (files in %s)",
                self._pages.url,
                self.limits.ttl_s,
                self.limits.max_pages,
                self._pages.folder,
            )
        return self._pages

    def _discard(self) -> None:
        server, self._server = self._server, None
        if server is not None:
            server.close()

    def close(self, timeout: float = CLOSE_TIMEOUT_S) -> None:
        """Stop the meshcat server, after the drawing in progress (up to ``timeout`` [s]).

        The pages stop being served and their files are deleted. If the drawing does not end
        in time, the meshcat server is left to exit with this process (its child exits when
        its owner dies). Safe to call more than once.
        """
        drawing_done = self._lock.acquire(timeout=timeout)
        try:
            self._closed = True
            if drawing_done:
                self._discard()
            else:
                LOG.warning("a drawing is still in progress; the meshcat server stops on exit")
            pages, self._pages = self._pages, None
            if pages is not None:
                pages.close()
        finally:
            if drawing_done:
                self._lock.release()
