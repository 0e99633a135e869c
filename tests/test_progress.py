"""Progress replies of long plans: bounded, increasing, and the final reply unchanged."""

from __future__ import annotations

import itertools
import json
import subprocess
import time
from typing import Any

from long_plans import long_plan
from reliability_support import comparable
from zenoh_fixtures import RunningProcess, cli_command

from clients import PlanClient
from service.planning import PlanExecutor
from service.protocol import PROGRESS_RATE_HZ, ProgressReply

LONG: dict[str, Any] = long_plan(12000, fallback="none", trajectory=False)
"""A Panda whole-body CLF-CBF plan among 64 boxes toward a goal beyond its reach: ~0.17 ms a
step, all 12,000 steps (about 2 s), ending max_steps."""


def check_progress(replies: list[ProgressReply], final_steps: int, seconds: float) -> None:
    assert len(replies) >= 3, replies
    assert len(replies) <= PROGRESS_RATE_HZ * seconds + 1
    steps = [r.step for r in replies]
    assert steps == sorted(set(steps)) and steps[-1] <= final_steps
    for reply in replies:
        assert reply.nb_steps == LONG["nb_steps"]
        assert reply.distance_to_goal > 0.5  # the goal is out of reach
        assert reply.min_clearance is not None and reply.min_clearance > 0.0
    elapsed = [r.elapsed_s for r in replies]
    gaps = [b - a for a, b in itertools.pairwise(elapsed)]
    assert all(g >= 0.9 / PROGRESS_RATE_HZ for g in gaps), gaps


def test_a_long_plan_reports_progress_and_answers_the_same_plan() -> None:
    executor = PlanExecutor("progress-test")
    seen: list[ProgressReply] = []
    began = time.perf_counter()
    with_progress = executor.plan(
        json.dumps({**LONG, "progress": True}).encode(), None, seen.append
    )
    seconds = time.perf_counter() - began
    assert with_progress.status == "max_steps"
    check_progress(seen, with_progress.steps, seconds)
    without = executor.plan(json.dumps(LONG).encode())
    assert comparable(with_progress) == comparable(without)


def test_progress_is_sent_only_when_asked() -> None:
    seen: list[ProgressReply] = []
    PlanExecutor("progress-test").plan(json.dumps(LONG).encode(), None, seen.append)
    assert seen == []


def test_over_zenoh_progress_replies_come_before_the_final_one(client: PlanClient) -> None:
    seen: list[ProgressReply] = []
    began = time.perf_counter()
    reply = client.plan({**LONG, "progress": True, "id": "long-1"}, on_progress=seen.append)
    seconds = time.perf_counter() - began
    check_progress(seen, reply.steps, seconds)
    assert all(r.id == "long-1" for r in seen)
    again = client.plan({**LONG, "id": "long-1"})  # the same worker, without progress
    assert again.worker == reply.worker
    assert comparable(reply) == comparable(again)


def test_armplan_plan_progress_prints_the_same_summary(
    router: RunningProcess, service: RunningProcess
) -> None:
    outputs = []
    for extra in ([], ["--progress"]):
        done = subprocess.run(
            cli_command("plan", "--connect", router.listening, "--request", "-", *extra),
            input=json.dumps({**LONG, "nb_steps": 600}),
            capture_output=True,
            text=True,
            timeout=120,
            check=False,
        )
        assert done.returncode == 0, done.stderr
        assert "Traceback" not in done.stderr
        lines = done.stdout.splitlines()
        outputs.append([lines[0].split(", worker")[0], *lines[1:]])
    assert outputs[0] == outputs[1]
