"""Real arms through the service: a Panda among obstacles, and URDF robots given by path.

Real services (zenoh on loopback ports, multicast off) started as processes, one of them with
``--allow-urdf``; every process is stopped by its PID when its fixture ends.
"""

from __future__ import annotations

import os
import shutil
import subprocess
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from zenoh_fixtures import serve_command, serving

import planners
import robots
from clients import PlanClient, PlanError
from service.errors import ForbiddenError, InvalidUrdfError
from service.ports import free_port, tcp_endpoint
from service.protocol import ErrorCode, PlanResponse, UrdfRobotSpec
from service.urdf_robots import UrdfAccess, UrdfRobots

WORLD = planners.load_world("sphereworld")
TWO_LINK_URDF = robots.URDF_DIR / "two_link.urdf"
TWO_LINK = {"urdf": str(TWO_LINK_URDF), "tool_frame": "tool", "task_dim": 2}
"""The project's two-link arm, given by its URDF file."""
ARM_REQUEST: dict[str, Any] = {
    "planner": "clfcbf",
    "start": WORLD.theta_starts[1].tolist(),
    "goal": WORLD.goals[1, :2].tolist(),
    "world": "sphereworld",
    "epsilon": 0.5,
    "nb_steps": 20,
}
PANDA_START = [-0.9, 0.2, 0.0, -1.8, 0.0, 2.0, 0.8]
PANDA_GOAL_Q = [0.9, 0.2, 0.0, -1.8, 0.0, 2.0, 0.8]
BALL_WORLD = {
    "obstacles": [
        {"type": "sphere", "radius": 0.08, "position": [0.35, 0.0, 0.6], "influence": 0.1}
    ]
}
"""A ball between the Panda's start and goal (its links would pass through it unprotected)."""
WAIT_S = 60.0
"""Bound on the wait for a service's worker [s]."""


def assert_same_plan(reply: PlanResponse, result: planners.PlanResult) -> None:
    assert (reply.status, reply.reason, reply.steps) == (result.status, result.reason, result.steps)
    assert (reply.goal_reached, reply.failed_step) == (result.goal_reached, result.failed_step)
    for name in ("path", "tool_path", "potential", "clearance"):
        np.testing.assert_allclose(
            reply.array(name), getattr(result, name), rtol=0.0, atol=1e-9, err_msg=name
        )
    if result.slack is None:
        assert reply.slack is None
    else:
        np.testing.assert_allclose(
            np.array(reply.slack, dtype=float), result.slack, rtol=0.0, atol=1e-9
        )


@pytest.fixture(scope="module")
def two_link_plan() -> planners.PlanResult:
    """The in-process plan of :data:`ARM_REQUEST` with the registered two-link arm."""
    problem = planners.Problem.create(
        robots.load("two_link"), WORLD, ARM_REQUEST["start"], ARM_REQUEST["goal"]
    )
    descent = planners.DescentParams(ARM_REQUEST["epsilon"], ARM_REQUEST["nb_steps"])
    return planners.ClfCbfPlanner(descent, planners.ClfCbfParams()).plan(problem)


@dataclass(frozen=True)
class Files:
    """URDF files around an allowed folder.

    Attributes:
        allowed: A folder the service allows, holding symlinks and a malformed URDF.
        outside: A folder it does not allow, holding a copy of the project's URDF folder.
    """

    allowed: Path
    outside: Path


@pytest.fixture(scope="module")
def files(tmp_path_factory: pytest.TempPathFactory) -> Files:
    root = tmp_path_factory.mktemp("urdf")
    allowed, outside = root / "allowed", root / "outside"
    allowed.mkdir()
    shutil.copytree(robots.URDF_DIR, outside / "urdf")
    (allowed / "escape.urdf").symlink_to(outside / "urdf" / "two_link.urdf")
    (allowed / "inside.urdf").symlink_to(TWO_LINK_URDF)
    (allowed / "bad.urdf").write_text('<robot name="bad"><link name="a"/><joint')
    outside_mesh = f'filename="{outside}/urdf/meshes/link1.stl"'
    text = TWO_LINK_URDF.read_text().replace('filename="meshes/link1.stl"', outside_mesh)
    (allowed / "mesh_out.urdf").write_text(text)
    (allowed / "entity.urdf").write_text('<!DOCTYPE r [<!ENTITY e "x">]><robot name="&e;"/>')
    return Files(allowed, outside)


