"""The meshcat server listens on loopback only and stops with its owner.

The checks are first run against meshcat's stock server, which binds every interface, to show
that they can fail.
"""

from __future__ import annotations

import contextlib
import os
import selectors
import signal
import socket
import subprocess
import sys
import time
import urllib.request
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import IO

import pytest
from browser_fixtures import meshcat_server
from netns_fixtures import NetnsHost, linked_to_this_host

from armplan.viewer.meshcat_server import MeshcatServer

__all__ = ["meshcat_server"]

LISTEN = "0A"
"""TCP state of a listening socket in /proc/net/tcp."""
EXIT_TIMEOUT = 15.0
"""Bound on the wait for a process to exit [s]."""


@dataclass(frozen=True)
class Listener:
    """A listening TCP socket of a process.

    Attributes:
        address: Bound address, e.g. ``127.0.0.1`` or ``0.0.0.0`` or ``::``.
        port: Bound port.
    """

    address: str
    port: int


def _hex_address(text: str) -> str:
    raw = bytes.fromhex(text)
    if len(raw) == 4:
        return socket.inet_ntop(socket.AF_INET, raw[::-1])
    words = b"".join(raw[i : i + 4][::-1] for i in range(0, 16, 4))
    return socket.inet_ntop(socket.AF_INET6, words)


def listeners(pid: int) -> set[Listener]:
    """The listening TCP sockets (IPv4 and IPv6) owned by process ``pid``, from /proc."""
    inodes = set()
    for fd in Path(f"/proc/{pid}/fd").iterdir():
        with contextlib.suppress(OSError):
            target = fd.readlink().name
            if target.startswith("socket:["):
                inodes.add(target[len("socket:[") : -1])
    found = set()
    for table in ("/proc/net/tcp", "/proc/net/tcp6"):
        for line in Path(table).read_text().splitlines()[1:]:
            cols = line.split()
            local, state, inode = cols[1], cols[3], cols[9]
            if state == LISTEN and inode in inodes:
                addr, port = local.split(":")
                found.add(Listener(_hex_address(addr), int(port, 16)))
    return found


def answers(address: str, port: int) -> bool:
    """Whether a TCP connection to ``address:port`` is accepted."""
    try:
        with socket.create_connection((address, port), timeout=2.0):
            return True
    except OSError:
        return False


def open_listeners(pid: int) -> list[Listener]:
    """The listening sockets of ``pid`` bound to something other than loopback."""
    return [lst for lst in listeners(pid) if lst.address not in ("127.0.0.1", "::1")]


HOST_SIDE, HOST_ADDRESS = "198.18.0.1/30", "198.18.0.2"
"""Addresses of the test link (the benchmarking range, never routed)."""


@pytest.fixture(scope="module")
def test_host() -> Iterator[NetnsHost]:
    """A namespace reachable from this host at ``HOST_ADDRESS``, deleted afterwards."""
    with linked_to_this_host(HOST_SIDE, HOST_ADDRESS) as host:
        yield host


IN_NAMESPACE = {
    "armplan": (
        "import sys, time\n"
        "from armplan.viewer.meshcat_server import MeshcatServer\n"
        "server = MeshcatServer()\n"
        "print(server.url.split(':')[2].split('/')[0], flush=True)\n"
        "sys.stdin.read()\n"
    ),
    "stock": (
        "import subprocess, sys\n"
        "proc = subprocess.Popen([sys.executable, '-u', '-m', 'meshcat.servers.zmqserver'],"
        " stdout=subprocess.PIPE, text=True)\n"
        "proc.stdout.readline()\n"
        "print(proc.stdout.readline().split(':')[2].split('/')[0], flush=True)\n"
        "sys.stdin.read()\n"
        "proc.kill()\n"
    ),
}


@contextlib.contextmanager
def web_port_in(host: NetnsHost, which: str) -> Iterator[int]:
    """Start a meshcat server inside ``host``; yield its web port; stop it by its PID."""
    proc = subprocess.Popen(
        ["ip", "netns", "exec", host.name, sys.executable, "-u", "-c", IN_NAMESPACE[which]],
        stdin=subprocess.PIPE,
        stdout=subprocess.PIPE,
        cwd=str(Path(__file__).resolve().parent.parent),
    )
    try:
        assert proc.stdout is not None
        yield int(_read_lines(proc.stdout, 1, EXIT_TIMEOUT)[0])
    finally:
        if proc.stdin is not None:
            proc.stdin.close()
        try:
            proc.wait(EXIT_TIMEOUT)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait(EXIT_TIMEOUT)
        if proc.stdout is not None:
            proc.stdout.close()


def _web_port(server: MeshcatServer) -> int:
    return int(server.url.split(":")[2].split("/")[0])


