"""Bad requests, deadlines and full queues against a running service over real zenoh.

One ``armplan serve`` process (one worker, URDF files allowed from one temporary folder) listens
on a free loopback port, multicast scouting off; the test process talks to it with its own
zenoh client session. Every answer is compared with what :class:`service.planning.PlanExecutor`
gives in this process for the same bytes.
"""

from __future__ import annotations

import shutil
import threading
import time
from collections import Counter
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import zenoh
from hypothesis import HealthCheck, example, given, settings
from reliability_support import (
    RawReply,
    ask,
    client_session,
    comparable,
    decode,
    encode,
    plan_locally,
)
from request_strategies import ALLOWED, OUTSIDE, payloads
from zenoh_fixtures import BlockingExecutor, RunningProcess, running, serve_command

import planners
import robots
from clients import PlanClient, PlanError, ServiceUnavailableError
from service.keys import Endpoint, Keys
from service.planning import PlanExecutor
from service.ports import free_port, tcp_endpoint
from service.protocol import (
    MAX_JSON_DEPTH,
    MAX_PENDING_PLANS,
    MAX_TIME_LIMIT_S,
    ErrorCode,
    ErrorDetail,
    ErrorReply,
    PlanResponse,
)
from service.session import SessionSettings
from service.urdf_robots import UrdfAccess
from service.worker import Worker, new_worker_id

FUZZ_CASES = 2000
"""How many generated payloads the fuzz test sends."""
REPLY_TIMEOUT_S = 60.0
"""How long one query may wait for its reply [s]; a missing reply fails the test."""

WORLD = planners.load_world("sphereworld")
VALID: dict[str, Any] = {
    "robot": "point",
    "planner": "clfcbf",
    "start": WORLD.starts[0, :2].tolist(),
    "goal": WORLD.goals[0, :2].tolist(),
}
# The classic world plus far-away spheres up to the obstacle cap: they never repel the arm but
# make every step query 64 distances, so 20,000 steps take far longer (~30 ms here) than a
# 2 ms deadline.
FAR = [{"center": [100.0 + i, 100.0], "radius": 0.5, "influence": 0.1} for i in range(64)]
LONG: dict[str, Any] = {
    "robot": "two_link",
    "planner": "potential",
    "world": {"spheres": [s.to_dict(2) for s in WORLD.spheres] + FAR[len(WORLD.spheres) :]},
    "start": WORLD.theta_starts[0].tolist(),
    "goal": WORLD.goals[1, :2].tolist(),
    "potential": {"repulsive_weight": 0.005},
    "epsilon": 5e-4,
    "nb_steps": 20_000,
    "tolerance": 0.0,
}
"""A plan that always uses its 20,000 points (about a second of planning)."""
PLAN_KEY = Keys().shared(Endpoint.PLAN)
DOCUMENTED = frozenset(ErrorCode) - {ErrorCode.INTERNAL}
"""Error codes that a request may get; ``internal`` would be a defect of the service."""
TARGETED = frozenset(ErrorCode) - {
    ErrorCode.INTERNAL,
    ErrorCode.UNAVAILABLE,
    ErrorCode.WORLD_DELETED,
    ErrorCode.STREAM_CLOSED,
}
"""Error codes the fuzzed requests must reach (a full worker and the codes that end filter
streams are tested on their own)."""
_ASK = '"planner": "clfcbf", "goal": [8.25, 0]'
CORPUS: dict[ErrorCode, bytes] = {
    ErrorCode.MALFORMED_JSON: b'{"robot": "point",',
    ErrorCode.INVALID_REQUEST: b'{"robot": "point", "planner": "cubic", "start": [-7.5, 1.5], '
    b'"goal": [8.25, 0]}',
    ErrorCode.UNKNOWN_ROBOT: f'{{"robot": "r2d2", {_ASK}, "start": [0, 0]}}'.encode(),
    ErrorCode.FORBIDDEN: (
        f'{{"robot": {{"urdf": "{OUTSIDE}/two_link.urdf", "tool_frame": "tool", "task_dim": 2}}, '
        f'{_ASK}, "start": [0.3, 0.2]}}'
    ).encode(),
    ErrorCode.UNKNOWN_WORLD: (
        f'{{"robot": "point", {_ASK}, "start": [-7.5, 1.5], "world": "mars"}}'.encode()
    ),
    ErrorCode.WRONG_DIMENSION: f'{{"robot": "point", {_ASK}, "start": [-7.5]}}'.encode(),
    ErrorCode.NON_FINITE: f'{{"robot": "point", {_ASK}, "start": [NaN, 1.5]}}'.encode(),
    ErrorCode.OUT_OF_LIMITS: f'{{"robot": "point", {_ASK}, "start": [100, 1.5]}}'.encode(),
    ErrorCode.START_IN_COLLISION: f'{{"robot": "point", {_ASK}, "start": [3.75, 0]}}'.encode(),
    ErrorCode.TOO_LARGE: (
        f'{{"robot": "point", {_ASK}, "start": [-7.5, 1.5], "nb_steps": 1000000000}}'.encode()
    ),
}
"""One request per targeted code, run first (Hypothesis's explicit examples) by the fuzz test:
every code is reached whatever cases are generated; each must get its code."""


