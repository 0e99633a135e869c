"""Network namespaces as separate hosts for the tests, joined by veth pairs.

Every namespace, link and bridge made here is the test's own (names carry this process's id)
and is deleted when the ``with`` block ends, also on failure. Addresses come from the
benchmarking range 198.18.0.0/15, which is never routed. Processes run inside a namespace with
``ip netns exec`` (which keeps their PID) and are stopped by that PID.
"""

from __future__ import annotations

import contextlib
import itertools
import os
import subprocess
import time
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Final

from zenoh_fixtures import START_TIMEOUT_S, RunningProcess

IP_TIMEOUT_S: Final = 10.0
"""Longest wait for one ``ip`` command [s]."""
LISTEN: Final = "0A"
"""TCP state of a listening socket in /proc/<pid>/net/tcp."""
_NUMBERS = itertools.count()


def ip(*args: str) -> None:
    """Run ``ip args`` (raises ``CalledProcessError`` if it fails)."""
    subprocess.run(["ip", *args], check=True, capture_output=True, timeout=IP_TIMEOUT_S)


def _quietly(*args: str) -> None:
    """Run ``ip args``, ignoring a failure (cleanup of what may already be gone)."""
    with contextlib.suppress(subprocess.SubprocessError, OSError):
        ip(*args)


def new_tag() -> str:
    """A short tag unique to this process and call, for namespace and link names (≤ 8 chars)."""
    return f"{os.getpid() % 100000}x{next(_NUMBERS)}"


@dataclass(frozen=True)
class NetnsHost:
    """A network namespace of the test's own: a host with one link.

    Attributes:
        name: Namespace name.
        address: The namespace's address on its link.
        link: Its end of the veth pair (inside the namespace).
    """

    name: str
    address: str
    link: str

    def command(self, *argv: str) -> list[str]:
        """``argv`` run inside this namespace."""
        return ["ip", "netns", "exec", self.name, *argv]

    def set_link(self, up: bool) -> None:
        """Set this host's link up, or down (``ip link set <link> up|down`` inside it)."""
        ip("-n", self.name, "link", "set", self.link, "up" if up else "down")


@contextlib.contextmanager
def linked_to_this_host(host_side: str, address: str) -> Iterator[NetnsHost]:
    """A namespace linked to this host's own namespace by a veth pair.

    Args:
        host_side: This host's address on the link, with its prefix (e.g. ``198.18.0.1/30``).
        address: The namespace's address on the link (same prefix).
    """
    tag = new_tag()
    name, here, there = f"armplan-{tag}", f"apa{tag}", f"apb{tag}"
    prefix = host_side.split("/")[1]
    try:
        ip("netns", "add", name)
        ip("link", "add", here, "type", "veth", "peer", "name", there)
        ip("link", "set", there, "netns", name)
        ip("addr", "add", host_side, "dev", here)
        ip("link", "set", here, "up")
        ip("-n", name, "addr", "add", f"{address}/{prefix}", "dev", there)
        ip("-n", name, "link", "set", there, "up")
        ip("-n", name, "link", "set", "lo", "up")
        yield NetnsHost(name, address, there)
    finally:
        _quietly("link", "del", here)
        _quietly("netns", "del", name)


@contextlib.contextmanager
def star(roles: Sequence[str], subnet: str = "198.18.1") -> Iterator[dict[str, NetnsHost]]:
    """Namespaces on one LAN: a bridge in the first, every other linked to it by a veth pair.

    The first role's namespace holds the bridge and its address ``<subnet>.1``; the others get
    ``<subnet>.2``, ``.3``, ... on their end of a veth pair whose other end is a port of the
    bridge. Nothing is linked to this host's own namespace.

    Args:
        roles: Names of the hosts, the hub first (e.g. ``router``, ``worker-a``, ...).
        subnet: The first three bytes of the /24 they share.

    Yields:
        The hosts by role.
    """
    tag = new_tag()
    names = {role: f"armplan-{tag}-{i}" for i, role in enumerate(roles)}
    hub = names[roles[0]]
    try:
        for name in names.values():
            ip("netns", "add", name)
            ip("-n", name, "link", "set", "lo", "up")
        bridge = "br0"
        ip("-n", hub, "link", "add", bridge, "type", "bridge")
        ip("-n", hub, "addr", "add", f"{subnet}.1/24", "dev", bridge)
        ip("-n", hub, "link", "set", bridge, "up")
        hosts = {roles[0]: NetnsHost(hub, f"{subnet}.1", bridge)}
        for i, role in enumerate(roles[1:], start=2):
            port, there = f"app{tag}{i}", f"aph{tag}{i}"
            ip("-n", hub, "link", "add", port, "type", "veth", "peer", "name", there)
            ip("-n", hub, "link", "set", there, "netns", names[role])
            ip("-n", hub, "link", "set", port, "master", bridge)
            ip("-n", hub, "link", "set", port, "up")
            ip("-n", names[role], "addr", "add", f"{subnet}.{i}/24", "dev", there)
            ip("-n", names[role], "link", "set", there, "up")
            hosts[role] = NetnsHost(names[role], f"{subnet}.{i}", there)
        yield hosts
    finally:
        for name in names.values():
            _quietly("netns", "del", name)


def listens(pid: int, port: int) -> bool:
    """Whether a TCP socket listens on ``port`` in the network namespace of process ``pid``."""
    for table in ("tcp", "tcp6"):
        try:
            lines = Path(f"/proc/{pid}/net/{table}").read_text().splitlines()[1:]
        except OSError:
            return False
        for line in lines:
            cols = line.split()
            if cols[3] == LISTEN and int(cols[1].rsplit(":", 1)[1], 16) == port:
                return True
    return False


def wait_listening_in(proc: RunningProcess, port: int) -> None:
    """Wait until ``proc`` (run inside a namespace) listens on ``port`` there.

    Raises:
        RuntimeError: The process exited or took more than :data:`START_TIMEOUT_S`.
    """
    deadline = time.monotonic() + START_TIMEOUT_S
    while not listens(proc.pid, port):
        if proc.process.poll() is not None:
            raise RuntimeError(f"process exited ({proc.process.returncode}):\n{proc.log_text()}")
        if time.monotonic() > deadline:
            raise RuntimeError(f"process does not listen on {port}:\n{proc.log_text()}")
        time.sleep(0.05)
