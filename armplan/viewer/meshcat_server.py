"""A meshcat server of armplan's own: loopback only, free ports, stopped with its owner.

The stock ``meshcat-server`` binds its web server to every interface and outlives the process
that spawned it until that process exits. :class:`MeshcatServer` instead runs meshcat's
ZMQ-to-WebSocket bridge in a child process (``python -m armplan.viewer.meshcat_server``) whose web
and ZMQ sockets are bound to ``127.0.0.1`` on ports the kernel picks. The child exits when its
standard input closes, so it also goes away when the owning process dies.
"""

from __future__ import annotations

import asyncio
import contextlib
import io
import os
import selectors
import signal
import subprocess
import sys
import tempfile
import threading
import time
from collections.abc import Callable
from pathlib import Path
from types import FrameType, TracebackType
from typing import IO, Any

from armplan.viewer.errors import ViewerError

LOOPBACK = "127.0.0.1"
"""The only address the server listens on."""
START_TIMEOUT = 20.0
"""Default bound on the wait for the child to report its URLs [s]."""
STOP_TIMEOUT = 5.0
"""Bound on each wait for the child to exit while stopping it [s]."""
REQUEST_TIMEOUT_MS = 60_000
"""Bound on each ZMQ request to the server (e.g. a scene upload) [ms]."""
POLL_INTERVAL = 0.5
"""How often :func:`wait_for_interrupt` checks that the server is still running [s]."""


class MeshcatServerError(ViewerError):
    """The meshcat server could not be started or did not answer."""


class MeshcatServer:
    """A meshcat web server on 127.0.0.1, in a child process owned by this object.

    Use it as a context manager or call :meth:`close`. The child is stopped by its own PID: first
    by closing its standard input, then ``SIGTERM``, then ``SIGKILL``.

    Args:
        start_timeout: Bound on the wait for the child to start [s].

    Attributes:
        url: The page to open in a browser, ``http://127.0.0.1:<port>/static/``.
        zmq_url: Where the Python client sends scene commands, ``tcp://127.0.0.1:<port>``.
        pid: Process ID of the child.

    Raises:
        MeshcatServerError: The child exited or did not report its URLs in time.
    """

    def __init__(self, start_timeout: float = START_TIMEOUT) -> None:
        # The child's standard error, kept for error messages; closed by close().
        self._log: IO[bytes] = tempfile.TemporaryFile()  # noqa: SIM115
        root = str(Path(__file__).resolve().parents[2])
        env = dict(os.environ)
        env["PYTHONPATH"] = os.pathsep.join(p for p in (root, env.get("PYTHONPATH", "")) if p)
        self._proc = subprocess.Popen(
            [sys.executable, "-u", "-m", "armplan.viewer.meshcat_server"],
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            stderr=self._log,
            env=env,
            cwd=root,
        )
        self.pid = self._proc.pid
        self._visualizer: Any = None
        try:
            urls = self._read_urls(start_timeout)
        except BaseException:
            self.close()
            raise
        self.zmq_url = urls["zmq_url"]
        self.url = urls["web_url"]

    def _read_urls(self, timeout: float) -> dict[str, str]:
        stdout = self._proc.stdout
        if stdout is None:  # pragma: no cover - stdout is always a pipe here
            raise MeshcatServerError("the meshcat server has no output pipe")
        deadline = time.monotonic() + timeout
        buffer = b""
        with selectors.DefaultSelector() as sel:
            sel.register(stdout, selectors.EVENT_READ)
            while buffer.count(b"\n") < 2:
                left = deadline - time.monotonic()
                if left <= 0.0:
                    raise MeshcatServerError(
                        f"the meshcat server (PID {self.pid}) did not start within {timeout:g} s"
                        f"{self._log_tail()}"
                    )
                if not sel.select(left):
                    continue
                chunk = os.read(stdout.fileno(), 4096)
                if not chunk:
                    raise MeshcatServerError(
                        f"the meshcat server (PID {self.pid}) exited while starting"
                        f"{self._log_tail()}"
                    )
                buffer += chunk
        urls = dict(line.split("=", 1) for line in buffer.decode().splitlines()[:2])
        if set(urls) != {"zmq_url", "web_url"}:
            raise MeshcatServerError(f"unexpected meshcat server output {buffer!r}")
        return urls

    def _log_tail(self) -> str:
        self._log.seek(0)
        text = self._log.read().decode(errors="replace").strip()
        return f": {text[-2000:]}" if text else ""

    @property
    def visualizer(self) -> Any:
        """A ``meshcat.Visualizer`` connected to this server (created on first use)."""
        if self._visualizer is None:
            if not self.running:
                raise MeshcatServerError(f"the meshcat server (PID {self.pid}) is not running")
            import meshcat
            import zmq

            with contextlib.redirect_stdout(io.StringIO()):
                vis = meshcat.Visualizer(zmq_url=self.zmq_url)
            sock = vis.window.zmq_socket
            sock.setsockopt(zmq.RCVTIMEO, REQUEST_TIMEOUT_MS)
            sock.setsockopt(zmq.SNDTIMEO, REQUEST_TIMEOUT_MS)
            sock.setsockopt(zmq.LINGER, 0)
            self._visualizer = vis
        return self._visualizer

    @property
    def running(self) -> bool:
        """Whether the child process is alive."""
        return self._proc.poll() is None

    def close(self) -> None:
        """Disconnect the client and stop the child; safe to call more than once."""
        if self._visualizer is not None:
            self._visualizer.window.zmq_socket.close(linger=0)
            self._visualizer = None
        proc = self._proc
        if proc.stdin is not None and not proc.stdin.closed:
            with contextlib.suppress(OSError):
                proc.stdin.close()
        for stop in (None, proc.terminate, proc.kill):
            if proc.poll() is not None:
                break
            if stop is not None:
                stop()
            with contextlib.suppress(subprocess.TimeoutExpired):
                proc.wait(STOP_TIMEOUT)
        if proc.stdout is not None:
            proc.stdout.close()
        self._log.close()

    def __enter__(self) -> MeshcatServer:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.close()

    def __repr__(self) -> str:
        state = "running" if self.running else "stopped"
        return f"MeshcatServer(url={self.url!r}, pid={self.pid}, {state})"


