"""The safety filter over zenoh: filter queries, shared worlds and filter streams.

A router and a two-worker service (``conftest``) on free loopback ports (multicast scouting
off), stopped by their PIDs. The Panda's clearance along a stream is checked by an independent
coal query (:mod:`clearance`, example-robot-data's model).
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from benchmark_modules import load
from zenoh_fixtures import RunningProcess

import robots
from clients import PlanClient, PlanError
from service.filter_protocol import StreamCommand
from service.filtering import FilterEngine
from service.protocol import ErrorCode
from service.worlds import WorldStore

CL = load("clearance")
SERVICE_WORKERS = 2
"""The service of this module: a router and two workers (every worker takes a shared world)."""
START = [0.0, -0.6, 0.0, -2.2, 0.0, 1.6, 0.8]
"""A Panda configuration whose tool is at (0.36, 0, 0.50) [m]."""
CENTER, RADIUS = (0.5, 0.03, 0.47), 0.08
"""A sphere ahead of the tool (+x), a little off its line [m]."""
CELL = {
    "spheres": [],
    "obstacles": [{"type": "sphere", "position": list(CENTER), "radius": RADIUS, "influence": 0.1}],
}
FAR_CELL = {
    "spheres": [],
    "obstacles": [{"type": "sphere", "position": [2.0, 2.0, 2.0], "radius": 0.1, "influence": 0.1}],
}


def filter_query(**fields: Any) -> dict[str, Any]:
    return {"robot": "panda", "world": CELL, "q": START, **fields}


def test_filter_queries_over_zenoh_equal_the_in_process_answers(client: PlanClient) -> None:
    local = FilterEngine("in-process", WorldStore.create())
    queries: list[dict[str, Any]] = [
        {"robot": "two_link", "q": [0.3, 0.5], "qdot_ref": [1.0, 1.0]},
        {"robot": "point", "q": [-7.5, 1.5], "qdot_ref": [4.0, 0.0], "cbf_rate": 2},
        filter_query(tool_velocity=[0.3, 0.0, 0.0]),
        filter_query(qdot_ref=[0.0, 0.4, 0.0, 0.4, 0.0, 0.5, 0.0], margin=0.02),
    ]
    statuses = set()
    for query in queries:
        remote = client.filter(query)
        here = local.answer(json.dumps(query).encode())
        statuses.add(remote.status)
        assert remote.status == here.status and remote.reason == here.reason
        assert [r.label for r in remote.active] == [r.label for r in here.active]
        # Whole-body distances may differ across processes in their last digits.
        np.testing.assert_allclose(remote.qdot, here.qdot, rtol=0, atol=1e-9)
        assert remote.qdot_ref == pytest.approx(here.qdot_ref, abs=1e-12)
    assert statuses == {"ok", "modified"}


def test_a_bad_filter_query_gets_a_coded_error_naming_the_field(client: PlanClient) -> None:
    with pytest.raises(PlanError) as caught:
        client.filter(filter_query())  # neither qdot_ref nor tool_velocity
    assert caught.value.code is ErrorCode.INVALID_REQUEST
    assert caught.value.field == "qdot_ref"
    with pytest.raises(PlanError) as caught:
        client.filter(filter_query(qdot_ref=[0.0] * 6))
    assert caught.value.code is ErrorCode.WRONG_DIMENSION and caught.value.field == "qdot_ref"
    with pytest.raises(PlanError) as caught:
        client.filter(filter_query(qdot_ref=[0.0] * 7, cbf_rate=5000))
    assert caught.value.code is ErrorCode.INVALID_REQUEST and caught.value.field == "cbf_rate"
    assert client.filter(filter_query(qdot_ref=[0.0] * 7)).status == "ok"  # still serving


def test_the_schema_key_describes_the_filter_and_stream_messages(client: PlanClient) -> None:
    schema = client.schema()
    assert "tool_velocity" in schema["filter_request"]["properties"]
    assert "valid_until" in schema["stream_command"]["properties"]
    assert "watchdog_s" in schema["stream_open_request"]["properties"]
    assert schema["filter_caps"]["max_streams_per_worker"] == 64
    assert "version" in schema["shared_world"]["properties"]


# Shared worlds ---------------------------------------------------------------------------------


def test_every_worker_takes_a_shared_world_and_its_updates(client: PlanClient) -> None:
    first = client.put_world("bench", FAR_CELL)
    copies = client.world_copies("bench")
    assert {c.worker for c in copies} == set(client.workers())
    assert all(c.world_version == first for c in copies)
    second = client.put_world("bench", CELL)
    assert second.version == first.version + 1 and second.sha256 != first.sha256
    assert all(c.world_version == second for c in client.world_copies("bench"))
    plan = client.plan(
        {"robot": "panda", "planner": "clfcbf", "world": "bench", "start": START,
         "goal": [0.45, 0.3, 0.5], "trajectory": False}
    )  # fmt: skip
    assert plan.world_version == second
    inline = client.plan(
        {"robot": "panda", "planner": "clfcbf", "world": CELL, "start": START,
         "goal": [0.45, 0.3, 0.5], "trajectory": False}
    )  # fmt: skip
    assert inline.world_version is None
    np.testing.assert_allclose(inline.array("path"), plan.array("path"), rtol=0, atol=1e-9)
    ik = client.ik({"robot": "panda", "world": "bench", "goal": [0.45, 0.3, 0.5]})
    assert ik.world_version == second
    answer = client.filter({"robot": "panda", "world": "bench", "q": START, "qdot_ref": [0] * 7})
    assert answer.world_version == second
    client.delete_world("bench")
    assert client.world_copies("bench") == []
    with pytest.raises(PlanError) as caught:
        client.filter({"robot": "panda", "world": "bench", "q": START, "qdot_ref": [0] * 7})
    assert caught.value.code is ErrorCode.UNKNOWN_WORLD and "sphereworld" in str(caught.value)


def test_a_shared_world_may_not_take_a_shipped_name(client: PlanClient) -> None:
    from clients import RequestFormatError

    with pytest.raises(RequestFormatError, match="sphereworld"):
        client.put_world("sphereworld", CELL)
    with pytest.raises(RequestFormatError, match="world name"):
        client.put_world("a/b", CELL)


# Streams ---------------------------------------------------------------------------------------


def test_a_200_hz_loop_through_an_obstacle_stays_clear_and_goes_past_it(
    client: PlanClient,
) -> None:
    """The reference drives the tool straight through the sphere; the filter slides it over."""
    panda = robots.load("panda")
    reached = [np.array(START)]
    statuses = []
    with client.open_stream({"robot": "panda", "world": CELL, "watchdog_s": 0.2}) as stream:
        q = np.array(START)
        tick = time.monotonic()
        for _ in range(400):  # 2 s at 200 Hz
            command = stream.step(q, tool_velocity=[0.2, 0.0, 0.0])
            assert command.moving, command
            statuses.append(command.status)
            q = q + 0.005 * command.qdot
            reached.append(q)
            tick += 0.005
            time.sleep(max(0.0, tick - time.monotonic()))
    margin = stream.opened.margin
    check = CL.ClearanceChecker(CL.panda_files(), [CL.Sphere(CENTER, RADIUS)])
    clearance = check.check(np.array(reached), max_step=0.004)
    assert clearance.obstacle >= margin - 1e-6, clearance
    assert clearance.self_clearance >= margin - 1e-6, clearance
    assert "modified" in statuses
    tool = panda.tool_position(q)
    assert tool[0] > CENTER[0] + RADIUS, tool  # past the sphere, along its side


def test_a_moved_obstacle_changes_the_next_commands(client: PlanClient) -> None:
    client.put_world("moving", FAR_CELL)
    with client.open_stream({"robot": "panda", "world": "moving", "watchdog_s": 1.0}) as stream:
        assert stream.opened.world_version is not None
        before = stream.step(START, tool_velocity=[0.3, 0.0, 0.0])
        assert before.status == "ok" and before.command is not None
        moved = client.put_world("moving", CELL)  # perception moved the obstacle in front
        after = stream.step(START, tool_velocity=[0.3, 0.0, 0.0])
        assert after.status == "modified" and after.command is not None
        assert before.command.world_version is not None
        assert after.command.world_version == moved
        assert after.command.world_version.version == before.command.world_version.version + 1
        assert not np.allclose(after.qdot, before.qdot)
    client.delete_world("moving")


def test_deleting_a_world_in_use_ends_its_streams_with_a_coded_error(client: PlanClient) -> None:
    client.put_world("doomed", CELL)
    with client.open_stream({"robot": "panda", "world": "doomed", "watchdog_s": 5.0}) as stream:
        assert stream.step(START, qdot_ref=[0.0] * 7).status == "ok"
        client.delete_world("doomed")
        deadline = time.monotonic() + 2.0
        while stream.ended is None and time.monotonic() < deadline:
            time.sleep(0.005)
        ended = stream.ended
        assert ended is not None and ended.status == "closed"
        assert ended.error is not None and ended.error.code is ErrorCode.WORLD_DELETED
        assert stream.command().status == "closed"
        assert not stream.command().qdot.any()


def test_malformed_states_get_coded_errors_and_the_stream_goes_on(client: PlanClient) -> None:
    with client.open_stream({"robot": "panda", "world": CELL, "watchdog_s": 2.0}) as stream:
        answers = []
        for bad in (b"not json", b'{"seq": 1, "q": [0, 0], "qdot_ref": [0, 0]}', b'{"seq": -1}'):
            stream.put_raw(bad)
            deadline = time.monotonic() + 2.0
            while (stream.command().status != "error" or stream.command().command in answers) and (
                time.monotonic() < deadline
            ):
                time.sleep(0.002)
            answers.append(stream.command().command)
        codes = [a.error.code if a is not None and a.error else None for a in answers]
        assert codes == [
            ErrorCode.MALFORMED_JSON,
            ErrorCode.WRONG_DIMENSION,
            ErrorCode.INVALID_REQUEST,
        ]
        assert answers[1] is not None and answers[1].seq == 1
        assert all(a is not None and not any(a.qdot) for a in answers)
        good = stream.step(START, qdot_ref=[0.0] * 7)
        assert good.status == "ok"


def test_a_stream_of_an_unknown_robot_is_refused(client: PlanClient) -> None:
    with pytest.raises(PlanError) as caught:
        client.open_stream({"robot": "kuka", "world": CELL})
    assert caught.value.code is ErrorCode.UNKNOWN_ROBOT
    assert caught.value.field == "robot" and "panda" in (caught.value.allowed or [])


def test_the_worker_stops_a_quiet_stream_within_its_watchdog(client: PlanClient) -> None:
    """A quiet stream stops after its own watchdog: never sooner, and before a stream with a
    longer watchdog left quiet at the same moment (its last state sent just before)."""
    watchdog, longer = 0.1, 3.0
    with (
        client.open_stream({"robot": "panda", "world": CELL, "watchdog_s": longer}) as slow,
        client.open_stream({"robot": "panda", "world": CELL, "watchdog_s": watchdog}) as stream,
    ):
        last_sent = time.monotonic()
        for _ in range(20):
            assert slow.step(START, qdot_ref=[0.0] * 7).status == "ok"
            last_sent = time.monotonic()  # before the worker receives the state
            assert stream.step(START, qdot_ref=[0.0] * 7).status == "ok"
            time.sleep(0.005)
        while stream.ended is None and time.monotonic() < last_sent + 2 * longer:  # a hang
            time.sleep(0.001)
        stopped_after = time.monotonic() - last_sent
        ended, slow_ended = stream.ended, slow.ended
        still = slow.step(START, qdot_ref=[0.0] * 7)
    assert ended is not None and ended.status == "stopped" and not any(ended.qdot)
    assert "longer than the watchdog of 100 ms" in ended.reason, ended.reason
    assert stopped_after >= watchdog, stopped_after  # never before its watchdog
    assert slow_ended is None, slow_ended  # the longer watchdog, quiet for longer, goes on
    assert still.status == "ok", still
    assert stream.command().status == "stopped"


def test_the_client_side_watchdog_gives_zero_for_an_old_command(client: PlanClient) -> None:
    opening = {"robot": "panda", "world": CELL, "watchdog_s": 1.0, "validity_s": 0.02}
    with client.open_stream(opening) as stream:
        assert stream.opened.validity_s == 0.02
        before = time.monotonic()
        command = stream.step(START, tool_velocity=[0.3, 0.0, 0.0])
        assert command.moving and command.command is not None
        valid_until = command.command.valid_until
        assert valid_until is not None
        assert before + 0.02 <= valid_until <= time.monotonic() + 0.02
        assert stream.command(now=valid_until - 1e-3).moving
        late = stream.command(now=valid_until + 1e-3)
        assert late.status == "late" and not late.qdot.any()


def test_a_killed_worker_is_reported_lost_while_its_last_command_is_valid(
    client: PlanClient,
) -> None:
    """The worker's token going away, not the command's validity running out, zeroes the
    velocity: the loss is seen after the kill and before the last command expires (how soon,
    in milliseconds, is ``benchmarks/bench.py``'s row ``stream   killed worker``)."""
    validity = 10.0  # the longest watchdog a stream may have
    opening = {"robot": "panda", "world": CELL, "watchdog_s": validity, "validity_s": validity}
    stream = client.open_stream(opening)
    try:
        last = stream.step(START, tool_velocity=[0.2, 0.0, 0.0])
        assert last.moving and last.command is not None
        valid_until = last.command.valid_until
        assert valid_until is not None
        pid = next(h.pid for h in client.health() if h.worker == stream.worker)
        killed = time.monotonic()
        os.kill(pid, signal.SIGKILL)
        while stream.lost_at is None and time.monotonic() < valid_until:
            time.sleep(0.001)
        lost_at = stream.lost_at
        assert lost_at is not None, "the worker was never reported lost"
        assert killed <= lost_at < valid_until, (killed, lost_at, valid_until)
        command = stream.command(now=lost_at)  # the last command is still valid then
        assert command.status == "lost" and not command.qdot.any()
        assert stream.worker in command.reason
    finally:
        stream.close()


STREAMING_CLIENT = """
import sys, time
from clients import PlanClient
client = PlanClient(sys.argv[1])
client.open()
stream = client.open_stream({"robot": "panda", "world": "sphereworld", "watchdog_s": 10.0})
print(stream.opened.command_key, flush=True)
time.sleep(60)
"""
"""A client that opens a stream (watchdog 10 s) and waits; the test kills it."""


def test_the_stream_of_a_killed_client_is_closed(
    client: PlanClient, router: RunningProcess, tmp_path: Path
) -> None:
    command = [sys.executable, "-c", STREAMING_CLIENT, router.listening]
    with (tmp_path / "client.log").open("wb") as err:
        process = subprocess.Popen(command, stdout=subprocess.PIPE, stderr=err)
    ended: list[StreamCommand] = []
    try:
        assert process.stdout is not None
        key = process.stdout.readline().decode().strip()
        assert key.endswith("/command"), (tmp_path / "client.log").read_text()
        subscriber = client.session.declare_subscriber(
            key, lambda s: ended.append(StreamCommand.model_validate_json(s.payload.to_bytes()))
        )
        killed = time.monotonic()
        os.kill(process.pid, signal.SIGKILL)
        process.wait(10.0)
        while not ended and time.monotonic() < killed + 5.0:
            time.sleep(0.005)
        subscriber.undeclare()  # type: ignore[no-untyped-call]
    finally:
        if process.poll() is None:
            process.kill()
            process.wait(10.0)
    assert ended and ended[0].status == "closed", ended
    assert ended[0].error is not None and ended[0].error.code is ErrorCode.STREAM_CLOSED
    assert "went away" in ended[0].reason