@pytest.fixture(scope="module")
def folders(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    """An allowed folder of URDF files, with a link out of it, and a copy outside it."""
    root = tmp_path_factory.mktemp("urdf")
    allowed, outside = root / "allowed", root / "outside"
    shutil.copytree(robots.URDF_DIR, allowed)
    shutil.copytree(robots.URDF_DIR, outside)
    (allowed / "escape.urdf").symlink_to(outside / "two_link.urdf")
    (allowed / "not_a_urdf.urdf").write_text("<robot name='broken'><link")
    return {ALLOWED: allowed, OUTSIDE: outside}


def fill(payload: bytes, folders: dict[str, Path]) -> bytes:
    """``payload`` with the folder placeholders of the strategies replaced by the folders."""
    for mark, folder in folders.items():
        payload = payload.replace(mark.encode(), str(folder).encode())
    return payload


@pytest.fixture(scope="module")
def executor(folders: dict[str, Path]) -> PlanExecutor:
    return PlanExecutor("in-process", urdf=UrdfAccess.create([folders[ALLOWED]]))


@pytest.fixture(scope="module")
def service(
    tmp_path_factory: pytest.TempPathFactory, folders: dict[str, Path]
) -> Iterator[RunningProcess]:
    """``armplan serve`` with one worker, listening on a free loopback port."""
    port = free_port()
    log = tmp_path_factory.mktemp("requests") / "service.log"
    args = ("--listen", tcp_endpoint(port), "--workers", "1", "--allow-urdf", str(folders[ALLOWED]))
    with running(serve_command(*args), log, port) as proc:
        with PlanClient(tcp_endpoint(port)) as probe:
            if not probe.workers(1, timeout=60.0):
                raise RuntimeError(f"no worker appeared:\n{proc.log_text()}")
        yield proc


@pytest.fixture(scope="module")
def session(service: RunningProcess) -> Iterator[zenoh.Session]:
    with client_session(service.listening) as opened:
        yield opened


def one_reply(
    session: zenoh.Session, payload: bytes, key: str = PLAN_KEY
) -> PlanResponse | ErrorReply:
    replies = ask(session, key, payload, REPLY_TIMEOUT_S)
    assert len(replies) == 1, f"{len(replies)} replies to {payload[:200]!r}"
    return decode(replies[0])


def assert_same_answer(got: PlanResponse | ErrorReply, local: PlanResponse | ErrorDetail) -> None:
    """The service's answer is the one computed in this process (timing aside)."""
    if isinstance(local, ErrorDetail):
        assert isinstance(got, ErrorReply), f"a plan where {local} was expected"
        assert got.error == local
        assert got.error.code in DOCUMENTED, got.error.message
        return
    assert isinstance(got, PlanResponse), f"{got.error} where a plan was expected"
    if planners.Status.TIMED_OUT in (got.status, local.status):
        # The deadline depends on the machine: only the path so far must agree.
        short, full = sorted((got, local), key=lambda r: r.steps)
        assert short.status is planners.Status.TIMED_OUT
        assert short.path == full.path[: short.steps + 1]
        return
    assert comparable(got) == comparable(local)


def test_fuzzed_requests_all_get_a_documented_answer(
    session: zenoh.Session, executor: PlanExecutor, folders: dict[str, Path]
) -> None:
    kinds: Counter[str] = Counter()
    answers: Counter[str] = Counter()

    generated: Counter[str] = Counter()
    assert set(CORPUS) == TARGETED

    def check(case: tuple[str, bytes]) -> None:
        kind, payload = case[0], fill(case[1], folders)
        got = one_reply(session, payload)
        assert_same_answer(got, plan_locally(executor, payload))
        kinds[kind] += 1
        answer = got.status.value if isinstance(got, PlanResponse) else got.error.code.value
        answers[answer] += 1
        if kind in CORPUS:
            assert answer == kind, (kind, answer, payload)
        else:
            generated[answer] += 1

    test = given(payloads())(check)
    for code, payload in CORPUS.items():
        test = example((code.value, payload))(test)
    settings(
        max_examples=FUZZ_CASES,
        deadline=None,
        derandomize=True,
        database=None,
        suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large],
    )(test)()
    assert sum(kinds.values()) >= FUZZ_CASES + len(CORPUS), kinds
    assert {c.value for c in TARGETED} <= set(answers), answers
    # The generated cases reach plans and nearly every code, not one corner of the request
    # space (which cases come out differs between runs; the corpus reaches each code).
    assert sum(generated[s.value] for s in planners.Status) >= 100, generated
    assert len({c.value for c in TARGETED} & set(generated)) >= len(TARGETED) - 2, generated
    after = one_reply(session, encode(VALID))
    assert_same_answer(after, plan_locally(executor, encode(VALID)))


