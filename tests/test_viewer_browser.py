"""A real headless Chromium renders the live meshcat page and an exported page of a plan."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from browser_fixtures import (
    EMPTY_PIXELS_MAX,
    ROBOT_PIXELS_MIN,
    RobotPixels,
    meshcat_server,
    screenshot,
)

import robots
from armplan.viewer.meshcat_server import MeshcatServer
from armplan.viewer.scene import ROOT, draw_plan, export_html
from planners import GradientPlanner, PlanResult, Problem, load_world
from planners.classic import ARM_GRADIENT

__all__ = ["meshcat_server"]

WORLD = load_world("sphereworld")
ARM = robots.load("two_link")
GOAL = WORLD.goals[1]
CENTER_COLUMN = 400.0
"""The world's origin is seen at the middle column of the 800 px wide page."""
POINTING_RIGHT = np.array([0.0, 0.0])
"""Both links along +x: the arm lies right of the origin."""
POINTING_LEFT = np.array([np.pi, 0.0])
"""Both links along -x: the arm lies left of the origin."""


@pytest.fixture(scope="module")
def arm_plan() -> PlanResult:
    problem = Problem.create(ARM, WORLD, WORLD.theta_starts[0], GOAL[:2], ARM_GRADIENT[0])
    return GradientPlanner(ARM_GRADIENT[1]).plan(problem)


def _live(server: MeshcatServer, q: np.ndarray, out: Path) -> RobotPixels:
    draw_plan(server.visualizer, ARM, WORLD, GOAL, q[None, :], animate=False)
    return RobotPixels.of(screenshot(server.url, out))


def test_live_page_shows_the_robot_where_it_is(
    meshcat_server: MeshcatServer, tmp_path: Path
) -> None:
    right = _live(meshcat_server, POINTING_RIGHT, tmp_path / "right.png")
    left = _live(meshcat_server, POINTING_LEFT, tmp_path / "left.png")
    meshcat_server.visualizer[f"{ROOT}/robot"].delete()
    empty = RobotPixels.of(screenshot(meshcat_server.url, tmp_path / "empty.png"))

    assert empty.count <= EMPTY_PIXELS_MAX
    for shot in (right, left):
        assert shot.count >= ROBOT_PIXELS_MIN
        assert shot.link1.sum() > 0 and shot.link2.sum() > 0
    assert right.centroid_x() > CENTER_COLUMN > left.centroid_x()
    overlap = (right.mask & left.mask).sum()
    assert overlap < 0.1 * min(right.count, left.count)


def test_exported_page_plays_the_plan_from_file(arm_plan: PlanResult, tmp_path: Path) -> None:
    # The start is read from the same plan's page opened paused at its first frame, so that
    # it does not depend on how far the animation got before the screenshot on a busy machine.
    paused = export_html(tmp_path / "paused.html", ARM, WORLD, GOAL, arm_plan, play=False)
    page = export_html(tmp_path / "plan.html", ARM, WORLD, GOAL, arm_plan, duration=4.0)
    url = page.resolve().as_uri()
    start = RobotPixels.of(screenshot(paused.resolve().as_uri(), tmp_path / "start.png"))
    end = RobotPixels.of(screenshot(url, tmp_path / "end.png", budget_ms=7000))

    assert url.startswith("file://")
    assert start.count >= ROBOT_PIXELS_MIN and end.count >= ROBOT_PIXELS_MIN
    # Start 1 has link 2 folded back to the left; the plan ends at g2 = (8.25, 0), on the right.
    assert ARM.tool_position(arm_plan.path[0])[0] < 0.0 < ARM.tool_position(arm_plan.path[-1])[0]
    assert start.centroid_x() < CENTER_COLUMN < end.centroid_x()
    assert (start.mask ^ end.mask).sum() > 0.5 * max(start.count, end.count)
