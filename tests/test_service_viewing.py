"""Plans shown through the service (``visualize``) and by ``armplan plan --view`` / ``--html``.

A real service (zenoh on loopback ports, multicast off), real meshcat servers and a real headless
Chromium; every process a test starts is stopped by its PID. Each plan drawn by a worker has a
page of its own, read back from its address: the scene commands in it, and a screenshot.
"""

from __future__ import annotations

import json
import re
import signal
import subprocess
import time
import urllib.error
import urllib.request
from collections.abc import Iterator
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path
from typing import Any
from urllib.parse import urlsplit

import numpy as np
import pytest
from browser_fixtures import ROBOT_PIXELS_MIN, RobotPixels, scene_commands, screenshot
from zenoh_fixtures import (
    RunningProcess,
    children_of,
    cli_command,
    command_line,
    is_alive,
    plan_command,
    running,
    serve_command,
)

import planners
import robots
from armplan.viewer.scene import finite_prefix
from armplan.viewer.scene_pages import PageLimits
from clients import PlanClient
from service.keys import Keys
from service.planning import PlanExecutor
from service.ports import free_port, tcp_endpoint
from service.protocol import PlanResponse, schemas
from service.session import SessionSettings
from service.worker import Worker, new_worker_id
from service.worker_view import WorkerView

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
LEFT_REQUEST: dict[str, Any] = {**ARM_REQUEST, "start": WORLD.theta_starts[0].tolist()}
"""From start 1, link 2 folded back to the left of the origin, to g2."""
RIGHT_REQUEST: dict[str, Any] = {
    **ARM_REQUEST,
    "start": WORLD.theta_starts[2].tolist(),
    "goal": WORLD.goals[0, :2].tolist(),
}
"""From start 3, the arm right of the origin, to g1."""
CENTER_COLUMN = 400.0
"""The sphere world's origin is seen at the middle column of the 800 px wide page."""
START_BUDGET_MS = 200
"""A screenshot this early in a page's animation shows the plan's start."""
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
    return [
        pid
        for pid in children_of(worker_pid)
        if "armplan.viewer.meshcat_server" in command_line(pid)
    ]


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


@dataclass(frozen=True)
class Answer:
    """What an address answered: its HTTP status and body."""

    status: int
    body: str


def fetch(url: str) -> Answer:
    try:
        with urllib.request.urlopen(url, timeout=WAIT_S) as reply:
            return Answer(reply.status, reply.read().decode())
    except urllib.error.HTTPError as error:
        return Answer(error.code, error.read().decode())


def drawn_plan(url: str) -> tuple[np.ndarray, np.ndarray]:
    """The tool path [m] and goal [m] drawn on the page at ``url`` (served: 200)."""
    page = fetch(url)
    assert page.status == 200, page
    commands = scene_commands(page.body)
    (line,) = [
        c["object"]
        for c in commands
        if c["type"] == "set_object" and c["path"] == "/meshcat/armplan/tool_path"
    ]
    packed = line["geometries"][0]["data"]["attributes"]["position"]["array"].data
    (goal,) = [
        c["matrix"]
        for c in commands
        if c["type"] == "set_transform" and c["path"] == "/meshcat/armplan/goal"
    ]
    position = np.asarray(goal, dtype=float).reshape(4, 4).T[:3, 3]  # column-major
    return np.frombuffer(packed, dtype=np.float32).reshape(-1, 3), position


def assert_page_shows(url: str, reply: PlanResponse, request: dict[str, Any]) -> None:
    """The page at ``url`` draws exactly the plan of ``reply``: its tool path and goal."""
    tool_path, goal = drawn_plan(url)
    np.testing.assert_allclose(tool_path[:, :2], reply.array("tool_path"), rtol=0.0, atol=1e-5)
    np.testing.assert_allclose(goal[:2], request["goal"], rtol=0.0, atol=1e-9)


def pages_folder(log: str) -> Path:
    """The folder of a worker's pages, from its log line."""
    found = re.findall(r"kept [0-9.]+ s each, the last \d+ \(files in (\S+)\)", log)
    assert len(found) == 1, log
    return Path(found[0])