def test_a_tiny_time_limit_ends_a_long_plan_timed_out_with_its_path_so_far(
    session: zenoh.Session, executor: PlanExecutor
) -> None:
    full = plan_locally(executor, encode(LONG))
    assert isinstance(full, PlanResponse) and full.status is planners.Status.MAX_STEPS
    got = one_reply(session, encode({**LONG, "time_limit": 0.002}))
    assert isinstance(got, PlanResponse), got
    assert got.status is planners.Status.TIMED_OUT
    assert "compute deadline of 0.002 s" in got.reason
    assert got.steps < full.steps
    assert got.failed_step == got.steps
    assert len(got.path) == got.steps + 1
    np.testing.assert_array_equal(got.array("path"), full.array("path")[: got.steps + 1])
    assert not got.succeeded


@pytest.mark.parametrize(
    ("time_limit", "code"),
    [
        (MAX_TIME_LIMIT_S + 0.001, ErrorCode.TOO_LARGE),
        (1e9, ErrorCode.TOO_LARGE),
        (0, ErrorCode.INVALID_REQUEST),
        (-1.0, ErrorCode.INVALID_REQUEST),
        ("5", ErrorCode.INVALID_REQUEST),
        (float("inf"), ErrorCode.NON_FINITE),
    ],
)
def test_a_time_limit_out_of_range_is_rejected_naming_the_field(
    session: zenoh.Session, time_limit: Any, code: ErrorCode
) -> None:
    got = one_reply(session, encode({**VALID, "time_limit": time_limit}))
    assert isinstance(got, ErrorReply), got
    assert (got.error.code, got.error.field) == (code, "time_limit"), got.error.message
    if code is ErrorCode.TOO_LARGE:
        assert f"cap of {MAX_TIME_LIMIT_S:g} s" in got.error.message


def test_a_time_limit_at_the_cap_is_accepted_and_the_caps_are_published(
    service: RunningProcess, session: zenoh.Session, executor: PlanExecutor
) -> None:
    payload = encode({**VALID, "time_limit": MAX_TIME_LIMIT_S})
    assert_same_answer(one_reply(session, payload), plan_locally(executor, payload))
    with PlanClient(service.listening) as client:
        caps = client.schema()["caps"]
    assert caps["max_time_limit_s"] == MAX_TIME_LIMIT_S
    assert caps["max_pending_plans"] == MAX_PENDING_PLANS