def _gone(pid: int) -> bool:
    """Whether ``pid`` has exited (no such process, or a zombie)."""
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
    except FileNotFoundError:
        return True
    return stat[stat.rindex(")") + 2] == "Z"


def _wait_gone(pid: int) -> bool:
    deadline = time.monotonic() + EXIT_TIMEOUT
    while time.monotonic() < deadline:
        if _gone(pid):
            return True
        time.sleep(0.1)
    return _gone(pid)


def _read_lines(pipe: IO[bytes], n: int, timeout: float) -> list[str]:
    """The first ``n`` lines of a pipe, waiting at most ``timeout`` seconds for them."""
    deadline = time.monotonic() + timeout
    data = b""
    with selectors.DefaultSelector() as sel:
        sel.register(pipe, selectors.EVENT_READ)
        while data.count(b"\n") < n:
            left = deadline - time.monotonic()
            if left <= 0.0 or not sel.select(left):
                pytest.fail(f"fewer than {n} lines within {timeout:g} s: {data!r}")
            chunk = os.read(pipe.fileno(), 4096)
            if not chunk:
                pytest.fail(f"the process closed its output after {data!r}")
            data += chunk
    return data.decode().splitlines()[:n]


@pytest.fixture
def stock_server() -> Iterator[int]:
    """Meshcat's own server (what ``meshcat-server`` runs), killed by its PID afterwards."""
    proc = subprocess.Popen(
        [sys.executable, "-u", "-m", "meshcat.servers.zmqserver"],
        stdout=subprocess.PIPE,
        stderr=subprocess.DEVNULL,
    )
    try:
        assert proc.stdout is not None
        lines = _read_lines(proc.stdout, 2, EXIT_TIMEOUT)
        assert lines[1].startswith("web_url="), lines
        yield proc.pid
    finally:
        proc.kill()
        proc.wait(EXIT_TIMEOUT)
        if proc.stdout is not None:
            proc.stdout.close()


def test_listening_check_catches_the_stock_server(stock_server: int) -> None:
    assert {lst.address for lst in open_listeners(stock_server)} & {"0.0.0.0", "::"}


def test_answer_check_catches_the_stock_server(test_host: NetnsHost) -> None:
    with web_port_in(test_host, "stock") as port:
        assert answers(test_host.address, port)


def test_server_listens_on_loopback_only(meshcat_server: MeshcatServer) -> None:
    found = listeners(meshcat_server.pid)
    zmq_port = int(meshcat_server.zmq_url.rsplit(":", 1)[1])
    assert {lst.port for lst in found} == {_web_port(meshcat_server), zmq_port}
    assert {lst.address for lst in found} == {"127.0.0.1"}
    assert open_listeners(meshcat_server.pid) == []
    with urllib.request.urlopen(meshcat_server.url, timeout=5.0) as page:
        assert page.status == 200 and b"MeshCat" in page.read()


def test_server_does_not_answer_on_a_non_loopback_address(test_host: NetnsHost) -> None:
    with web_port_in(test_host, "armplan") as port:
        assert not answers(test_host.address, port)


def test_close_stops_the_child() -> None:
    with MeshcatServer() as server:
        pid, web_port = server.pid, _web_port(server)
        assert server.running and answers("127.0.0.1", web_port)
    assert not server.running and _gone(pid)
    assert not answers("127.0.0.1", web_port)
    server.close()  # a second close is harmless


def test_two_servers_get_different_ports() -> None:
    with MeshcatServer() as a, MeshcatServer() as b:
        assert a.url != b.url and a.zmq_url != b.zmq_url and a.pid != b.pid


OWNER = """
import sys, time
from armplan.viewer.meshcat_server import MeshcatServer
server = MeshcatServer()
print(server.pid, flush=True)
time.sleep(120)
"""


def test_child_exits_when_its_owner_is_killed() -> None:
    owner = subprocess.Popen([sys.executable, "-c", OWNER], stdout=subprocess.PIPE)
    child = None
    try:
        assert owner.stdout is not None
        child = int(_read_lines(owner.stdout, 1, EXIT_TIMEOUT)[0])
        assert not _gone(child) and listeners(child)
        owner.send_signal(signal.SIGKILL)
        owner.wait(EXIT_TIMEOUT)
        assert _wait_gone(child), f"meshcat server {child} outlived its owner"
    finally:
        if owner.poll() is None:
            owner.kill()
            owner.wait(EXIT_TIMEOUT)
        if owner.stdout is not None:
            owner.stdout.close()
        if child is not None and not _gone(child):
            with contextlib.suppress(ProcessLookupError):
                os.kill(child, signal.SIGKILL)
