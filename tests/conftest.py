"""Fixtures shared by the service test modules: a router and its workers per module.

Every process listens on a port chosen free at run time, with multicast scouting off, and is
stopped by its PID when its module ends. A module may set ``SERVICE_WORKERS`` (default 1), or
define its own fixtures of these names.
"""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import pytest
from zenoh_fixtures import RunningProcess, router_command, running, serve_command

from clients import PlanClient
from service.ports import free_port

SLOWEST_FIRST = (
    "test_service_viewing.py",
    "test_service_zenoh.py",
    "test_reliability_requests.py",
    "test_first_hour_cli.py",
    "test_soak_short.py",
    "test_replay.py",
    "test_progress.py",
    "test_service_signals.py",
    "test_cancel.py",
    "test_service_urdf.py",
    "test_filter_service.py",
    "test_docs_examples.py",
    "test_security_access.py",
    "test_rrt.py",
    "test_first_hour_answers.py",
    "test_figures.py",
    "test_reliability_load.py",
    "test_service_urdf_fuzz.py",
    "test_sampling_checks.py",
    "test_viewer_browser.py",
)
"""Test files that take longest (summed durations of a run), run first: the suite runs a file
per worker at a time (``--dist loadfile``), and long files started last would leave the other
core idle."""


def pytest_collection_modifyitems(items: list[pytest.Item]) -> None:
    """Order the files :data:`SLOWEST_FIRST`, the rest after them in their own order."""
    rank = {name: k for k, name in enumerate(SLOWEST_FIRST)}
    items.sort(key=lambda item: rank.get(item.path.name, len(rank)))


@pytest.fixture(scope="module")
def logs(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return tmp_path_factory.mktemp("zenoh-logs")


@pytest.fixture(scope="module")
def router(logs: Path) -> Iterator[RunningProcess]:
    port = free_port()
    with running(router_command(port), logs / "router.log", port) as proc:
        yield proc


def workers_of(request: pytest.FixtureRequest) -> int:
    """How many workers a module's service runs: its ``SERVICE_WORKERS``, else 1."""
    return int(getattr(request.module, "SERVICE_WORKERS", 1))


@pytest.fixture(scope="module")
def service(
    router: RunningProcess, logs: Path, request: pytest.FixtureRequest
) -> Iterator[RunningProcess]:
    """The module's workers (one unless it says), connected to the router as zenoh clients.

    Yielded once every worker registered, so that a test's own client (or ``armplan`` command
    with its short discovery wait) finds them.
    """
    count = workers_of(request)
    args = ("--mode", "client", "--connect", router.listening, "--workers", str(count))
    with running(serve_command(*args), logs / "service.log") as proc:
        with PlanClient(router.listening) as watcher:
            if len(watcher.workers(count, timeout=90.0)) < count:
                raise RuntimeError(f"{count} worker(s) did not appear:\n{proc.log_text()}")
        yield proc


@pytest.fixture(scope="module")
def client(
    router: RunningProcess, service: RunningProcess, request: pytest.FixtureRequest
) -> Iterator[PlanClient]:
    """A client of the module's service, once every one of its workers appeared."""
    count = workers_of(request)
    with PlanClient(router.listening, timeout=60.0) as plan_client:
        if len(plan_client.workers(count, timeout=90.0)) < count:
            raise RuntimeError(f"{count} worker(s) did not appear:\n{service.log_text()}")
        yield plan_client