def _interrupt(_signum: int, _frame: FrameType | None) -> None:
    raise KeyboardInterrupt


def wait_for_interrupt(
    server: MeshcatServer,
    poll: float = POLL_INTERVAL,
    on_ready: Callable[[], None] | None = None,
) -> None:
    """Block until Ctrl-C or ``SIGTERM`` (then return), or until the server's child exits.

    ``SIGTERM`` is handled like Ctrl-C while waiting (from the main thread only), so that the
    caller's ``with MeshcatServer()`` block stops the server on the way out.

    Args:
        server: The server being shown.
        poll: How often to check that it is still running [s].
        on_ready: Called once the signal handler is in place (e.g. to print the URL), so that a
            ``SIGTERM`` sent after it is always handled.
    """
    main = threading.current_thread() is threading.main_thread()
    previous = signal.signal(signal.SIGTERM, _interrupt) if main else None
    try:
        if on_ready is not None:
            on_ready()
        while server.running:
            time.sleep(poll)
    except KeyboardInterrupt:
        pass
    finally:
        if main:
            signal.signal(signal.SIGTERM, previous)


def _loopback_bridge() -> Any:
    """Meshcat's ZMQ-to-WebSocket bridge with both sockets on 127.0.0.1 and free ports."""
    import tornado.httpserver
    import tornado.ioloop
    import tornado.netutil
    from meshcat.servers.tree import SceneTree
    from meshcat.servers.zmqserver import ZMQWebSocketBridge

    class LoopbackBridge(ZMQWebSocketBridge):  # type: ignore[misc]
        """The stock bridge, without its bind-every-interface ``listen``."""

        def __init__(self) -> None:
            self.host = LOOPBACK
            self.websocket_pool: set[Any] = set()
            self.app = self.make_app()
            self.ioloop = tornado.ioloop.IOLoop.current()
            self.zmq_socket, self.zmq_stream, self.zmq_url = self._bind_zmq()
            sockets = tornado.netutil.bind_sockets(0, address=LOOPBACK)
            self.http_server = tornado.httpserver.HTTPServer(self.app)
            self.http_server.add_sockets(sockets)
            self.fileserver_port = sockets[0].getsockname()[1]
            self.web_url = f"http://{LOOPBACK}:{self.fileserver_port}/static/"
            self.tree = SceneTree()

        def _bind_zmq(self) -> tuple[Any, Any, str]:
            import zmq
            from zmq.eventloop.zmqstream import ZMQStream

            sock = self.context.socket(zmq.REP)
            port = sock.bind_to_random_port(f"tcp://{LOOPBACK}")
            stream = ZMQStream(sock)
            stream.on_recv(self.handle_zmq)
            return sock, stream, f"tcp://{LOOPBACK}:{port}"

    return LoopbackBridge()


async def _serve() -> None:
    bridge = _loopback_bridge()
    print(f"zmq_url={bridge.zmq_url}", flush=True)
    print(f"web_url={bridge.web_url}", flush=True)
    stop = asyncio.Event()
    loop = asyncio.get_running_loop()
    stdin = sys.stdin.fileno()

    def on_stdin() -> None:
        if not os.read(stdin, 4096):
            loop.remove_reader(stdin)
            stop.set()

    loop.add_reader(stdin, on_stdin)
    for sig in (signal.SIGTERM, signal.SIGINT):
        loop.add_signal_handler(sig, stop.set)
    await stop.wait()
    bridge.http_server.stop()
    bridge.zmq_stream.close()


def serve() -> None:
    """Run the loopback bridge until standard input closes or ``SIGTERM`` arrives."""
    asyncio.run(_serve())


if __name__ == "__main__":
    serve()
