"""The camera of an exported page frames the robot and its obstacles, read back from the page.

Meshcat's camera orbits the page's origin, so a spatial view shifts the drawn scene and the
floor grid by ``-target`` and places the camera at ``position - target``. The checks undo that
shift and test, in the world frame, that every link along the path and every obstacle lies in
the camera's field, that the framed region fills a good part of it, and that the camera looks
down on the floor instead of along it.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin
import pytest
from browser_fixtures import scene_commands

import robots
from armplan.viewer.scene import CAMERA_POSITION, export_html
from planners import World, load_world

HALF_FOV_DEG = 37.5
"""Half of meshcat's vertical field of view (75°)."""
PANDA_WORLD = {
    "spheres": [],
    "obstacles": [
        {"type": "box", "size": [0.3, 0.2, 0.1], "position": [0.5, -0.4, 0.05], "influence": 0.05},
        {
            "type": "cylinder",
            "radius": 0.05,
            "length": 0.4,
            "position": [-0.4, 0.4, 0.2],
            "influence": 0.05,
        },
        {
            "type": "capsule",
            "radius": 0.05,
            "length": 0.3,
            "position": [-0.3, -0.5, 0.5],
            "rpy": [1.2, 0.0, 0.0],
            "influence": 0.05,
        },
    ],
}
Q0 = np.array([0.0, 0.2, 0.0, -1.8, 0.0, 2.0, 0.8])
Q1 = np.array([0.8, -0.3, 0.2, -2.2, 0.1, 1.6, 0.3])


def _matrix(command: dict[str, Any]) -> np.ndarray:
    return np.asarray(command["matrix"], dtype=float).reshape(4, 4).T  # column-major


def _from_camera_property(value: list[float]) -> np.ndarray:
    """The world-frame position of meshcat's rotated camera property ``[x, z, -y]``."""
    x, z, minus_y = value
    return np.array([x, -minus_y, z])


def _last(commands: list[dict[str, Any]], kind: str, path: str) -> dict[str, Any] | None:
    found = [c for c in commands if c["type"] == kind and c["path"] == path]
    return found[-1] if found else None


def _page(tmp_path: Path, robot: robots.Robot, world: World, path: np.ndarray) -> list[Any]:
    goal = robot.tool_position(path[-1])
    page = export_html(tmp_path / "page.html", robot, world, goal, path)
    return scene_commands(page.read_text())


def _camera(commands: list[dict[str, Any]]) -> tuple[np.ndarray, np.ndarray]:
    """The world target and camera position of a page (its scene shift undone)."""
    shift = _last(commands, "set_transform", "/meshcat")
    offset = np.zeros(3) if shift is None else _matrix(shift)[:3, 3]
    camera = _last(commands, "set_property", "/Cameras/default/rotated/<object>")
    assert camera is not None and camera["property"] == "position"
    target = -offset
    return target, target + _from_camera_property(camera["value"])


def _joint_origins(robot: robots.Robot, path: np.ndarray) -> np.ndarray:
    data = robot.model.createData()
    points = []
    for q in path:
        pin.forwardKinematics(robot.model, data, q)
        points += [np.asarray(m.translation) for m in data.oMi]
    return np.array(points)


def _bound(kind: str, size: tuple[float, ...]) -> float:
    """Radius of a ball around a solid's centre that holds it [m]."""
    if kind == "box":
        return 0.5 * float(np.linalg.norm(size))
    radius, length = size
    return float(np.hypot(radius, length / 2 + radius))


def _angle_to_axis(points: np.ndarray, eye: np.ndarray, target: np.ndarray) -> np.ndarray:
    """Angle [deg] between the view axis and the ray from the camera to each point."""
    axis = (target - eye) / np.linalg.norm(target - eye)
    rays = points - eye
    cos = rays @ axis / np.linalg.norm(rays, axis=1)
    return np.asarray(np.degrees(np.arccos(np.clip(cos, -1.0, 1.0))), dtype=float)


@pytest.fixture(scope="module")
def panda() -> robots.Robot:
    return robots.load("panda")


def test_the_panda_page_frames_the_robot_and_the_obstacles(
    tmp_path: Path, panda: robots.Robot
) -> None:
    world = World.from_dict(PANDA_WORLD)
    path = np.linspace(Q0, Q1, 20)
    commands = _page(tmp_path, panda, world, path)
    target, eye = _camera(commands)

    links = _joint_origins(panda, path)
    obstacles = [(np.asarray(s.position), _bound(s.kind, s.size)) for s in world.solids]
    low = np.vstack([links, *[c - r for c, r in obstacles]]).min(axis=0)
    high = np.vstack([links, *[c + r for c, r in obstacles]]).max(axis=0)
    # The target is the middle of the robot's and the obstacles' reach, not the robot's base.
    assert np.all(target > low) and np.all(target < high)
    assert np.linalg.norm(target) > 0.1

    # Everything is in the field, with a margin; and it fills a good part of it.
    angles = _angle_to_axis(
        np.vstack([links, *[c + r * np.eye(3) for c, r in obstacles]]), eye, target
    )
    assert angles.max() < HALF_FOV_DEG - 2.0, angles.max()
    assert angles.max() > 0.55 * HALF_FOV_DEG, angles.max()

    # The camera looks down on the floor grid (it was 28° above it, the grid edge-on).
    view = eye - target
    elevation = np.degrees(np.arcsin(view[2] / np.linalg.norm(view)))
    assert 45.0 < elevation < 60.0, elevation
    # The grid moves with the scene, so that it stays under the robot's base.
    grid = _last(commands, "set_transform", "/Grid")
    assert grid is not None
    np.testing.assert_allclose(_matrix(grid)[:3, 3], -target)


@pytest.mark.parametrize("which", ["enclosed", "sphereworld"])
def test_distant_obstacles_do_not_shrink_the_panda(
    tmp_path: Path, panda: robots.Robot, which: str
) -> None:
    # A hollow wall is seen through, and of the sphere world's 3 m ball beside the Panda only
    # its face toward the arm counts: the framing stays metre-sized.
    world = (
        World.from_dict(
            {**PANDA_WORLD, "spheres": [{"center": [0, 0], "radius": -10.0, "influence": 1.0}]}
        )
        if which == "enclosed"
        else load_world("sphereworld")
    )
    path = np.linspace(Q0, Q1, 20)
    target, eye = _camera(_page(tmp_path, panda, world, path))
    assert np.linalg.norm(eye - target) < 3.5  # metres: a metre-sized scene, not a 10 m one
    angles = _angle_to_axis(_joint_origins(panda, path), eye, target)
    assert HALF_FOV_DEG * 0.4 < angles.max() < HALF_FOV_DEG - 2.0, angles.max()


def test_the_planar_view_is_unchanged(tmp_path: Path) -> None:
    arm = robots.load("two_link")
    world = load_world("sphereworld")
    path = np.linspace(world.theta_starts[0], world.theta_starts[1], 10)
    target, eye = _camera(_page(tmp_path, arm, world, path))
    np.testing.assert_allclose(target, 0.0, atol=1e-12)
    np.testing.assert_allclose(eye, CAMERA_POSITION, rtol=1e-6)
