"""Plans shown through the service (``visualize``) and by ``armplan plan --view`` / ``--html``.

A real service (zenoh on loopback ports, multicast off), real meshcat servers and a real headless
Chromium; every process a test starts is stopped by its PID.
"""

from __future__ import annotations

import json
import signal
import subprocess
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any
from urllib.parse import urlsplit

import numpy as np
import pytest
from browser_fixtures import ROBOT_PIXELS_MIN, RobotPixels, screenshot
from zenoh_fixtures import (
    RunningProcess,
    children_of,
    command_line,
    is_alive,
    plan_command,
    running,
    serve_command,
)

import planners
import robots
from clients import PlanClient
from service.keys import Keys
from service.planning import PlanExecutor
from service.ports import free_port, tcp_endpoint
from service.protocol import PlanResponse, schemas
from service.session import SessionSettings
from service.worker import Worker, new_worker_id
from service.worker_view import WorkerView
from viewer.scene import finite_prefix

WORLD = planners.load_world("sphereworld")
ARM_REQUEST: dict[str, Any] = {
    "robot": "two_link",
    "planner": "clfcbf",
    "start": WORLD.theta_starts[1].tolist(),
    "goal": WORLD.goals[1, :2].tolist(),
    "world": "sphereworld",
    "potential": {"shape": "quadratic", "repulsive_weight": 1.0},
    "epsilon": 0.5,
    "nb_steps": 20,
}
"""A two-link plan of 20 points from start 2 to g2 (the arm's link colors are in the page)."""
WAIT_S = 60.0
"""Bound on the waits for a process to print a line or to exit [s]."""
LINK_PIXELS_MIN = 100
"""Each link of the drawn arm covers at least this many pixels of a screenshot."""
ARM_PIXELS_MAX = 20_000
"""The drawn arm covers at most this many pixels (meshcat's default blue background, shown
when nothing was drawn, covers most of the page)."""


def plan_in_process(request: dict[str, Any]) -> planners.PlanResult:
    problem = planners.Problem.create(
        robots.load(request["robot"]), WORLD, request["start"], request["goal"]
    )
    descent = planners.DescentParams(request["epsilon"], request["nb_steps"])
    return planners.ClfCbfPlanner(descent, planners.ClfCbfParams()).plan(problem)


def assert_same_plan(reply: PlanResponse, result: planners.PlanResult) -> None:
    assert (reply.status, reply.reason, reply.steps) == (result.status, result.reason, result.steps)
    np.testing.assert_allclose(reply.array("path"), result.path, rtol=0.0, atol=1e-9)
    np.testing.assert_allclose(reply.array("tool_path"), result.tool_path, rtol=0.0, atol=1e-9)


@pytest.fixture(scope="module")
def expected() -> planners.PlanResult:
    return plan_in_process(ARM_REQUEST)


