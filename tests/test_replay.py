"""Replay bundles: armplan plan --save over real zenoh, armplan replay, and what it reports."""

from __future__ import annotations

import hashlib
import json
import subprocess
from pathlib import Path
from typing import Any

import pytest
from zenoh_fixtures import RunningProcess, cli_command

import robots
from armplan.replay import load_bundle, save_bundle
from armplan.replay.compare import Verdict, replay
from service.planning import PlanExecutor

REQUEST = {"robot": "two_link", "planner": "potential", "start": [2.35, 1.27], "goal": [8.25, 0.0]}
"""A classic two-link plan in the shipped sphere world."""
WORLD_FILE = Path(__file__).resolve().parent.parent / "planners" / "worlds" / "sphereworld.json"


def run(*args: str, stdin: str | None = None) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        cli_command(*args), input=stdin, capture_output=True, text=True, timeout=120, check=False
    )


@pytest.fixture(scope="module")
def saved(
    router: RunningProcess, service: RunningProcess, tmp_path_factory: pytest.TempPathFactory
) -> Path:
    path: Path = tmp_path_factory.mktemp("bundles") / "plan.json"
    done = run(
        "plan", "--connect", router.listening, "--request", "-", "--save", str(path),
        stdin=json.dumps(REQUEST),
    )  # fmt: skip
    assert done.returncode == 0, done.stderr
    assert f"saved the replay bundle {path}" in done.stdout
    return path


def sha256(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def test_the_bundle_holds_request_reply_versions_and_every_file_hash(saved: Path) -> None:
    data = json.loads(saved.read_text())
    assert data["format"] == "armplan-replay/1"
    assert data["request"] == {**REQUEST, "provenance": True}
    reply = data["reply"]
    assert reply["status"] == "converged" and reply["worker"] != "in-process"
    versions = reply["provenance"]["versions"]
    for name in ("armplan", "pin", "coal", "osqp", "eclipse-zenoh", "numpy"):
        assert versions[name] not in ("", "absent"), name
    files = {(f["role"], Path(f["path"]).name): f for f in reply["provenance"]["files"]}
    arm = robots.load("two_link")
    assert files[("urdf", "two_link.urdf")]["sha256"] == sha256(Path(arm.urdf))
    meshes = {Path(str(g.meshPath)).name for g in arm.collision_model.geometryObjects}
    assert meshes and all(("mesh", m) in files for m in meshes)
    for (role, _), f in files.items():
        if role == "mesh":
            assert f["sha256"] == sha256(Path(f["path"]))
    assert files[("world", "sphereworld.json")]["sha256"] == sha256(WORLD_FILE)


def test_replaying_the_bundle_is_identical(saved: Path) -> None:
    done = run("replay", str(saved))
    assert done.returncode == 0, done.stderr
    assert done.stdout.splitlines() == [
        f"replay of {saved}: identical: converged in "
        f"{json.loads(saved.read_text())['reply']['steps']} steps",
        "  versions and file hashes unchanged",
    ]


def test_a_changed_sphere_changes_the_world_hash_and_the_path(saved: Path, tmp_path: Path) -> None:
    data = json.loads(saved.read_text())
    data["reply"]["provenance"]["world"]["spheres"][1]["radius"] = 3.3
    edited = tmp_path / "edited.json"
    edited.write_text(json.dumps(data))
    done = run("replay", str(edited), "--json")
    assert done.returncode == 1, done.stderr
    report = json.loads(done.stdout)
    assert report["verdict"] == "different" and report["world_changed"]
    assert any(line.startswith("the bundle's world: ") for line in report["changed_files"])
    first = report["first_difference"]
    before, now = data["reply"]["path"], report_path(edited)
    assert first is not None and 0 < first <= min(len(before), len(now))
    assert before[:first] == now[:first]
    assert first == min(len(before), len(now)) or before[first] != now[first]


def report_path(bundle: Path) -> list[list[float | None]]:
    return [list(p) for p in replay(load_bundle(bundle)).reply.path]


def bundle_of(tmp_path: Path, request: dict[str, Any]) -> Path:
    executor = PlanExecutor("replay-test")
    asked = {**request, "provenance": True}
    reply = executor.plan(json.dumps(asked).encode())
    return save_bundle(tmp_path / "bundle.json", asked, reply)


def test_a_panda_plan_with_its_trajectory_replays_identically(tmp_path: Path) -> None:
    request = {
        "robot": "panda",
        "planner": "clfcbf",
        "start": [0.0, -0.6, 0.0, -2.2, 0.0, 1.6, 0.8],
        "goal": [0.45, 0.25, 0.35],
        "world": {
            "spheres": [],
            "obstacles": [
                {"type": "sphere", "position": [0.5, 0.12, 0.5], "radius": 0.08, "influence": 0.1}
            ],
        },
    }
    report = replay(load_bundle(bundle_of(tmp_path, request)))
    assert report.verdict is Verdict.IDENTICAL, report.reason
    assert report.reply.trajectory is not None
    assert report.changed_files == () and report.changed_versions == {}


def test_tiny_differences_are_within_the_tolerance_and_located(tmp_path: Path) -> None:
    path = bundle_of(tmp_path, REQUEST)
    data = json.loads(path.read_text())
    data["reply"]["path"][7][1] += 1e-12
    data["reply"]["provenance"]["versions"]["numpy"] = "0.0.1"
    path.write_text(json.dumps(data))
    report = replay(load_bundle(path))
    assert report.verdict is Verdict.WITHIN_TOLERANCE
    assert report.first_difference == 7 and 0 < report.largest_difference <= 1e-9
    assert report.changed_versions == {"numpy": ("0.0.1", report_versions_numpy())}
    assert replay(load_bundle(path), tolerance=1e-13).verdict is Verdict.DIFFERENT


def report_versions_numpy() -> str:
    import numpy

    return numpy.__version__


def test_a_changed_file_hash_is_reported(tmp_path: Path) -> None:
    path = bundle_of(tmp_path, REQUEST)
    data = json.loads(path.read_text())
    urdf = next(f for f in data["reply"]["provenance"]["files"] if f["role"] == "urdf")
    urdf["sha256"] = "0" * 64
    path.write_text(json.dumps(data))
    report = replay(load_bundle(path))
    assert report.verdict is Verdict.IDENTICAL
    assert report.changed_files == (f"urdf {urdf['path']}: 000000000000 → {urdf_hash()[:12]}",)


def urdf_hash() -> str:
    return sha256(Path(robots.load("two_link").urdf))


def test_a_file_that_is_not_a_bundle_is_a_usage_error(tmp_path: Path) -> None:
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps({"format": "other"}))
    done = run("replay", str(bad))
    assert done.returncode == 2 and done.stdout == ""
    assert done.stderr.startswith(f"armplan replay: {bad}: not an armplan-replay/1 bundle")
