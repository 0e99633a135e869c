"""Fixtures shared by the service test modules: a router and one worker per module.

Every process listens on a port chosen free at run time, with multicast scouting off, and is
stopped by its PID when its module ends. A module may define its own fixtures of these names.
"""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import pytest
from zenoh_fixtures import RunningProcess, router_command, running, serve_command

from clients import PlanClient
from service.ports import free_port


@pytest.fixture(scope="module")
def logs(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return tmp_path_factory.mktemp("zenoh-logs")


@pytest.fixture(scope="module")
def router(logs: Path) -> Iterator[RunningProcess]:
    port = free_port()
    with running(router_command(port), logs / "router.log", port) as proc:
        yield proc


@pytest.fixture(scope="module")
def service(router: RunningProcess, logs: Path) -> Iterator[RunningProcess]:
    """One worker connected to the router as a zenoh client."""
    args = ("--mode", "client", "--connect", router.listening, "--workers", "1")
    with running(serve_command(*args), logs / "service.log") as proc:
        yield proc


@pytest.fixture(scope="module")
def client(router: RunningProcess, service: RunningProcess) -> Iterator[PlanClient]:
    with PlanClient(router.listening, timeout=60.0) as plan_client:
        if not plan_client.workers(1, timeout=60.0):
            raise RuntimeError(f"no worker appeared:\n{service.log_text()}")
        yield plan_client