@pytest.fixture(scope="module")
def logs(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return tmp_path_factory.mktemp("viewing-logs")


@pytest.fixture(scope="module")
def service(logs: Path) -> Iterator[RunningProcess]:
    """One worker behind the service's own peer session on a free loopback port."""
    port = free_port()
    args = ("--listen", tcp_endpoint(port), "--workers", "1")
    with running(serve_command(*args), logs / "service.log", port) as proc:
        yield proc


def endpoint(proc: RunningProcess) -> str:
    if proc.endpoint is None:
        raise RuntimeError("this process does not listen")
    return proc.endpoint


def meshcat_children(worker_pid: int) -> list[int]:
    """The meshcat servers that a worker process has started."""
    return [pid for pid in children_of(worker_pid) if "viewer.meshcat_server" in command_line(pid)]


def assert_shows_the_arm(pixels: RobotPixels) -> None:
    assert ROBOT_PIXELS_MIN <= pixels.count <= ARM_PIXELS_MAX, pixels.count
    assert min(pixels.link1.sum(), pixels.link2.sum()) >= LINK_PIXELS_MIN


def wait_for_exit(pid: int, timeout: float = WAIT_S) -> bool:
    deadline = time.monotonic() + timeout
    while is_alive(pid):
        if time.monotonic() > deadline:
            return False
        time.sleep(0.1)
    return True


def test_visualize_draws_in_the_workers_own_meshcat_scene(
    logs: Path, expected: planners.PlanResult, tmp_path: Path
) -> None:
    port = free_port()
    args = ("--listen", tcp_endpoint(port), "--workers", "1")
    with running(serve_command(*args), logs / "visualize.log", port) as proc:
        with PlanClient(tcp_endpoint(port)) as client:
            assert client.workers(1, timeout=WAIT_S)
            (worker_pid,) = [h.pid for h in client.health()]
            plain = client.plan(ARM_REQUEST)
            assert (plain.viewer_url, plain.viewer_error) == (None, None)
            assert meshcat_children(worker_pid) == []

            shown = client.plan({**ARM_REQUEST, "visualize": True})
            again = client.plan({**ARM_REQUEST, "visualize": True})
        assert_same_plan(shown, expected)
        assert shown.viewer_error is None and shown.viewer_url is not None
        url = urlsplit(shown.viewer_url)
        assert (url.scheme, url.hostname) == ("http", "127.0.0.1")
        assert again.viewer_url == shown.viewer_url  # one meshcat server per worker
        (server_pid,) = meshcat_children(worker_pid)
        assert_shows_the_arm(RobotPixels.of(screenshot(shown.viewer_url, tmp_path / "a.png")))

        proc.signal(signal.SIGTERM)
        assert proc.wait() == 0, proc.log_text()
    assert wait_for_exit(server_pid), f"meshcat server {server_pid} outlived its worker"
    assert not is_alive(worker_pid)


def test_a_drawing_failure_keeps_the_plan(
    service: RunningProcess, expected: planners.PlanResult
) -> None:
    # A meshcat server given no time to start: drawing fails for real, the plan must survive.
    settings = SessionSettings.for_client(connect=(endpoint(service),))
    keys = Keys("armplan_view_failure_test")
    executor = PlanExecutor(new_worker_id(), WorkerView(start_timeout=0.0))
    with (
        Worker(settings, keys, executor) as worker,
        PlanClient(endpoint(service), prefix=keys.prefix) as client,
    ):
        assert client.workers(1, timeout=WAIT_S) == [worker.worker_id]
        failed = client.plan({**ARM_REQUEST, "visualize": True})
        after = client.plan(ARM_REQUEST)
    assert_same_plan(failed, expected)
    assert failed.viewer_url is None
    assert failed.viewer_error is not None and "did not start" in failed.viewer_error
    assert_same_plan(after, expected)
    assert executor.view.server_pid is None


def test_plan_command_writes_an_html_page_that_shows_the_robot(
    service: RunningProcess, expected: planners.PlanResult, tmp_path: Path
) -> None:
    request, page = tmp_path / "request.json", tmp_path / "plan.html"
    request.write_text(json.dumps(ARM_REQUEST))
    done = subprocess.run(
        plan_command(
            "--connect", endpoint(service), "--request", str(request), "--html", str(page), "--json"
        ),
        capture_output=True,
        text=True,
        timeout=120,
        check=False,
    )
    assert done.returncode == 0, done.stderr
    assert_same_plan(PlanResponse.model_validate_json(done.stdout), expected)
    assert f"wrote {page}" in done.stderr
    assert_shows_the_arm(RobotPixels.of(screenshot(page.resolve().as_uri(), tmp_path / "p.png")))


def _wait_for_line(proc: RunningProcess, prefix: str) -> str:
    deadline = time.monotonic() + WAIT_S
    while time.monotonic() < deadline:
        for line in proc.log_text().splitlines():
            if line.startswith(prefix):
                return line
        if proc.process.poll() is not None:
            break
        time.sleep(0.1)
    raise AssertionError(f"no line starting with {prefix!r}:\n{proc.log_text()}")


def test_plan_command_serves_the_plan_until_sigterm(
    service: RunningProcess, expected: planners.PlanResult, tmp_path: Path
) -> None:
    request = tmp_path / "request.json"
    request.write_text(json.dumps(ARM_REQUEST))
    command = plan_command("--connect", endpoint(service), "--request", str(request), "--view")
    with running(command, tmp_path / "view.log") as proc:
        line = _wait_for_line(proc, "meshcat: ")
        url = line.split()[1]
        assert urlsplit(url).hostname == "127.0.0.1"
        servers = [p for p in children_of(proc.pid) if "viewer.meshcat_server" in command_line(p)]
        assert len(servers) == 1
        assert_shows_the_arm(RobotPixels.of(screenshot(url, tmp_path / "view.png")))
        proc.signal(signal.SIGTERM)
        assert proc.wait() == 0, proc.log_text()
    summary = proc.log_text().splitlines()[0]
    assert summary.startswith(f"{expected.status.value}: two_link / clfcbf")
    assert "stopping the meshcat server" in proc.log_text()
    assert wait_for_exit(servers[0])


def test_a_diverged_plan_is_shown_up_to_its_last_finite_point() -> None:
    path = np.array([[0.0, 0.0], [0.1, 0.2], [np.nan, 0.3], [0.4, 0.5]])
    tools = np.array([[10.0, 0.0], [9.9, 0.5], [np.nan, np.nan], [9.0, 1.0]])
    shown, shown_tools = finite_prefix(path, tools)
    np.testing.assert_array_equal(shown, path[:2])
    np.testing.assert_array_equal(shown_tools, tools[:2])
    with pytest.raises(ValueError, match="no finite point"):
        finite_prefix(path[2:3], tools[2:3])


def test_the_schema_documents_visualize_and_the_viewer_fields() -> None:
    found = schemas()
    assert "meshcat" in found["request"]["properties"]["visualize"]["description"]
    response = found["response"]["properties"]
    assert "127.0.0.1" in response["viewer_url"]["description"]
    assert "could not be drawn" in response["viewer_error"]["description"]
    assert "viewer_url" not in found["response"].get("required", [])
