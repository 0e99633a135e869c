"""Pages of drawn plans, each at a path of its own, kept for a time and served on 127.0.0.1.

:meth:`ScenePages.add` keeps a page (a self-contained meshcat page of one plan, as
:func:`viewer.scene.plan_html` exports it) and answers its address,
``http://127.0.0.1:<port>/scenes/<scene id>``, which serves exactly that page until it expires:
:attr:`PageLimits.ttl_s` after it was added, or earlier once :attr:`PageLimits.max_pages` newer
pages were added (the oldest expire first). An expired page's address then answers
``410 Gone`` with a short page that says so; an address that never held a page answers
``404 Not Found``. Every answer is marked ``Cache-Control: no-store``.

The pages are files in a private temporary folder (a two-link arm's page is about 1 MB, a
Panda's about 15 MB), deleted as they expire and with the folder by :meth:`ScenePages.close`.
The HTTP server runs in a daemon thread of this process, bound to 127.0.0.1 on a port the
kernel picks, so that a page outlives the meshcat server that drew it.
"""

from __future__ import annotations

import contextlib
import html
import http.server
import logging
import math
import os
import re
import shutil
import socketserver
import tempfile
import threading
import time
import uuid
from collections import OrderedDict
from collections.abc import Callable
from dataclasses import dataclass
from enum import StrEnum
from pathlib import Path
from types import TracebackType
from typing import IO, Final
from urllib.parse import urlsplit

from armplan.viewer.errors import ViewerError
from armplan.viewer.meshcat_server import LOOPBACK

LOG = logging.getLogger(__name__)

DEFAULT_TTL_S: Final = 600.0
"""How long a page is kept unless told [s]."""
DEFAULT_MAX_PAGES: Final = 16
"""How many pages are kept at most unless told."""
PRUNE_INTERVAL_S: Final = 0.5
"""How often the server thread deletes expired pages, even when nobody asks for one [s]."""
EXPIRED_MEMORY: Final = 4096
"""How many expired scene ids are remembered, to answer them ``410`` rather than ``404``."""
STOP_TIMEOUT_S: Final = 5.0
"""Bound on the wait for the server thread to end [s]."""
HANDLER_TIMEOUT_S: Final = 30.0
"""How long a connection may stay silent before its handler gives up on it [s]."""
SCENES_PATH: Final = "/scenes/"
"""Path under which the pages are served."""
_SCENE_PATH = re.compile(r"/scenes/([0-9a-f]{32})/?")


class ScenePagesClosedError(ViewerError):
    """A page was added to (or drawn for) pages that were closed: the worker is stopping."""


class PageStatus(StrEnum):
    """What a scene id's address answers."""

    SERVED = "served"
    """The page is kept: ``200`` with the page."""
    EXPIRED = "expired"
    """The page was kept and has expired: ``410`` with a page that says so."""
    UNKNOWN = "unknown"
    """No page was kept under this id (or it expired long ago): ``404``."""


@dataclass(frozen=True)
class PageLimits:
    """How long and how many pages are kept.

    Attributes:
        ttl_s: How long a page is kept after it was added [s].
        max_pages: How many pages are kept at most; adding one more expires the oldest.

    Raises:
        ValueError: A TTL that is not a finite number > 0, or fewer than 1 page.
    """

    ttl_s: float = DEFAULT_TTL_S
    max_pages: int = DEFAULT_MAX_PAGES

    def __post_init__(self) -> None:
        if isinstance(self.ttl_s, bool) or not (
            isinstance(self.ttl_s, int | float) and math.isfinite(self.ttl_s) and self.ttl_s > 0
        ):
            raise ValueError(
                f"scene TTL = {self.ttl_s!r} is not allowed (--scene-ttl); it must be a finite "
                "number > 0 [s]"
            )
        if isinstance(self.max_pages, bool) or not (
            isinstance(self.max_pages, int) and self.max_pages >= 1
        ):
            raise ValueError(
                f"max scenes = {self.max_pages!r} is not allowed (--max-scenes); it must be an "
                "integer >= 1"
            )
        object.__setattr__(self, "ttl_s", float(self.ttl_s))


@dataclass(frozen=True)
class ScenePage:
    """A page that was kept.

    Attributes:
        scene_id: Its id, 32 hex digits, new for every page.
        url: Its address, ``http://127.0.0.1:<port>/scenes/<scene_id>``.
        ttl_s: How long it is kept from now [s] (unless newer pages expire it first).
    """

    scene_id: str
    url: str
    ttl_s: float


