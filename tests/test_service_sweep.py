"""Parameter sweeps over real zenoh on loopback: a router, one worker and the ``sweep`` key.

The processes listen on ports chosen free at run time, with multicast scouting off, and are
stopped by their PIDs when the module ends.
"""

from __future__ import annotations

import json
import subprocess
from pathlib import Path
from typing import Any

import pytest
from zenoh_fixtures import RunningProcess, cli_command

import planners
import robots
from clients import PlanClient, PlanError
from planners.sweep import SweepGrid, sweep
from service.protocol import MAX_SWEEP_CELLS, ErrorCode, SweepRequest, SweepResponse

WORLD = planners.load_world("sphereworld")

SWEEP: dict[str, Any] = {
    "robot": "point",
    "world": "sphereworld",
    "shape": ["conic", "quadratic"],
    "repulsive_weight": [0.1, 50.0],
    "epsilon": [0.01, 0.02],
    "nb_steps": 1000,
}
"""Eight parameter cells of the point robot's gradient planner, for 5 starts × 2 goals."""


def assert_same_sweep(reply: SweepResponse, request: dict[str, Any]) -> None:
    """The reply's rows equal :func:`planners.sweep.sweep` run in this process."""
    grid = SweepGrid(
        tuple(request["repulsive_weight"]),
        tuple(request["epsilon"]),
        tuple(planners.Shape(s) for s in request["shape"]),
        tuple(request.get("planner", ["potential"])),
        request["nb_steps"],
    )
    expected = sweep(robots.load(request["robot"]), WORLD, grid, request.get("starts"))
    assert len(reply.cells) == len(expected.cells)
    assert reply.batched == expected.batched
    for row, cell in zip(reply.cells, expected.cells, strict=True):
        assert (row.planner, row.shape, row.repulsive_weight, row.epsilon) == (
            cell.planner,
            cell.shape.value,
            cell.repulsive_weight,
            cell.epsilon,
        )
        assert (row.start, row.goal, row.status, row.steps) == (
            cell.start,
            cell.goal,
            cell.status,
            cell.steps,
        )
        assert row.final_distance == pytest.approx(cell.final_distance, abs=1e-9)
        assert row.min_clearance == pytest.approx(cell.min_clearance, abs=1e-9)
        assert row.goal_reached == cell.goal_reached(grid.goal_tolerance)


def test_sweep_over_zenoh_equals_the_sweep_in_process(client: PlanClient) -> None:
    reply = client.sweep({**SWEEP, "id": "grid"})
    assert_same_sweep(reply, SWEEP)
    assert (reply.id, reply.robot, reply.world) == ("grid", "point", "sphereworld")
    assert len(reply.cells) == 8 * 5 * 2 and reply.worker in client.workers()
    assert len({row.status for row in reply.cells}) >= 3


def test_typed_sweep_of_the_arm_with_a_start_subset(client: PlanClient) -> None:
    request = {
        "robot": "two_link",
        "shape": ["quadratic"],
        "repulsive_weight": [0.005],
        "epsilon": [0.0005],
        "nb_steps": 50,
        "starts": [1, 3],
    }
    reply = client.sweep(SweepRequest.model_validate(request))
    assert [(r.start, r.goal) for r in reply.cells] == [(1, 0), (1, 1), (3, 0), (3, 1)]
    assert_same_sweep(reply, request)


def test_too_many_cells_is_too_large_and_names_the_field(client: PlanClient) -> None:
    alphas = [0.01 * (i + 1) for i in range(MAX_SWEEP_CELLS // 10 + 1)]
    with pytest.raises(PlanError) as caught:
        client.sweep({**SWEEP, "shape": ["conic"], "epsilon": [0.01], "repulsive_weight": alphas})
    assert (caught.value.code, caught.value.field) == (ErrorCode.TOO_LARGE, "repulsive_weight")
    assert f"cap of {MAX_SWEEP_CELLS} plans" in caught.value.detail.message


def test_invalid_shape_names_the_allowed_ones_and_the_next_is_answered(
    client: PlanClient,
) -> None:
    with pytest.raises(PlanError) as caught:
        client.sweep({**SWEEP, "shape": ["quadratic", "cubic"]})
    detail = caught.value.detail
    assert (detail.code, detail.field) == (ErrorCode.INVALID_REQUEST, "shape[1]")
    assert detail.allowed == ["conic", "quadratic"]
    with pytest.raises(PlanError) as out_of_range:
        client.sweep({**SWEEP, "goals": [2]})
    assert (out_of_range.value.code, out_of_range.value.field) == (
        ErrorCode.INVALID_REQUEST,
        "goals[0]",
    )
    assert len(client.sweep(SWEEP).cells) == 80


def test_schema_key_holds_the_sweep_messages_and_cap(client: PlanClient) -> None:
    schema = client.schema()
    assert schema["caps"]["max_sweep_cells"] == MAX_SWEEP_CELLS
    assert "repulsive_weight" in schema["sweep_request"]["properties"]
    assert "cells" in schema["sweep_response"]["properties"]


def run_sweep(router: RunningProcess, request: dict[str, Any], *args: str) -> Any:
    return subprocess.run(
        cli_command("sweep", "--connect", router.listening, "--request", "-", *args),
        input=json.dumps(request),
        capture_output=True,
        text=True,
        timeout=120,
        check=False,
    )


def test_sweep_command_prints_a_table_or_the_json(
    router: RunningProcess, client: PlanClient, tmp_path: Path
) -> None:
    small = {**SWEEP, "shape": ["quadratic"], "repulsive_weight": [0.1], "epsilon": [0.01]}
    table = run_sweep(router, small)
    assert table.returncode == 0, table.stderr
    assert "sweep: point in sphereworld, 10 plans, worker " in table.stdout
    assert table.stdout.count("quadratic") == 10
    assert "goal reached in " in table.stdout
    file = tmp_path / "sweep.json"
    file.write_text(json.dumps(small))
    done = subprocess.run(
        cli_command("sweep", "--connect", router.listening, "--request", str(file), "--json"),
        capture_output=True,
        text=True,
        timeout=120,
        check=False,
    )
    assert done.returncode == 0, done.stderr
    assert_same_sweep(SweepResponse.model_validate_json(done.stdout), small)


def test_sweep_command_exits_1_on_an_error_reply(
    router: RunningProcess, client: PlanClient
) -> None:
    done = run_sweep(router, {**SWEEP, "shape": ["cubic"]})
    assert done.returncode == 1, done.stderr
    assert done.stdout.startswith("error invalid_request (field shape[0]): ")


def test_sweep_deadline_over_the_cap_is_too_large_and_a_tiny_one_times_out(
    client: PlanClient,
) -> None:
    with pytest.raises(PlanError) as caught:
        client.sweep({**SWEEP, "time_limit": 31.0})
    assert (caught.value.code, caught.value.field) == (ErrorCode.TOO_LARGE, "time_limit")
    # conic cells chatter until the deadline: 100 cells × 20,000 steps are far more than 5 ms
    # of work even stepped together in compiled code
    alphas = [0.1 + 0.01 * i for i in range(10)]
    long = {**SWEEP, "shape": ["conic"], "repulsive_weight": alphas, "epsilon": [0.001]}
    reply = client.sweep({**long, "nb_steps": 20000, "time_limit": 0.005})
    assert reply.cells and all(c.status == planners.Status.TIMED_OUT for c in reply.cells)
