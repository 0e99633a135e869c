"""What the viewer puts in a meshcat scene, read back from an exported page."""

from __future__ import annotations

import io
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin
import pytest
from browser_fixtures import meshcat_server, scene_commands

import robots
from armplan.cli.main import main
from armplan.cli.view import ViewRequest, run_view
from armplan.viewer.meshcat_server import MeshcatServer
from armplan.viewer.motion import FRAME_RATE, TimedMotion
from armplan.viewer.scene import PlanArrays, clear_scene, draw_plan, export_html, plan_html
from planners import GradientPlanner, PlanResult, Problem, load_world
from planners.classic import ARM_GRADIENT, POINT_GRADIENT
from planners.sampling import arclength_indices, frame_indices

__all__ = ["meshcat_server"]

WORLD = load_world("sphereworld")
ARM = robots.load("two_link")
POINT = robots.load("point")
GOAL = WORLD.goals[1]


@pytest.fixture(scope="module")
def arm_plan() -> PlanResult:
    problem = Problem.create(ARM, WORLD, WORLD.theta_starts[3], GOAL[:2], ARM_GRADIENT[0])
    return GradientPlanner(ARM_GRADIENT[1]).plan(problem)


def _animation(commands: list[dict[str, Any]]) -> dict[str, Any]:
    (anim,) = [c for c in commands if c["type"] == "set_animation"]
    return anim


def _tracks(anim: dict[str, Any]) -> dict[str, dict[str, list[dict[str, Any]]]]:
    return {
        a["path"]: {t["name"]: t["keys"] for t in a["clip"]["tracks"]} for a in anim["animations"]
    }


def test_exported_page_animates_every_link_along_the_plan(
    arm_plan: PlanResult, tmp_path: Path
) -> None:
    page = export_html(tmp_path / "arm.html", ARM, WORLD, GOAL, arm_plan)
    commands = scene_commands(page.read_text())
    anim = _animation(commands)
    tracks = _tracks(anim)
    frames = arclength_indices(arm_plan.path, 240)
    visuals = [g.name for g in ARM.visual_model.geometryObjects]

    assert anim["options"] == {"play": True, "repetitions": 1}
    assert sorted(tracks) == sorted(f"/meshcat/armplan/robot/visuals/{v}" for v in visuals)
    data = ARM.model.createData()
    joint2 = ARM.model.getJointId("joint2")
    for index, key in ((frames[0], 0), (frames[-1], -1)):
        pin.forwardKinematics(ARM.model, data, arm_plan.path[index])
        position = tracks["/meshcat/armplan/robot/visuals/link2_0"][".position"][key]["value"]
        np.testing.assert_allclose(position, data.oMi[joint2].translation, atol=1e-6)
    for keys in tracks.values():
        assert len(keys[".position"]) == len(keys[".quaternion"]) == len(frames)


def test_exported_page_draws_world_goal_and_tool_path(arm_plan: PlanResult, tmp_path: Path) -> None:
    page = export_html(tmp_path / "arm.html", ARM, WORLD, GOAL, arm_plan)
    objects = {c["path"]: c for c in scene_commands(page.read_text()) if c["type"] == "set_object"}
    spheres = [p for p in objects if p.startswith("/meshcat/armplan/world/")]
    hollow = [i for i, s in enumerate(WORLD.spheres) if s.hollow]

    assert len(spheres) == len(WORLD.spheres) + len(hollow)  # a shell and a ring per hollow one
    for i in hollow:
        shell = objects[f"/meshcat/armplan/world/sphere_{i}/shell"]["object"]
        assert shell["materials"][0]["transparent"] and shell["materials"][0]["opacity"] < 0.5
    assert "/meshcat/armplan/goal" in objects
    line = objects["/meshcat/armplan/tool_path"]["object"]
    assert line["object"]["type"] == "Line"
    packed = line["geometries"][0]["data"]["attributes"]["position"]["array"].data
    points = np.frombuffer(packed, dtype=np.float32).reshape(-1, 3)
    np.testing.assert_allclose(points[:, :2], arm_plan.tool_path, atol=1e-5)