@pytest.fixture(scope="module")
def logs(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return tmp_path_factory.mktemp("urdf-logs")


@contextmanager
def _service(log: Path, *args: str) -> Iterator[PlanClient]:
    """A service started with ``args``, and a client that has seen its worker."""
    with serving(log, *args, wait_s=WAIT_S) as (_, client):
        yield client


@pytest.fixture(scope="module")
def plain(logs: Path) -> Iterator[PlanClient]:
    """A client of a service started without --allow-urdf."""
    with _service(logs / "plain.log") as client:
        yield client


@pytest.fixture(scope="module")
def urdf(logs: Path, files: Files) -> Iterator[PlanClient]:
    """A client of a service that allows the project's URDF folder and ``files.allowed``."""
    allow = ("--allow-urdf", str(robots.URDF_DIR), "--allow-urdf", str(files.allowed))
    with _service(logs / "urdf.log", *allow) as client:
        yield client


def test_panda_clfcbf_among_obstacles_equals_the_plan_in_process(plain: PlanClient) -> None:
    panda = robots.load("panda")
    goal = panda.tool_position(PANDA_GOAL_Q)
    reply = plain.plan(
        {
            "robot": "panda",
            "planner": "clfcbf",
            "start": PANDA_START,
            "goal": goal.tolist(),
            "world": BALL_WORLD,
            "protect": "body",
            "epsilon": 0.05,
            "nb_steps": 400,
        }
    )
    world = planners.World.from_dict({"spheres": [], **BALL_WORLD})
    problem = planners.Problem.create(
        panda, world, PANDA_START, goal, protect="body", margin=planners.SPATIAL_MARGIN
    )
    params = planners.DescentParams(
        0.05, 400, goal_tolerance=planners.SPATIAL_GOAL_TOLERANCE, stop_at_goal=True
    )
    result = planners.ClfCbfPlanner(params, planners.ClfCbfParams()).plan(problem)
    assert_same_plan(reply, result)
    assert reply.robot == "panda" and reply.goal_reached
    assert reply.min_clearance is not None and reply.min_clearance > 0.0


@pytest.mark.parametrize("path", ["project", "symlink inside"])
def test_urdf_robot_equals_the_in_process_two_link_plan(
    urdf: PlanClient, files: Files, two_link_plan: planners.PlanResult, path: str
) -> None:
    given = str(TWO_LINK_URDF) if path == "project" else str(files.allowed / "inside.urdf")
    reply = urdf.plan({**ARM_REQUEST, "robot": {**TWO_LINK, "urdf": given}})
    assert_same_plan(reply, two_link_plan)
    assert reply.robot == "urdf:" + Path(given).stem


Robot = Callable[[Files], dict[str, Any]]

ERRORS: dict[str, tuple[str, Robot, ErrorCode, str]] = {
    "not allowed": ("plain", lambda f: TWO_LINK, ErrorCode.FORBIDDEN, "robot.urdf"),
    "dot-dot": (
        "urdf",
        lambda f: {**TWO_LINK, "urdf": f"{f.allowed}/../outside/urdf/two_link.urdf"},
        ErrorCode.FORBIDDEN,
        "robot.urdf",
    ),
    "symlink out": (
        "urdf",
        lambda f: {**TWO_LINK, "urdf": str(f.allowed / "escape.urdf")},
        ErrorCode.FORBIDDEN,
        "robot.urdf",
    ),
    "package dir out": (
        "urdf",
        lambda f: {**TWO_LINK, "package_dirs": [str(f.outside)]},
        ErrorCode.FORBIDDEN,
        "robot.package_dirs[0]",
    ),
    "bad tool frame": (
        "urdf",
        lambda f: {**TWO_LINK, "tool_frame": "gripper"},
        ErrorCode.INVALID_REQUEST,
        "robot.tool_frame",
    ),
    "missing file": (
        "urdf",
        lambda f: {**TWO_LINK, "urdf": str(f.allowed / "none.urdf")},
        ErrorCode.INVALID_REQUEST,
        "robot.urdf",
    ),
    "malformed file": (
        "urdf",
        lambda f: {**TWO_LINK, "urdf": str(f.allowed / "bad.urdf")},
        ErrorCode.INVALID_REQUEST,
        "robot.urdf",
    ),
    "mesh out": (
        "urdf",
        lambda f: {**TWO_LINK, "urdf": str(f.allowed / "mesh_out.urdf")},
        ErrorCode.FORBIDDEN,
        "robot.urdf",
    ),
    "entity": (
        "urdf",
        lambda f: {**TWO_LINK, "urdf": str(f.allowed / "entity.urdf")},
        ErrorCode.INVALID_REQUEST,
        "robot.urdf",
    ),
    "relative path": (
        "urdf",
        lambda f: {**TWO_LINK, "urdf": "robots/urdf/two_link.urdf"},
        ErrorCode.INVALID_REQUEST,
        "robot.urdf",
    ),
}


@pytest.mark.parametrize("case", list(ERRORS))
def test_a_bad_urdf_request_gets_its_error_and_the_next_is_answered(
    request: pytest.FixtureRequest,
    files: Files,
    two_link_plan: planners.PlanResult,
    case: str,
) -> None:
    which, robot, code, field = ERRORS[case]
    client: PlanClient = request.getfixturevalue(which)
    with pytest.raises(PlanError) as caught:
        client.plan({**ARM_REQUEST, "robot": robot(files)})
    assert (caught.value.code, caught.value.field) == (code, field), str(caught.value)
    if code is ErrorCode.FORBIDDEN:
        assert "--allow-urdf" in str(caught.value)
    if field == "robot.tool_frame":
        assert caught.value.allowed is not None and "tool" in caught.value.allowed
    valid = TWO_LINK if which == "urdf" else "two_link"
    assert_same_plan(client.plan({**ARM_REQUEST, "robot": valid}), two_link_plan)


def test_urdf_robots_are_cached_by_file_time_and_frame(files: Files) -> None:
    folder = files.outside / "urdf"
    cache = UrdfRobots(UrdfAccess.create([folder]), size=2)
    spec = UrdfRobotSpec(urdf=str(folder / "two_link.urdf"), tool_frame="tool", task_dim=2)
    first = cache.get(spec)
    assert cache.get(spec) is first and len(cache) == 1
    other_frame = cache.get(spec.model_copy(update={"tool_frame": "link2"}))
    assert other_frame is not first and len(cache) == 2
    stat = (folder / "two_link.urdf").stat()
    os.utime(folder / "two_link.urdf", ns=(stat.st_atime_ns, stat.st_mtime_ns + 10**9))
    reloaded = cache.get(spec)
    assert reloaded is not first and len(cache) == 2  # the oldest entry was dropped
    assert reloaded.name == "urdf:two_link" and reloaded.task_dim == 2


def test_access_is_checked_on_resolved_paths(files: Files) -> None:
    access = UrdfAccess.create([files.allowed, files.allowed / ".", robots.URDF_DIR])
    assert access.folders == (files.allowed.resolve(), robots.URDF_DIR.resolve())
    assert access.check(str(files.allowed / "inside.urdf"), "robot.urdf") == TWO_LINK_URDF.resolve()
    with pytest.raises(ForbiddenError):
        access.check(str(files.allowed / "escape.urdf"), "robot.urdf")
    with pytest.raises(ForbiddenError):
        access.check(f"{robots.URDF_DIR}/../__init__.py", "robot.urdf")
    with pytest.raises(InvalidUrdfError):
        access.check(str(files.allowed) + "/a\0b.urdf", "robot.urdf")
    with pytest.raises(ForbiddenError, match="--allow-urdf"):
        UrdfAccess().check(str(TWO_LINK_URDF), "robot.urdf")
    with pytest.raises(ValueError, match="no such folder"):
        UrdfAccess.create([files.allowed / "none"])


def test_serve_refuses_an_allowed_folder_that_does_not_exist(files: Files) -> None:
    done = subprocess.run(
        serve_command("--listen", tcp_endpoint(free_port()), "--allow-urdf", "/nonexistent/urdf"),
        capture_output=True,
        text=True,
        timeout=60,
        check=False,
    )
    assert done.returncode == 2
    assert "--allow-urdf /nonexistent/urdf: no such folder" in done.stderr
