"""First requests and their answers: what body protection keeps clear, starts on a surface,
unreachable goals, and ``armplan view``'s refusals and default.

The service runs over real zenoh on loopback (a router and one worker, which also allows the
URDF files of a folder of this module); ``armplan`` runs as a subprocess.
"""

from __future__ import annotations

import json
import re
import subprocess
from collections.abc import Iterator
from pathlib import Path
from typing import Any, Final

import numpy as np
import pytest
from zenoh_fixtures import RunningProcess, cli_command, plan_command, running, serve_command

import planners
import robots
from clients import PlanClient, PlanError
from service.protocol import ErrorCode, PlanResponse

WORLD = planners.load_world("sphereworld")
POINT = robots.load("point")
TIMEOUT_S: Final = 120.0
"""Most time a command of this module may take [s]."""
VIEW_TIMEOUT_S: Final = 60.0
"""Most time ``armplan view`` may take to plan and end [s]."""

POINT_BODY: Final = {
    "robot": "point",
    "planner": "potential",
    "start": [-7.5, 1.5],
    "goal": [8.25, 0],
    "protect": "body",
}
"""The request whose plan went 2.57 m inside sphere 1 when the point robot had no body."""
ON_THE_WALL: Final = (
    "start is in collision: sphere 0 (signed distance 0 m <= 0); choose a start in free "
    "space (signed distance > 0)"
)
"""The service's message for the two-link start [3.75, 0], its tool on the hollow wall."""