def test_draw_plan_takes_plain_arrays(meshcat_server: MeshcatServer) -> None:
    path = np.linspace([-7.5, 1.5], [-6.0, 1.0], 30)
    scene = draw_plan(meshcat_server.visualizer, POINT, WORLD, GOAL[:2], path)
    html = meshcat_server.visualizer.static_html()
    tracks = _tracks(_animation(scene_commands(html)))

    assert scene.robot is POINT
    (body,) = tracks.values()
    np.testing.assert_allclose(body[".position"][0]["value"], [-7.5, 1.5, 0.0], atol=1e-6)
    np.testing.assert_allclose(body[".position"][-1]["value"], [-6.0, 1.0, 0.0], atol=1e-6)


def _camera_positions(commands: list[dict[str, Any]]) -> list[dict[str, Any]]:
    return [
        c
        for c in commands
        if c["type"] == "set_property" and c["path"] == "/Cameras/default/rotated/<object>"
    ]


def test_a_cleared_scene_exports_the_next_plan_alone(
    meshcat_server: MeshcatServer, arm_plan: PlanResult
) -> None:
    vis = meshcat_server.visualizer
    draw_plan(vis, POINT, WORLD, GOAL[:2], np.linspace([-7.5, 1.5], [-6.0, 1.0], 30))
    draw_plan(vis, ARM, WORLD, GOAL, arm_plan)
    piled = scene_commands(vis.static_html())
    clear_scene(vis)
    draw_plan(vis, ARM, WORLD, GOAL, arm_plan)
    alone = scene_commands(vis.static_html())
    fresh = scene_commands(plan_html(ARM, WORLD, GOAL, arm_plan))  # a server of its own

    assert len(_camera_positions(piled)) >= 2  # meshcat keeps every property ever set
    assert len(_camera_positions(alone)) == 1
    assert [(c["type"], c["path"]) for c in alone] == [(c["type"], c["path"]) for c in fresh]
    assert _camera_positions(alone) == _camera_positions(fresh)


def test_plan_arrays_from_a_result_or_a_path(arm_plan: PlanResult) -> None:
    from_result = PlanArrays.create(ARM, arm_plan)
    from_path = PlanArrays.create(ARM, arm_plan.path)

    np.testing.assert_array_equal(from_result.tool_path[:, :2], arm_plan.tool_path)
    np.testing.assert_allclose(from_path.tool_path, from_result.tool_path, atol=1e-9)
    with pytest.raises(ValueError, match="shape"):
        PlanArrays.create(ARM, np.zeros((4, 3)))
    with pytest.raises(ValueError, match="non-finite"):
        PlanArrays.create(ARM, np.array([[0.0, np.nan]]))
    with pytest.raises(ValueError, match="tool_path"):
        PlanArrays.create(ARM, arm_plan.path, np.zeros((2, 2)))


def test_key_frames_keep_both_ends_and_follow_the_motion() -> None:
    fast_then_still = np.concatenate([np.linspace(0.0, 1.0, 11), np.ones(989)])[:, None]
    by_length = arclength_indices(fast_then_still, 11)
    by_step = frame_indices(len(fast_then_still), 11)

    assert by_length[0] == by_step[0] == 0 and by_length[-1] == by_step[-1] == 999
    assert list(by_length[:-1]) == list(range(10))  # the motion happens in the first 10 steps
    assert by_step[1] == 100
    assert list(arclength_indices(np.zeros((5, 2)), 3)) == [0, 2, 4]
    with pytest.raises(ValueError):
        frame_indices(0, 3)


