"""Loopback TCP ports: whether one is free, and a free one chosen by the kernel."""

from __future__ import annotations

import socket

LOOPBACK = "127.0.0.1"
"""The address every port here is about."""


def port_is_free(port: int) -> bool:
    """Whether nothing listens on ``port`` of the loopback address (checked by binding it)."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as sock:
        try:
            sock.bind((LOOPBACK, port))
        except OSError:
            return False
    return True


def free_port() -> int:
    """A loopback port that was free a moment ago (the kernel's choice)."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as sock:
        sock.bind((LOOPBACK, 0))
        return int(sock.getsockname()[1])


def tcp_endpoint(port: int) -> str:
    """The zenoh endpoint of ``port`` on the loopback address."""
    return f"tcp/{LOOPBACK}:{port}"