@dataclass(frozen=True)
class _Kept:
    file: Path
    expires_at: float


def _message_page(title: str, heading: str, text: str) -> bytes:
    """A small HTML page: its title (after ``armplan: ``), a heading and one paragraph."""
    return (
        '<!DOCTYPE html>\n<html><head><meta charset="utf-8">'
        f"<title>armplan: {html.escape(title)}</title></head>\n"
        f"<body><h1>{html.escape(heading)}</h1>\n<p>{html.escape(text)}</p></body></html>\n"
    ).encode()


class ScenePages:
    """Pages kept for :attr:`PageLimits.ttl_s` each, at most :attr:`PageLimits.max_pages`.

    Thread-safe. Use it as a context manager or call :meth:`close`.

    Args:
        limits: How long and how many pages are kept.
        clock: The time [s] that expiry follows (monotonic).

    Attributes:
        url: Base address of the pages, ``http://127.0.0.1:<port>/scenes/``.
        folder: The private folder that holds the pages' files.
    """

    def __init__(
        self, limits: PageLimits | None = None, clock: Callable[[], float] = time.monotonic
    ) -> None:
        self.limits = limits if limits is not None else PageLimits()
        self._clock = clock
        self._lock = threading.Lock()
        self._kept: OrderedDict[str, _Kept] = OrderedDict()
        self._expired: OrderedDict[str, None] = OrderedDict()
        self._closed = False
        self.folder = Path(tempfile.mkdtemp(prefix="armplan-scenes-"))
        try:
            self._server = _PageServer(self)
        except BaseException:
            shutil.rmtree(self.folder, ignore_errors=True)
            raise
        self.port: int = self._server.server_address[1]
        self.url = f"http://{LOOPBACK}:{self.port}{SCENES_PATH}"
        self._thread = threading.Thread(
            target=self._server.serve_forever,
            kwargs={"poll_interval": PRUNE_INTERVAL_S},
            name=f"scene-pages-{self.port}",
            daemon=True,
        )
        self._thread.start()

    def add(self, page: str | bytes) -> ScenePage:
        """Keep a page under a new scene id; the oldest pages beyond the bound expire.

        Args:
            page: The page's HTML (UTF-8 if bytes).

        Returns:
            The page's id, address and time to live.

        Raises:
            ScenePagesClosedError: The pages were closed.
            OSError: The page could not be written.
        """
        body = page.encode() if isinstance(page, str) else page
        scene_id = uuid.uuid4().hex
        file = self.folder / f"{scene_id}.html"
        with self._lock:
            if self._closed:
                raise ScenePagesClosedError("the scene pages are closed")
        # Written outside the lock (a Panda page is ~15 MB), so that pages are served meanwhile.
        file.write_bytes(body)
        with self._lock:
            if self._closed:
                file.unlink(missing_ok=True)
                raise ScenePagesClosedError("the scene pages are closed")
            self._kept[scene_id] = _Kept(file, self._clock() + self.limits.ttl_s)
            self._prune()
        return ScenePage(scene_id, f"{self.url}{scene_id}", self.limits.ttl_s)

    def status(self, scene_id: str) -> PageStatus:
        """What the address of ``scene_id`` answers now."""
        with self._lock:
            self._prune()
            if scene_id in self._kept:
                return PageStatus.SERVED
            return PageStatus.EXPIRED if scene_id in self._expired else PageStatus.UNKNOWN

    @property
    def count(self) -> int:
        """How many pages are kept now."""
        with self._lock:
            self._prune()
            return len(self._kept)

    def open_page(self, scene_id: str) -> tuple[PageStatus, IO[bytes] | None]:
        """The status of ``scene_id`` and, if it is served, its page opened for reading.

        The file stays readable while it is open, even if the page expires meanwhile.
        """
        with self._lock:
            self._prune()
            kept = self._kept.get(scene_id)
            if kept is not None:
                return PageStatus.SERVED, kept.file.open("rb")
            return (
                PageStatus.EXPIRED if scene_id in self._expired else PageStatus.UNKNOWN,
                None,
            )

    def prune(self) -> None:
        """Delete the pages that have expired."""
        with self._lock:
            self._prune()

    def _prune(self) -> None:
        """Expire the pages past their time or beyond the bound, oldest first (lock held)."""
        now = self._clock()
        while self._kept:
            scene_id, kept = next(iter(self._kept.items()))
            if kept.expires_at > now and len(self._kept) <= self.limits.max_pages:
                break
            del self._kept[scene_id]
            with contextlib.suppress(FileNotFoundError):
                kept.file.unlink()
            self._expired[scene_id] = None
            if len(self._expired) > EXPIRED_MEMORY:
                self._expired.popitem(last=False)

    def expired_page(self, scene_id: str) -> bytes:
        """The body of an expired page's ``410`` answer."""
        limits = self.limits
        return _message_page(
            "scene expired",
            "This plan's scene has expired",
            f"The scene {scene_id} was kept {limits.ttl_s:g} s, or until {limits.max_pages} "
            'newer plans were drawn, and has expired; plan again with "visualize": true for '
            "a new page.",
        )

    def unknown_page(self, path: str) -> bytes:
        """The body of a ``404`` answer."""
        return _message_page(
            "no such scene",
            "No such scene",
            f"No scene is kept at {path} on this worker: it never held one, or it expired long "
            f"ago. Pages of plans are at {SCENES_PATH}<scene id>, as a reply's viewer_url says.",
        )

    def close(self) -> None:
        """Stop serving and delete every page with the folder; safe to call more than once."""
        with self._lock:
            if self._closed:
                return
            self._closed = True
        self._server.shutdown()
        self._server.server_close()
        self._thread.join(STOP_TIMEOUT_S)
        with self._lock:
            self._kept.clear()
        shutil.rmtree(self.folder, ignore_errors=True)

    def __enter__(self) -> ScenePages:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.close()

    def __repr__(self) -> str:
        return f"ScenePages(url={self.url!r}, limits={self.limits!r})"