def test_view_command_writes_the_page(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "view.html"
    start = ["--start", "0.77801106", "1.26855862"]
    code = main(["view", "--robot", "two_link", *start, "--goal", "8.25", "0", "--html", str(out)])
    printed = capsys.readouterr().out

    assert code == 0 and "converged" in printed and str(out) in printed
    assert len(_tracks(_animation(scene_commands(out.read_text())))) == 5


def test_view_command_rejects_a_bad_start(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "unused.html"
    bad = ["--start", "1", "2", "3", "--goal", "8", "0", "--html", str(out)]
    code = main(["view", "--robot", "two_link", *bad])

    assert code == 2 and "start must have 2 values" in capsys.readouterr().err
    assert not out.exists()


def test_view_serves_the_plan_and_prints_its_url() -> None:
    out = io.StringIO()
    request = ViewRequest("point", "potential", (-7.5, 1.5), (8.25, 0.0))
    view = run_view(request, None, serve=True, out=out, wait=False)

    assert view.result.potential[0] > view.result.potential[-1]
    assert "http://127.0.0.1:" in out.getvalue()
    assert view.problem.potential == POINT_GRADIENT[0]


SOLIDS_WORLD = {
    "spheres": [],
    "obstacles": [
        {
            "type": "box",
            "size": [0.3, 0.2, 0.1],
            "position": [0.5, -0.4, 0.05],
            "rpy": [0.0, 0.0, 0.4],
            "influence": 0.05,
        },
        {
            "type": "cylinder",
            "radius": 0.05,
            "length": 0.4,
            "position": [-0.4, 0.4, 0.2],
            "rpy": [0.3, -0.2, 0.0],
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


def _matrix(command: dict[str, Any]) -> np.ndarray:
    return np.asarray(command["matrix"], dtype=float).reshape(4, 4).T  # column-major


def test_exported_page_draws_posed_solids_and_scales_the_view(tmp_path: Path) -> None:
    from planners import World

    panda = robots.load("panda")
    world = World.from_dict(SOLIDS_WORLD)
    q = np.array([0.0, 0.2, 0.0, -1.8, 0.0, 2.0, 0.8])
    goal = panda.tool_position(q)
    page = export_html(tmp_path / "panda.html", panda, world, goal, q[None, :])
    commands = scene_commands(page.read_text())
    objects = {
        c["path"]: c["object"]["geometries"][0]
        for c in commands
        if c["type"] == "set_object" and c["object"].get("geometries")
    }
    transforms = {c["path"]: _matrix(c) for c in commands if c["type"] == "set_transform"}
    base = "/meshcat/armplan/world"
    for i, solid in enumerate(world.solids):
        pose = transforms[f"{base}/solid_{i}"]
        np.testing.assert_allclose(pose[:3, :3], solid.rotation, atol=1e-6)
        np.testing.assert_allclose(pose[:3, 3], solid.position, atol=1e-6)
        if solid.kind == "box":
            box = objects[f"{base}/solid_{i}/shape"]
            assert (box["type"], box["width"], box["height"], box["depth"]) == (
                "BoxGeometry",
                *solid.size,
            )
            continue
        radius, length = solid.size
        shaft = objects[f"{base}/solid_{i}/shaft"]
        assert (shaft["type"], shaft["radiusTop"], shaft["height"]) == (
            "CylinderGeometry",
            radius,
            length,
        )
        axis = (pose @ transforms[f"{base}/solid_{i}/shaft"])[:3, 1]  # a cylinder's axis is y
        np.testing.assert_allclose(axis, solid.rotation[:, 2], atol=1e-6)
        caps = [p for p in objects if p.startswith(f"{base}/solid_{i}/cap_")]
        assert len(caps) == (2 if solid.kind == "capsule" else 0)
    goal_radius = objects["/meshcat/armplan/goal"]["radius"]
    assert 0.005 < goal_radius < 0.1  # scaled to a metre-sized scene, not the 10 m world's 0.3
    (camera,) = [c for c in commands if c["path"] == "/Cameras/default/rotated/<object>"]
    assert 0.5 < float(np.linalg.norm(camera["value"])) < 5.0


def test_a_timed_motion_plays_at_its_own_time(meshcat_server: MeshcatServer) -> None:
    # a point robot moving 1.5 m in 2.5 s, faster at first: 30 frames a second of its own time
    times = np.array([0.0, 0.5, 2.5])
    positions = np.array([[-7.5, 1.5], [-6.5, 1.5], [-6.0, 1.0]])
    timed = TimedMotion(times, positions)
    path = np.linspace(positions[0], positions[-1], 30)
    draw_plan(meshcat_server.visualizer, POINT, WORLD, GOAL[:2], path, timed=timed)
    anim = _animation(scene_commands(meshcat_server.visualizer.static_html()))
    (body,) = _tracks(anim).values()
    keys = body[".position"]
    assert len(keys) == round(2.5 * FRAME_RATE) + 1
    (clip,) = {a["clip"]["fps"] for a in anim["animations"]}
    assert clip == FRAME_RATE  # frame k is at k / 30 s of the trajectory's time
    at_half = keys[round(0.5 * FRAME_RATE)]
    np.testing.assert_allclose(at_half["value"], [-6.5, 1.5, 0.0], atol=1e-6)
    np.testing.assert_allclose(keys[-1]["value"], [-6.0, 1.0, 0.0], atol=1e-6)
    with pytest.raises(ValueError, match="start at 0 and increase"):
        TimedMotion(np.array([0.0, 0.0]), positions[:2])