def wait_for(condition: Any, what: str, timeout: float = 30.0) -> None:
    deadline = time.monotonic() + timeout
    while not condition():
        if time.monotonic() > deadline:
            raise AssertionError(f"{what} within {timeout:g} s")
        time.sleep(0.02)


def test_a_full_worker_answers_unavailable_at_once_and_clients_ask_another(
    service: RunningProcess, executor: PlanExecutor
) -> None:
    cap = 2
    settings = SessionSettings.for_client(connect=(service.listening,))
    keys = Keys("armplan_queue_test")
    release = threading.Event()
    held = Worker(settings, keys, BlockingExecutor(new_worker_id(), release), max_pending=cap)
    spare = Worker(settings, keys, PlanExecutor(new_worker_id()))
    expected = plan_locally(executor, encode(VALID))
    try:
        held.start()
        spare.start()
        with (
            client_session(service.listening) as raw,
            PlanClient(service.listening, prefix=keys.prefix, timeout=30.0) as client,
        ):
            assert len(client.workers(2, timeout=30.0)) == 2
            key = keys.worker(held.worker_id, Endpoint.PLAN)
            replies: list[list[RawReply]] = [[] for _ in range(cap + 4)]

            def send(i: int) -> None:
                body = encode({**VALID, "id": f"queued-{i}"})
                replies[i] = ask(raw, key, body, REPLY_TIMEOUT_S)

            threads = [threading.Thread(target=send, args=(i,)) for i in range(cap + 4)]
            for thread in threads:
                thread.start()
            wait_for(lambda: held.health().rejected == 4, "the held worker rejected 4 requests")
            state = held.health()
            assert (state.pending, state.rejected, state.answered) == (cap, 4, 0)
            # While the held worker is full, every request of a client goes to the spare one.
            answered = [client.plan(VALID) for _ in range(4)]
            retries = client.retries
            release.set()
            for thread in threads:
                thread.join(REPLY_TIMEOUT_S + 10.0)
    finally:
        release.set()
        held.stop()
        spare.stop()
    assert all(len(r) == 1 for r in replies), [len(r) for r in replies]
    decoded = [decode(r[0]) for r in replies]
    busy = [d for d in decoded if isinstance(d, ErrorReply)]
    plans = [d for d in decoded if isinstance(d, PlanResponse)]
    assert len(busy) == 4 and len(plans) == cap
    for error in busy:
        assert error.error.code is ErrorCode.UNAVAILABLE
        assert f"holds {cap} plan requests" in error.error.message
        assert error.worker == held.worker_id
    assert isinstance(expected, PlanResponse)
    for plan in plans:
        assert plan.worker == held.worker_id
        assert comparable(plan) == {**comparable(expected), "id": plan.id}
    assert {a.worker for a in answered} == {spare.worker_id}
    assert all(comparable(a) == comparable(expected) for a in answered)
    assert retries >= 1


def test_a_request_queued_behind_a_plan_is_waited_for_beyond_the_attempt_timeout(
    service: RunningProcess, executor: PlanExecutor
) -> None:
    settings = SessionSettings.for_client(connect=(service.listening,))
    keys = Keys("armplan_queued_test")
    release = threading.Event()
    held = Worker(settings, keys, BlockingExecutor(new_worker_id(), release))
    timeout, hold_s = 1.0, 2.5
    try:
        held.start()
        with (
            client_session(service.listening) as raw,
            PlanClient(
                service.listening, prefix=keys.prefix, timeout=timeout, attempts=1
            ) as client,
        ):
            assert client.workers(1, timeout=30.0) == [held.worker_id]
            first: list[RawReply] = []
            ahead = threading.Thread(
                target=lambda: first.extend(
                    ask(raw, keys.shared(Endpoint.PLAN), encode(VALID), REPLY_TIMEOUT_S)
                )
            )
            ahead.start()
            wait_for(lambda: held.health().pending == 1, "the held worker planning")
            threading.Timer(hold_s, release.set).start()
            started = time.monotonic()
            reply = client.plan({**VALID, "id": "queued"})
            waited = time.monotonic() - started
            ahead.join(REPLY_TIMEOUT_S)
    finally:
        release.set()
        held.stop()
    expected = plan_locally(executor, encode(VALID))
    assert isinstance(expected, PlanResponse)
    # One attempt of 1 s, yet answered after the plan ahead of it was released.
    assert waited > timeout and client.retries == 0
    assert (reply.worker, reply.id) == (held.worker_id, "queued")
    assert comparable(reply) == {**comparable(expected), "id": "queued"}
    # The request ahead named no client that reads notices: its one reply is its plan.
    assert len(first) == 1 and not first[0].is_error