class _PageServer(http.server.ThreadingHTTPServer):
    """The HTTP server of :class:`ScenePages`, on 127.0.0.1, a port the kernel picks."""

    daemon_threads = True

    def __init__(self, pages: ScenePages) -> None:
        self.pages = pages
        super().__init__((LOOPBACK, 0), _PageHandler)

    def server_bind(self) -> None:
        """Bind without :class:`http.server.HTTPServer`'s name lookup of the address."""
        socketserver.TCPServer.server_bind(self)
        self.server_name = LOOPBACK
        self.server_port = self.server_address[1]

    def service_actions(self) -> None:
        """Delete expired pages, every :data:`PRUNE_INTERVAL_S` at least."""
        self.pages.prune()

    def handle_error(self, request: object, client_address: object) -> None:
        """A request that failed (e.g. its browser went away) goes to the debug log."""
        LOG.debug("a page request from %s failed", client_address, exc_info=True)


class _PageHandler(http.server.BaseHTTPRequestHandler):
    """Answers ``GET`` and ``HEAD`` of ``/scenes/<scene id>``."""

    server: _PageServer
    server_version = "armplan-scenes"
    timeout = HANDLER_TIMEOUT_S

    def do_GET(self) -> None:
        """Serve the page, or say that it expired or never existed."""
        self._answer(body=True)

    def do_HEAD(self) -> None:
        """As ``GET``, without the body."""
        self._answer(body=False)

    def _answer(self, body: bool) -> None:
        pages = self.server.pages
        path = urlsplit(self.path).path
        match = _SCENE_PATH.fullmatch(path)
        status, page = (
            pages.open_page(match.group(1)) if match is not None else (PageStatus.UNKNOWN, None)
        )
        if page is not None:
            with page:
                size = os.fstat(page.fileno()).st_size
                self._headers(200, size)
                if body:
                    self.connection.sendfile(page)
            return
        if status is PageStatus.EXPIRED and match is not None:
            text, code = pages.expired_page(match.group(1)), 410
        else:
            text, code = pages.unknown_page(path), 404
        self._headers(code, len(text))
        if body:
            self.wfile.write(text)

    def _headers(self, code: int, length: int) -> None:
        self.send_response(code)
        self.send_header("Content-Type", "text/html; charset=utf-8")
        self.send_header("Content-Length", str(length))
        self.send_header("Cache-Control", "no-store")
        self.end_headers()

    def log_message(self, format: str, *args: object) -> None:
        """Requests go to the debug log, not to standard error."""
        LOG.debug("%s " + format, self.address_string(), *args)
