"""``armplan demo`` over zenoh: the same table as in-process, rows from the service."""

from __future__ import annotations

import io
import socket

from rich.console import Console

from armplan.cli.demo import run_demo
from armplan.cli.demo_service import demo_endpoint, run_service_demo
from service.ports import LOOPBACK, free_port, port_is_free, tcp_endpoint


def recording_console() -> tuple[Console, io.StringIO]:
    text = io.StringIO()
    return Console(file=text, width=200, color_system=None), text


def test_demo_over_zenoh_prints_the_in_process_table() -> None:
    (remote_console, remote_text), (local_console, local_text) = (
        recording_console(),
        recording_console(),
    )
    remote = run_service_demo(remote_console, endpoint=tcp_endpoint(free_port()), workers=2)
    local = run_demo(local_console)
    assert [sc for sc, _ in remote] == [sc for sc, _ in local]
    for (_, reply), (_, result) in zip(remote, local, strict=True):
        assert (reply.status, reply.steps, reply.reason) == (
            result.status,
            result.steps,
            result.reason,
        )
        assert (reply.final_distance, reply.min_clearance) == (
            result.final_distance,
            result.min_clearance,
        )
    assert len({reply.worker for _, reply in remote}) == 2
    assert remote_text.getvalue() == local_text.getvalue()
    assert "armplan demo: classic sphere world" in remote_text.getvalue()


def test_demo_endpoint_moves_off_a_busy_port() -> None:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as busy:
        busy.bind((LOOPBACK, 0))
        busy.listen()
        taken = int(busy.getsockname()[1])
        moved = demo_endpoint(taken)
        assert moved != tcp_endpoint(taken)
        assert port_is_free(int(moved.rsplit(":", 1)[1]))
    assert demo_endpoint(taken) == tcp_endpoint(taken)
