"""The self-test: it passes on this installation, and names the check a corrupted file breaks."""

from __future__ import annotations

import json
import shutil
import subprocess
from pathlib import Path

import pytest
from zenoh_fixtures import cli_command

import robots
from armplan.selftest import (
    CLASSIC_FINAL_DISTANCE,
    CLASSIC_STEPS,
    DISTRIBUTIONS,
    run_selftest,
    two_link_jacobian,
)
from clients import PlanClient
from service.planning import PlanExecutor

NAMES = ["two_link_jacobian", "body_gradient", "clfcbf_kkt", "classic_scenario"]
PINNED = Path(__file__).resolve().parent / "data" / "classic_plans.json"


def corrupted_two_link(tmp_path: Path, length: str = "5.2") -> Path:
    """A copy of the two-link URDF (with its meshes) whose second joint sits ``length`` m out."""
    folder = tmp_path / "urdf"
    shutil.copytree(robots.URDF_DIR, folder)
    urdf = folder / "two_link.urdf"
    text = urdf.read_text()
    assert text.count('<origin xyz="5 0 0" rpy="0 0 0"/>') == 2  # elbow, then the tool
    urdf.write_text(
        text.replace(
            '<origin xyz="5 0 0" rpy="0 0 0"/>', f'<origin xyz="{length} 0 0" rpy="0 0 0"/>'
        )
    )
    return urdf


def test_every_check_passes_on_this_installation() -> None:
    report = run_selftest()
    assert report.passed and report.failed == ()
    assert [c.name for c in report.checks] == NAMES
    for check in report.checks:
        assert check.passed, check
        numbers = dict(check.numbers)
        tolerance = numbers.pop("tolerance")
        errors = [
            v for k, v in numbers.items() if "error" in k or k in ("stationarity", "feasibility")
        ]
        assert errors and all(0.0 <= e <= tolerance for e in errors), check


def test_a_corrupted_link_length_fails_the_jacobian_check_by_name(tmp_path: Path) -> None:
    report = run_selftest(two_link_urdf=corrupted_two_link(tmp_path))
    assert not report.passed
    assert report.failed == ("two_link_jacobian",)
    failed = report.checks[0]
    assert failed.numbers["max_error"] > 0.1  # a 0.2 m longer first link: ~0.2 m/rad off
    assert "largest difference from the closed form" in failed.detail


def test_the_same_file_with_its_own_length_passes(tmp_path: Path) -> None:
    assert two_link_jacobian(corrupted_two_link(tmp_path, "5")).passed


def test_a_check_that_cannot_run_fails_and_says_why(tmp_path: Path) -> None:
    report = run_selftest(two_link_urdf=tmp_path / "missing.urdf")
    assert report.failed == ("two_link_jacobian",)
    assert report.checks[0].detail.startswith("the check could not run: RobotDataError")


def test_the_known_classic_result_is_the_pinned_plan() -> None:
    plans = json.loads(PINNED.read_text())["plans"]
    pinned = next(
        p for p in plans
        if (p["robot"], p["planner"], p["start"], p["goal"]) == ("point", "potential", 0, 1)
    )  # fmt: skip
    assert (pinned["status"], pinned["steps"]) == ("converged", CLASSIC_STEPS)
    assert pinned["final_distance"] == CLASSIC_FINAL_DISTANCE


def test_the_executor_answers_with_its_versions() -> None:
    reply = PlanExecutor("selftest-test").selftest()
    assert reply.passed and [c.name for c in reply.checks] == NAMES
    assert list(reply.versions) == list(DISTRIBUTIONS)
    assert reply.versions["armplan"] != "absent" and reply.worker == "selftest-test"


def test_every_worker_answers_its_selftest_over_zenoh(client: PlanClient) -> None:
    replies = client.selftest(timeout=30.0)
    assert len(replies) == 1
    assert replies[0].passed and [c.name for c in replies[0].checks] == NAMES
    assert replies[0].worker in client.workers(1, timeout=10.0)


@pytest.mark.parametrize("corrupt", [False, True], ids=["healthy", "corrupted"])
def test_the_command_exits_with_the_verdict(tmp_path: Path, corrupt: bool) -> None:
    args = ["--two-link-urdf", str(corrupted_two_link(tmp_path))] if corrupt else []
    done = subprocess.run(
        cli_command("selftest", *args), capture_output=True, text=True, timeout=120, check=False
    )
    assert done.returncode == (1 if corrupt else 0), done.stderr
    assert done.stderr == ""
    lines = done.stdout.splitlines()
    verdict = "FAILED (two_link_jacobian)" if corrupt else "passed"
    assert lines[0].startswith(f"selftest of this installation: {verdict} in ")
    assert [line.split()[1] for line in lines[1:5]] == NAMES
    assert lines[1].split()[0] == ("FAIL" if corrupt else "ok")
    assert all(line.split()[0] == "ok" for line in lines[2:5])