def test_visualize_gives_every_plan_a_page_of_its_own(
    logs: Path, expected: planners.PlanResult, tmp_path: Path
) -> None:
    port = free_port()
    args = ("--listen", tcp_endpoint(port), "--workers", "1")
    with running(serve_command(*args), logs / "visualize.log", port) as proc:
        with PlanClient(tcp_endpoint(port)) as client:
            assert client.workers(1, timeout=WAIT_S)
            (worker_pid,) = [h.pid for h in client.health()]
            plain = client.plan(ARM_REQUEST)
            assert (plain.viewer_url, plain.viewer_error, plain.viewer_ttl_s) == (None,) * 3
            assert meshcat_children(worker_pid) == []

            shown = client.plan({**ARM_REQUEST, "visualize": True})
            again = client.plan({**ARM_REQUEST, "visualize": True})
        assert_same_plan(shown, expected)
        assert shown.viewer_error is None and shown.viewer_url is not None
        assert again.viewer_url is not None and again.viewer_url != shown.viewer_url
        assert shown.viewer_ttl_s == again.viewer_ttl_s == PageLimits().ttl_s
        url, other = urlsplit(shown.viewer_url), urlsplit(again.viewer_url)
        assert (url.scheme, url.hostname) == ("http", "127.0.0.1")
        assert re.fullmatch(r"/scenes/[0-9a-f]{32}", url.path), url.path
        assert url.port == other.port  # one page server per worker
        (server_pid,) = meshcat_children(worker_pid)  # one meshcat server draws them all
        assert_page_shows(shown.viewer_url, shown, ARM_REQUEST)
        assert_shows_the_arm(RobotPixels.of(screenshot(shown.viewer_url, tmp_path / "a.png")))
        folder = pages_folder(proc.log_text())
        assert len(list(folder.iterdir())) == 2

        proc.signal(signal.SIGTERM)
        assert proc.wait() == 0, proc.log_text()
    assert wait_for_exit(server_pid), f"meshcat server {server_pid} outlived its worker"
    assert not is_alive(worker_pid)
    assert not folder.exists()
    with pytest.raises(urllib.error.URLError):
        urllib.request.urlopen(shown.viewer_url, timeout=WAIT_S)


def test_two_clients_on_one_worker_each_see_their_own_plan(
    service: RunningProcess, tmp_path: Path
) -> None:
    asked = ({**LEFT_REQUEST, "visualize": True}, {**RIGHT_REQUEST, "visualize": True})
    with PlanClient(endpoint(service)) as first, PlanClient(endpoint(service)) as second:
        assert first.workers(1, timeout=WAIT_S) and second.workers(1, timeout=WAIT_S)
        with ThreadPoolExecutor(2) as pool:  # both requests in flight at once
            left, right = pool.map(lambda c, r: c.plan(r), (first, second), asked)
        assert left.worker == right.worker
        assert left.viewer_url is not None and right.viewer_url is not None
        assert left.viewer_url != right.viewer_url
        assert not np.allclose(left.array("tool_path")[0], right.array("tool_path")[0])

        shots = {}
        for name, reply, request in (("left", left, LEFT_REQUEST), ("right", right, RIGHT_REQUEST)):
            assert reply.viewer_url is not None
            assert_page_shows(reply.viewer_url, reply, request)
            shots[name] = RobotPixels.of(
                screenshot(reply.viewer_url, tmp_path / f"{name}.png", budget_ms=START_BUDGET_MS)
            )
        # A later plan, drawn by the same worker, leaves the first pages as they were.
        later = first.plan({**ARM_REQUEST, "visualize": True})
    assert later.viewer_url not in (left.viewer_url, right.viewer_url)
    assert_page_shows(left.viewer_url, left, LEFT_REQUEST)
    assert_page_shows(right.viewer_url, right, RIGHT_REQUEST)
    again = RobotPixels.of(
        screenshot(left.viewer_url, tmp_path / "left-again.png", budget_ms=START_BUDGET_MS)
    )
    for shot in (shots["left"], shots["right"], again):
        assert shot.count >= ROBOT_PIXELS_MIN
    # Start 1 has link 2 left of the origin, start 3 right of it: each page its own start.
    assert shots["left"].centroid_x() < CENTER_COLUMN < shots["right"].centroid_x()
    assert again.centroid_x() < CENTER_COLUMN