def test_a_request_queued_behind_a_cancelled_plan_is_not_waited_for(
    service: RunningProcess,
) -> None:
    settings = SessionSettings.for_client(connect=(service.listening,))
    keys = Keys("armplan_queued_cancelled_test")
    release = threading.Event()
    held = Worker(settings, keys, BlockingExecutor(new_worker_id(), release))  # ignores cancels
    timeout = 1.0
    try:
        held.start()
        with PlanClient(
            service.listening, prefix=keys.prefix, timeout=timeout, attempts=1
        ) as client:
            assert client.workers(1, timeout=30.0) == [held.worker_id]
            with pytest.raises(ServiceUnavailableError):
                client.plan(VALID)  # given up after 1 s and cancelled, still "planning"
            wait_for(lambda: held.health().pending == 1, "the cancelled plan held")
            started = time.monotonic()
            with pytest.raises(ServiceUnavailableError, match="no reply"):
                client.plan({**VALID, "id": "behind"})
            waited = time.monotonic() - started
    finally:
        release.set()
        held.stop()
    # No queue notice for a cancelled plan ahead (it ends at its next step): one attempt's
    # timeout, given up before the MAX_TIME_LIMIT_S a notice would add had passed.
    assert timeout <= waited < MAX_TIME_LIMIT_S


def test_the_client_library_reports_a_too_large_time_limit(service: RunningProcess) -> None:
    with PlanClient(service.listening) as client, pytest.raises(PlanError) as caught:
        client.plan({**VALID, "time_limit": MAX_TIME_LIMIT_S * 2})
    assert (caught.value.code, caught.value.field) == (ErrorCode.TOO_LARGE, "time_limit")


def nested_request(depth: int) -> bytes:
    """``VALID`` with an ``id`` of nested arrays: ``depth`` levels in all, the object included."""
    body = encode(VALID)[:-1]
    return body + b', "id": ' + b"[" * (depth - 1) + b"]" * (depth - 1) + b"}"


@pytest.mark.parametrize(
    ("payload", "code", "field"),
    [
        (nested_request(MAX_JSON_DEPTH), ErrorCode.INVALID_REQUEST, "id"),
        (nested_request(MAX_JSON_DEPTH + 1), ErrorCode.TOO_LARGE, None),
        (nested_request(5000), ErrorCode.TOO_LARGE, None),
        (b"[" * 60_000, ErrorCode.TOO_LARGE, None),
        (b'{"robot": "point", "\\ud800": 1}', ErrorCode.MALFORMED_JSON, None),
        (encode(VALID)[:-1] + b', "id": "\\udfff"}', ErrorCode.MALFORMED_JSON, None),
    ],
    ids=["depth-cap", "depth-cap+1", "depth-5000", "open-arrays", "surrogate-key", "surrogate-id"],
)
def test_deep_nesting_and_lone_surrogates_are_answered_with_their_code(
    session: zenoh.Session, payload: bytes, code: ErrorCode, field: str | None
) -> None:
    got = one_reply(session, payload)
    assert isinstance(got, ErrorReply), got
    assert (got.error.code, got.error.field) == (code, field), got.error.message


def test_a_surrogate_pair_is_text_and_is_echoed(session: zenoh.Session) -> None:
    got = one_reply(session, encode(VALID)[:-1] + b', "id": "\\ud83d\\ude00"}')
    assert isinstance(got, PlanResponse), got
    assert got.id == "\U0001f600"