@pytest.fixture(scope="module")
def urdf_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A folder holding ``bare.urdf``: the point robot without its collision geometry."""
    folder = tmp_path_factory.mktemp("bare-urdf")
    text = (robots.URDF_DIR / "point_robot.urdf").read_text()
    bare = re.sub(r"<collision>.*?</collision>", "", text, flags=re.S)
    assert "<collision>" not in bare
    (folder / "bare.urdf").write_text(bare)
    return folder


@pytest.fixture(scope="module")
def service(router: RunningProcess, logs: Path, urdf_dir: Path) -> Iterator[RunningProcess]:
    """One worker connected to the router, allowing the URDF files of ``urdf_dir``."""
    args = ("--mode", "client", "--connect", router.listening, "--workers", "1")
    with running(serve_command(*args, "--allow-urdf", str(urdf_dir)), logs / "service.log") as proc:
        yield proc


def _refusal(client: PlanClient, request: dict[str, Any]) -> PlanError:
    with pytest.raises(PlanError) as caught:
        client.plan(request)
    return caught.value


def _run(command: list[str], stdin: str | None = None) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        command, input=stdin, capture_output=True, text=True, timeout=TIMEOUT_S, check=False
    )


# 1. Body protection always protects something.


def test_the_point_robots_body_is_its_point_with_the_tools_distances() -> None:
    body = planners.Problem.create(POINT, WORLD, [-7.5, 1.5], [8.25, 0.0], protect="body")
    rows = body.protection
    obstacle = [int(rows.label(r).rsplit(" ", 1)[1]) for r in range(rows.n_rows)]
    rng = np.random.default_rng(7)
    configurations = [*rng.uniform(-11.5, 11.5, (400, 2)), [3.75, 3.0], [10.0, 0.0], [0, -6.5]]
    inside = outside = 0

    assert POINT.info().collision_bodies == ("tool_0",)
    assert sorted(obstacle) == list(range(len(WORLD.spheres)))  # filled and hollow alike
    for q in configurations:
        state = POINT.kinematics(np.asarray(q, dtype=float))
        tool = WORLD.clearance(state.position).distance
        got = rows.barrier(state).distance
        np.testing.assert_allclose(got, tool[obstacle], rtol=0.0, atol=1e-12)
        inside += int(np.any(got[1:] < 0.0))
        outside += int(got[obstacle.index(0)] < 0.0)
    assert inside > 10 and outside > 10  # both kinds of spheres were entered


def test_body_protection_keeps_the_point_robot_out_of_the_spheres(client: PlanClient) -> None:
    body = client.plan(POINT_BODY)
    tool = client.plan({**POINT_BODY, "protect": "tool"})

    assert body.status is planners.Status.CONVERGED and body.steps == tool.steps == 609
    assert body.min_clearance == tool.min_clearance
    assert body.min_clearance is not None and body.min_clearance > 0.3
    np.testing.assert_array_equal(body.array("path"), tool.array("path"))


def test_body_protection_is_refused_for_a_robot_without_collision_geometry(
    client: PlanClient, urdf_dir: Path
) -> None:
    bare = {"urdf": str(urdf_dir / "bare.urdf"), "tool_frame": "tool", "task_dim": 2}
    error = _refusal(client, {**POINT_BODY, "robot": bare})
    robot = robots.load_urdf(urdf_dir / "bare.urdf", "tool", task_dim=2)

    assert (error.code, error.field, error.allowed) == (
        ErrorCode.INVALID_REQUEST,
        "protect",
        ["tool"],
    )
    assert error.detail.message == (
        "protect = 'body' is not allowed: robot 'urdf:bare' has no collision geometry, so "
        "nothing would be kept clear; choose one of: tool"
    )
    with pytest.raises(planners.NoCollisionBodiesError) as caught:
        planners.Problem.create(robot, WORLD, [-7.5, 1.5], [8.25, 0.0], protect="body")
    assert str(caught.value) == error.detail.message.replace("urdf:bare", "bare")
    assert (caught.value.field, caught.value.choices) == ("protect", ("tool",))


def test_a_spatial_robot_without_collision_geometry_protects_its_tool_by_default(
    client: PlanClient, urdf_dir: Path
) -> None:
    bare = {"urdf": str(urdf_dir / "bare.urdf"), "tool_frame": "tool", "task_dim": 3}
    request = {"robot": bare, "planner": "potential", "start": [-7.5, 1.5], "goal": [8.25, 0, 0]}
    reply = client.plan(request)
    spatial = robots.load_urdf(urdf_dir / "bare.urdf", "tool", task_dim=3)

    assert spatial.default_protect == "tool"
    assert reply.status is planners.Status.CONVERGED
    assert reply.min_clearance is not None and reply.min_clearance > 0.3


# 2. A start on an obstacle's surface is a start in collision.


@pytest.mark.parametrize("planner", ["potential", "clfcbf"])
def test_a_start_on_the_wall_is_refused_as_in_collision(client: PlanClient, planner: str) -> None:
    request = {"robot": "two_link", "planner": planner, "start": [3.75, 0], "goal": [8.25, 0]}
    error = _refusal(client, request)

    assert (error.code, error.field) == (ErrorCode.START_IN_COLLISION, "start")
    assert error.detail.message == ON_THE_WALL


def test_a_start_on_a_filled_sphere_names_the_sphere_and_the_body(client: PlanClient) -> None:
    on_sphere_1 = {**POINT_BODY, "start": [3.75, 3.0]}
    by_tool = _refusal(client, {**on_sphere_1, "protect": "tool"})
    by_body = _refusal(client, on_sphere_1)

    assert by_tool.code is by_body.code is ErrorCode.START_IN_COLLISION
    assert by_tool.detail.message.startswith("start is in collision: sphere 1 (signed distance 0 m")
    assert by_body.detail.message.startswith(
        "start is in collision: tool_0 / sphere 1 (signed distance 0 m"
    )


def test_a_start_just_off_the_wall_is_planned(client: PlanClient) -> None:
    reply = client.plan(
        {"robot": "point", "planner": "potential", "start": [9.999, 0], "goal": [8.25, 0]}
    )

    assert reply.clearance[0] == pytest.approx(0.001, abs=1e-9)  # d > 0: planned, not refused
    assert reply.steps >= 1 and reply.warnings == []


# 3. An unreachable goal is said to be.


@pytest.mark.parametrize(
    ("goal", "warning"),
    [
        ([3.75, 0], "goal [3.75, 0] is inside sphere 1 (d = -3 m): no plan can reach it"),
        (
            [20, 0],
            "goal [20, 0] is outside the enclosing sphere 0 (d = -10 m): no plan can reach it",
        ),
        ([3.75, 3], "goal [3.75, 3] is on the surface of sphere 1 (d = 0 m): no plan can reach it"),
    ],
)
def test_a_goal_that_cannot_be_reached_is_warned_about(
    client: PlanClient, goal: list[float], warning: str
) -> None:
    reply = client.plan(
        {"robot": "point", "planner": "potential", "start": [-7.5, 1.5], "goal": goal}
    )

    assert reply.warnings == [warning]
    assert reply.status is not planners.Status.CONVERGED


def test_a_reachable_goal_has_no_warnings_and_the_schema_documents_them(
    client: PlanClient,
) -> None:
    reply = client.plan({**POINT_BODY, "protect": "tool"})
    field = PlanResponse.model_json_schema()["properties"]["warnings"]

    assert reply.warnings == []
    assert field["type"] == "array" and field["items"] == {"type": "string"}
    assert "no plan can reach it" in field["description"]


def test_plan_command_prints_each_warning_on_its_own_line(
    router: RunningProcess, client: PlanClient
) -> None:
    """``client`` waits for the worker to be up."""
    request = {"robot": "point", "planner": "potential", "start": [-7.5, 1.5], "goal": [20, 0]}
    done = _run(plan_command("--connect", router.listening, "--request", "-"), json.dumps(request))
    lines = done.stdout.splitlines()

    assert done.returncode == 0, done.stderr
    assert lines[-1] == (
        "  warning: goal [20, 0] is outside the enclosing sphere 0 (d = -10 m): no plan can "
        "reach it"
    )


# 4. ``armplan view`` refuses a start in collision as the service does.


def _view(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        cli_command("view", *args),
        capture_output=True,
        text=True,
        timeout=VIEW_TIMEOUT_S,
        check=False,
    )


@pytest.mark.parametrize(("robot", "start"), [("two_link", ["3.75", "0"]), ("point", ["0", "-5"])])
def test_view_refuses_a_start_in_collision_with_the_services_message(
    client: PlanClient, tmp_path: Path, robot: str, start: list[str]
) -> None:
    page = tmp_path / "never.html"
    request = {"robot": robot, "planner": "potential", "start": [float(v) for v in start]}
    service = _refusal(client, {**request, "goal": [8.25, 0]})
    done = _view("--robot", robot, "--start", *start, "--goal", "8.25", "0", "--html", str(page))

    assert done.returncode == 1
    assert done.stderr == (
        f"armplan view: error start_in_collision (field start): {service.detail.message}\n"
    )
    assert done.stdout == "" and not page.exists()


# 7. ``armplan view`` without --view or --html ends.


def test_view_without_view_or_html_prints_the_summary_and_ends() -> None:
    done = _view("--robot", "point", "--start", "-7.5", "1.5", "--goal", "8.25", "0")
    lines = done.stdout.splitlines()

    assert done.returncode == 0, done.stderr
    assert lines[0].startswith("point / potential: converged after ")
    assert lines[-1] == (
        "not shown: add --view to serve it in meshcat (until Ctrl-C) or --html FILE to write a page"
    )


def test_view_help_says_what_happens_without_view_or_html() -> None:
    done = _view("--help")
    text = " ".join(done.stdout.split())

    assert done.returncode == 0
    assert "with neither, the summary is printed and the command ends" in text
    assert "(without --view or --html: summary only)" in text