def test_a_page_expires_after_the_scene_ttl(logs: Path) -> None:
    port = free_port()
    args = (
        "--listen",
        tcp_endpoint(port),
        "--workers",
        "1",
        "--scene-ttl",
        "1",
        "--max-scenes",
        "4",
    )
    with running(serve_command(*args), logs / "expiry.log", port) as proc:
        with PlanClient(tcp_endpoint(port)) as client:
            assert client.workers(1, timeout=WAIT_S)
            shown = client.plan({**ARM_REQUEST, "visualize": True})
        assert shown.viewer_url is not None and shown.viewer_ttl_s == 1.0
        deadline = time.monotonic() + WAIT_S
        while (answer := fetch(shown.viewer_url)).status == 200 and time.monotonic() < deadline:
            time.sleep(0.2)
        assert answer.status == 410, answer
        assert "<title>armplan: scene expired</title>" in answer.body
        scene = urlsplit(shown.viewer_url).path.rsplit("/", 1)[1]
        assert f"The scene {scene} was kept 1 s, or until 4 newer plans were drawn" in answer.body
        assert list(pages_folder(proc.log_text()).iterdir()) == []
        proc.signal(signal.SIGTERM)
        assert proc.wait() == 0, proc.log_text()


@pytest.mark.parametrize(
    ("option", "value", "message"),
    [
        ("--scene-ttl", "0", "scene TTL = 0.0 is not allowed (--scene-ttl); it must be a finite"),
        ("--scene-ttl", "nan", "scene TTL = nan is not allowed (--scene-ttl)"),
        ("--max-scenes", "0", "max scenes = 0 is not allowed (--max-scenes); it must be an"),
    ],
)
def test_serve_refuses_scene_limits_that_cannot_hold(option: str, value: str, message: str) -> None:
    command = cli_command("serve", "--listen", tcp_endpoint(free_port()), option, value)
    done = subprocess.run(command, capture_output=True, text=True, timeout=WAIT_S, check=False)
    assert done.returncode == 2, done.stderr
    assert message in done.stderr


def test_the_oldest_pages_expire_first(service: RunningProcess) -> None:
    settings = SessionSettings.for_client(connect=(endpoint(service),))
    keys = Keys("armplan_view_bound_test")
    view = WorkerView(limits=PageLimits(max_pages=1))
    executor = PlanExecutor(new_worker_id(), view)
    with (
        Worker(settings, keys, executor) as worker,
        PlanClient(endpoint(service), prefix=keys.prefix) as client,
    ):
        assert client.workers(1, timeout=WAIT_S) == [worker.worker_id]
        first = client.plan({**LEFT_REQUEST, "visualize": True})
        second = client.plan({**RIGHT_REQUEST, "visualize": True})
        assert first.viewer_url is not None and second.viewer_url is not None
        answer = fetch(first.viewer_url)
        assert answer.status == 410 and "This plan&#x27;s scene has expired" in answer.body
        assert_page_shows(second.viewer_url, second, RIGHT_REQUEST)
        server_pid, pages = view.server_pid, view.pages
        assert server_pid is not None and pages is not None
    assert wait_for_exit(server_pid) and not pages.folder.exists()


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
    assert failed.viewer_url is None and failed.viewer_ttl_s is None
    assert failed.viewer_error is not None and "did not start" in failed.viewer_error
    assert_same_plan(after, expected)
    assert executor.view.server_pid is None and executor.view.pages is None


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
        servers = [
            p for p in children_of(proc.pid) if "armplan.viewer.meshcat_server" in command_line(p)
        ]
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
    assert "410 Gone" in response["viewer_url"]["description"]
    assert "--scene-ttl" in response["viewer_ttl_s"]["description"]
    assert "could not be drawn" in response["viewer_error"]["description"]
    required = found["response"].get("required", [])
    assert not {"viewer_url", "viewer_ttl_s", "viewer_error"} & set(required)
