"""Protocol v1 without a network: validation, error codes, replies, settings and worker choice."""

from __future__ import annotations

import json
import random
import time
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any, cast, get_args

import numpy as np
import pytest
import zenoh

import planners
import robots
from armplan.rrt import RrtConnectPlanner
from clients import encode_request
from clients.backoff import Backoff
from clients.deadlines import Deadlines
from clients.discovery import WorkerRegistry
from service.errors import error_detail, field_path
from service.keys import Endpoint, InvalidPrefixError, Keys
from service.planning import WORLD_CACHE_SIZE, PlanExecutor, parse_request
from service.protocol import (
    MAX_JSON_DEPTH,
    MAX_NB_STEPS,
    MAX_OBSTACLES,
    MAX_PENDING_PLANS,
    MAX_REQUEST_BYTES,
    MAX_SWEEP_CELLS,
    MAX_TIME_LIMIT_S,
    ErrorCode,
    LocalPlannerName,
    PlannerName,
    PlanRequest,
    PlanResponse,
    SweepRequest,
    SweepResponse,
    WorldSpec,
    schemas,
)
from service.session import DEFAULT_ENDPOINT, RECONNECTING, SessionSettings

DEPLOY = Path(__file__).resolve().parent.parent / "deploy"

BASE: dict[str, Any] = {
    "robot": "point",
    "planner": "potential",
    "start": [-7.5, 1.5],
    "goal": [8.25, 0.0],
}
SPHERE = {"center": [0.0, 9.0], "radius": 0.5, "influence": 1.0}


@pytest.fixture(scope="module")
def executor() -> PlanExecutor:
    return PlanExecutor("test-worker")


def raw(**changes: Any) -> bytes:
    return json.dumps({**BASE, **changes}).encode()


def text(body: str) -> bytes:
    return body.encode()


ERROR_CASES: list[tuple[str, bytes, ErrorCode, str | None]] = [
    ("not json", b'{"robot": "point",', ErrorCode.MALFORMED_JSON, None),
    ("empty payload", b"", ErrorCode.MALFORMED_JSON, None),
    ("not utf-8", '{"robot": "pöint"}'.encode("latin-1"), ErrorCode.MALFORMED_JSON, None),
    ("not an object", b"[1, 2]", ErrorCode.INVALID_REQUEST, None),
    ("missing robot", json.dumps({"planner": "potential"}).encode(), ErrorCode.INVALID_REQUEST,
     "robot"),
    ("unknown planner", raw(planner="rrt"), ErrorCode.INVALID_REQUEST, "planner"),
    ("unknown shape", raw(potential={"shape": "cubic"}), ErrorCode.INVALID_REQUEST,
     "potential.shape"),
    ("unknown field", raw(alpha=1.0), ErrorCode.INVALID_REQUEST, "alpha"),
    ("string number", raw(epsilon="0.1"), ErrorCode.INVALID_REQUEST, "epsilon"),
    ("bool number", raw(epsilon=True), ErrorCode.INVALID_REQUEST, "epsilon"),
    ("float steps", raw(nb_steps=10.0), ErrorCode.INVALID_REQUEST, "nb_steps"),
    ("negative epsilon", raw(epsilon=-0.1), ErrorCode.INVALID_REQUEST, "epsilon"),
    ("world type", raw(world=3), ErrorCode.INVALID_REQUEST, "world"),
    ("zero radius", raw(world={"spheres": [{**SPHERE, "radius": 0.0}]}),
     ErrorCode.INVALID_REQUEST, "world.spheres[0].radius"),
    ("negative influence", raw(world={"spheres": [SPHERE, {**SPHERE, "influence": -1}]}),
     ErrorCode.INVALID_REQUEST, "world.spheres[1].influence"),
    ("unknown obstacle", raw(world={"obstacles": [{"type": "torus", "influence": 1}]}),
     ErrorCode.INVALID_REQUEST, "world.obstacles[0]"),
    ("two rotations", raw(world={"obstacles": [{"type": "box", "size": [1, 1, 1],
     "rpy": [0, 0, 0], "orientation": [0, 0, 0, 1], "influence": 1}]}),
     ErrorCode.INVALID_REQUEST, "world.obstacles[0].orientation"),
    ("clfcbf without slack weight", raw(planner="clfcbf", potential={"repulsive_weight": 0}),
     ErrorCode.INVALID_REQUEST, "m"),
    ("unknown robot", raw(robot="r2d2"), ErrorCode.UNKNOWN_ROBOT, "robot"),
    ("unknown world", raw(world="mars"), ErrorCode.UNKNOWN_WORLD, "world"),
    ("start of 3", raw(start=[1.0, 2.0, 3.0]), ErrorCode.WRONG_DIMENSION, "start"),
    ("goal of 3", raw(goal=[1.0, 2.0, 3.0]), ErrorCode.WRONG_DIMENSION, "goal"),
    ("NaN start", text('{"robot": "point", "planner": "potential", "start": [NaN, 1.5], '
     '"goal": [8.25, 0.0]}'), ErrorCode.NON_FINITE, "start[0]"),
    ("infinite goal", text('{"robot": "point", "planner": "potential", "start": [-7.5, 1.5], '
     '"goal": [8.25, -Infinity]}'), ErrorCode.NON_FINITE, "goal[1]"),
    ("1e400 goal", text('{"robot": "point", "planner": "potential", "start": [-7.5, 1.5], '
     '"goal": [1e400, 0.0]}'), ErrorCode.NON_FINITE, "goal[0]"),
    ("huge integer", text('{"robot": "point", "planner": "potential", "start": [-7.5, 1.5], '
     '"goal": [1' + "0" * 400 + ', 0.0]}'), ErrorCode.NON_FINITE, "goal[0]"),
    ("infinite epsilon", text('{"robot": "point", "planner": "potential", "start": [-7.5, 1.5], '
     '"goal": [8.25, 0.0], "epsilon": Infinity}'), ErrorCode.NON_FINITE, "epsilon"),
    ("NaN radius", text('{"robot": "point", "planner": "potential", "start": [-7.5, 1.5], '
     '"goal": [8.25, 0.0], "world": {"spheres": [{"center": [0, 9], "radius": NaN, '
     '"influence": 1}]}}'), ErrorCode.NON_FINITE, "world.spheres[0].radius"),
    ("start beyond limits", raw(start=[13.0, 0.0]), ErrorCode.OUT_OF_LIMITS, "start"),
    ("arm beyond limits", raw(robot="two_link", start=[0.0, 4.0]), ErrorCode.OUT_OF_LIMITS,
     "start"),
    ("start inside sphere 1", raw(start=[3.75, 0.0]), ErrorCode.START_IN_COLLISION, "start"),
    ("start outside the hollow sphere", raw(start=[11.0, 0.0]), ErrorCode.START_IN_COLLISION,
     "start"),
    ("payload above the cap", raw(id="x" * MAX_REQUEST_BYTES), ErrorCode.TOO_LARGE, None),
    ("nb_steps above the cap", raw(nb_steps=MAX_NB_STEPS + 1), ErrorCode.TOO_LARGE, "nb_steps"),
    ("too many obstacles", raw(world={"spheres": [SPHERE] * (MAX_OBSTACLES + 1)}),
     ErrorCode.TOO_LARGE, "world"),
]  # fmt: skip


@pytest.mark.parametrize(
    ("payload", "code", "field"),
    [pytest.param(p, c, f, id=name) for name, p, c, f in ERROR_CASES],
)
def test_bad_request_gets_its_code_and_field(
    executor: PlanExecutor, payload: bytes, code: ErrorCode, field: str | None
) -> None:
    with pytest.raises(Exception) as caught:
        executor.plan(payload)
    detail = error_detail(caught.value)
    assert (detail.code, detail.field) == (code, field), detail.message
    assert detail.message


def test_messages_name_what_is_allowed(executor: PlanExecutor) -> None:
    details = {}
    for name, payload in [
        ("planner", raw(planner="rrt")),
        ("robot", raw(robot="r2d2")),
        ("world", raw(world="mars")),
        ("field", raw(potential={"shape": "conic", "alpha": 2})),
    ]:
        with pytest.raises(Exception) as caught:
            executor.plan(payload)
        details[name] = error_detail(caught.value)
    assert "'potential', 'clfcbf' or 'rrtconnect'" in details["planner"].message
    assert details["planner"].allowed == ["potential", "clfcbf", "rrtconnect"]
    assert details["robot"].allowed == robots.names()
    assert details["world"].allowed == planners.shipped_worlds()
    assert details["field"].field == "potential.alpha"
    assert details["field"].allowed == ["shape", "repulsive_weight"]


def nested(depth: int, inside: str = "1") -> str:
    return "[" * depth + inside + "]" * depth


def with_id(value: str) -> bytes:
    """``BASE`` with ``"id": value``, ``value`` written as it is (JSON text)."""
    return text(raw().decode()[:-1] + ', "id": ' + value + "}")


@pytest.mark.parametrize(
    ("payload", "code"),
    [
        pytest.param(
            with_id(nested(MAX_JSON_DEPTH - 1)), ErrorCode.INVALID_REQUEST, id="32 levels"
        ),
        pytest.param(with_id(nested(MAX_JSON_DEPTH)), ErrorCode.TOO_LARGE, id="33 levels"),
        pytest.param(
            with_id(nested(MAX_JSON_DEPTH, '"[[["')),
            ErrorCode.TOO_LARGE,
            id="33 levels and a string",
        ),
        pytest.param(
            with_id("[" + "[1], " * 40 + "[1]]"), ErrorCode.INVALID_REQUEST, id="shallow arrays"
        ),
        pytest.param(raw(id="[{" * 50), None, id="brackets inside a string"),
        pytest.param(with_id('"\\\\ud800"'), None, id="escaped backslash"),
        pytest.param(with_id('"\\u00e9"'), None, id="non-surrogate escape"),
        pytest.param(with_id('"\\ud83d\\ude00"'), None, id="surrogate pair"),
        pytest.param(with_id('"x\\ud800"'), ErrorCode.MALFORMED_JSON, id="lone surrogate"),
        pytest.param(with_id('{"\\udfff": 1}'), ErrorCode.MALFORMED_JSON, id="lone surrogate key"),
        pytest.param(with_id('"\\uD800"'), ErrorCode.MALFORMED_JSON, id="upper-case surrogate"),
    ],
)
def test_nesting_and_surrogates_are_checked_whatever_the_payload(
    executor: PlanExecutor, payload: bytes, code: ErrorCode | None
) -> None:
    if code is None:
        assert parse_request(payload).robot == "point"
        return
    with pytest.raises(Exception) as caught:
        executor.plan(payload)
    assert error_detail(caught.value).code is code


def test_inline_worlds_are_built_once_per_content(executor: PlanExecutor) -> None:
    def spec(y: float) -> WorldSpec:
        return WorldSpec.model_validate({"spheres": [{**SPHERE, "center": [0.0, y]}]})

    first = executor.world(spec(9.0))
    assert executor.world(spec(9.0)) is first
    assert executor.world(spec(9.5)) is not first
    assert executor.world(spec(9.0)).to_dict() == first.to_dict()
    for k in range(WORLD_CACHE_SIZE):
        executor.world(spec(20.0 + k))
    again = executor.world(spec(9.0))
    assert again is not first and again.to_dict() == first.to_dict()
    bad = WorldSpec.model_validate({"spheres": [{**SPHERE, "radius": 0.0}]})
    for _ in range(2):
        with pytest.raises(planners.WorldFormatError):
            executor.world(bad)


def test_a_plan_in_a_kept_world_equals_one_in_a_new_world() -> None:
    world = {"spheres": [SPHERE, {**SPHERE, "center": [4.0, -1.0], "radius": 1.0}]}
    payload = raw(world=world, nb_steps=200)
    kept = PlanExecutor("kept")
    replies = [kept.plan(payload) for _ in range(2)]
    fresh = PlanExecutor("fresh").plan(payload)
    volatile = {"worker", "planning_time_s"}
    assert replies[0].model_dump(exclude=volatile) == fresh.model_dump(exclude=volatile)
    assert replies[1].model_dump(exclude=volatile) == fresh.model_dump(exclude=volatile)


def test_a_payload_sent_again_is_answered_as_the_first_time() -> None:
    world = {"spheres": [SPHERE]}
    payloads = [
        raw(nb_steps=50),
        raw(world=world, nb_steps=20),
        raw(world=world, goal=[0.0, 9.0], nb_steps=3),  # a goal inside the sphere: a warning
    ]
    kept, fresh = PlanExecutor("kept"), PlanExecutor("fresh")
    volatile = {"worker", "planning_time_s"}
    for payload in payloads:
        first = fresh.plan(payload).model_dump(exclude=volatile)
        for _ in range(3):
            assert kept.plan(payload).model_dump(exclude=volatile) == first
    assert fresh.plan(payloads[2]).warnings and kept.plan(payloads[2]).warnings
    inside = raw(world=world, start=[0.0, 9.0])
    for _ in range(2):
        with pytest.raises(Exception) as caught:
            kept.plan(inside)
        assert error_detail(caught.value).code is ErrorCode.START_IN_COLLISION


def test_a_kept_payload_follows_its_world_when_the_world_is_built_again() -> None:
    payload = raw(world={"spheres": [SPHERE]}, nb_steps=20)
    executor = PlanExecutor("kept")
    before = executor.plan(payload)
    world = executor.world(parse_request(payload).world)
    for k in range(WORLD_CACHE_SIZE):
        executor.world(WorldSpec.model_validate({"spheres": [{**SPHERE, "center": [0.0, k]}]}))
    rebuilt = executor.world(parse_request(payload).world)
    assert rebuilt is not world
    after = executor.plan(payload)
    assert executor._prepare(payload).problem.world is rebuilt
    volatile = {"worker", "planning_time_s"}
    assert after.model_dump(exclude=volatile) == before.model_dump(exclude=volatile)


def validated(reply: PlanResponse) -> PlanResponse:
    return PlanResponse.model_validate(reply.model_dump())


@pytest.mark.parametrize(
    "changes",
    [
        pytest.param({"nb_steps": 5, "id": "a"}, id="max_steps"),
        pytest.param({"epsilon": 5.0, "nb_steps": 50}, id="collision"),
        pytest.param({"world": {"spheres": []}, "nb_steps": 3}, id="no obstacles"),
        pytest.param({"planner": "clfcbf"}, id="clfcbf"),
        pytest.param({"robot": "two_link", "start": [2.3469, 1.2722], "nb_steps": 20}, id="arm"),
    ],
)
def test_reply_holds_exactly_what_validation_would(
    executor: PlanExecutor, changes: dict[str, Any]
) -> None:
    reply = executor.plan(raw(**changes))
    assert reply.__dict__ == validated(reply).__dict__
    assert reply.model_dump_json() == validated(reply).model_dump_json()


def test_reply_of_numpy_scalars_and_non_finite_values_is_plain_json() -> None:
    nan, inf = float("nan"), float("inf")
    result = planners.PlanResult(
        status=planners.Status.DIVERGED,
        reason="diverged",
        path=np.array([[0.0, 1.0], [nan, inf]]),
        tool_path=np.array([[0.0, 1.0], [2.0, -inf]]),
        potential=np.array([1, 2], dtype=np.int64),
        clearance=np.array([0.5, nan]),
        steps=cast(int, np.int64(1)),
        min_clearance=cast(float, np.float64(0.5)),
        final_distance=cast(float, np.float64(nan)),
        goal_reached=cast(bool, np.bool_(False)),
        failed_step=cast(int, np.int64(1)),
        slack=np.array([0.25, nan]),
    )
    request = PlanRequest.model_validate(BASE)
    reply = PlanResponse.from_result(result, request, "w", cast(float, np.float64(0.125)))
    assert reply.__dict__ == validated(reply).__dict__
    assert json.loads(reply.model_dump_json()) == {
        **json.loads(validated(reply).model_dump_json()),
        "path": [[0.0, 1.0], [None, None]],
        "tool_path": [[0.0, 1.0], [2.0, None]],
        "potential": [1.0, 2.0],
        "clearance": [0.5, None],
        "slack": [0.25, None],
        "steps": 1,
        "final_distance": None,
        "failed_step": 1,
        "planning_time_s": 0.125,
    }
    assert {type(v) for v in (reply.steps, reply.failed_step)} == {int}
    assert type(reply.potential[0]) is float and type(reply.goal_reached) is bool


def test_unexpected_exception_is_internal() -> None:
    detail = error_detail(ZeroDivisionError("division by zero"))
    assert detail.code is ErrorCode.INTERNAL
    assert "ZeroDivisionError" in detail.message


def test_field_path_drops_union_tags() -> None:
    assert field_path(("world", "inline_world", "spheres", 2, "radius")) == (
        "world.spheres[2].radius"
    )
    assert field_path(("start", 0)) == "start[0]"
    assert field_path(()) is None


def test_reply_json_round_trip_is_exact(executor: PlanExecutor) -> None:
    request = {**BASE, "potential": {"shape": "quadratic", "repulsive_weight": 0.1}}
    reply = PlanResponse.model_validate_json(
        executor.plan(json.dumps(request).encode()).model_dump_json()
    )
    world = planners.load_world("sphereworld")
    problem = planners.Problem.create(
        robots.load("point"),
        world,
        BASE["start"],
        BASE["goal"],
        planners.PotentialParams(planners.Shape.QUADRATIC, 0.1),
    )
    result = planners.GradientPlanner(planners.DescentParams(0.01, 1000)).plan(problem)
    assert (reply.status, reply.steps, reply.reason) == (result.status, result.steps, result.reason)
    np.testing.assert_array_equal(reply.array("path"), result.path)
    np.testing.assert_array_equal(reply.array("tool_path"), result.tool_path)
    np.testing.assert_array_equal(reply.array("potential"), result.potential)
    np.testing.assert_array_equal(reply.array("clearance"), result.clearance)
    assert reply.worker == "test-worker"


def test_non_finite_reply_values_are_null(executor: PlanExecutor) -> None:
    reply = executor.plan(raw(world={"spheres": []}, nb_steps=3))
    body = json.loads(reply.model_dump_json())
    assert body["min_clearance"] is None
    assert body["clearance"] == [None] * len(body["path"])
    assert np.isnan(reply.array("clearance")).all()


@pytest.mark.parametrize(
    ("robot", "planner", "expected"),
    [
        ("point", "potential", planners.GRADIENT_DEFAULTS),
        ("point", "clfcbf", planners.CLFCBF_DEFAULTS),
        ("ur5", "clfcbf", planners.SPATIAL_CLFCBF_DEFAULTS),
    ],
)
def test_defaults_are_the_planners_classic_ones(
    robot: str, planner: str, expected: planners.DescentParams
) -> None:
    request = PlanRequest.model_validate({**BASE, "robot": robot, "planner": planner})
    defaults = planners.PLANNERS[planner].default_descent(robots.load(robot))
    # The service's compute deadline applies unless a request sets a shorter one.
    assert request.descent_params(defaults) == replace(expected, time_limit=MAX_TIME_LIMIT_S)
    assert request.potential.params() == planners.PotentialParams()
    assert request.clfcbf_params() == planners.ClfCbfParams()
    assert request.world == "sphereworld"


def test_the_request_names_the_planners_of_the_registry() -> None:
    assert set(get_args(LocalPlannerName)) == set(planners.PLANNER_NAMES)
    assert set(get_args(PlannerName)) == {*planners.PLANNER_NAMES, RrtConnectPlanner.name}


def test_schemas_describe_the_messages() -> None:
    found = schemas()
    assert found["request"] == PlanRequest.model_json_schema()
    assert found["response"] == PlanResponse.model_json_schema()
    assert found["caps"] == {
        "max_request_bytes": MAX_REQUEST_BYTES,
        "max_json_depth": MAX_JSON_DEPTH,
        "max_nb_steps": MAX_NB_STEPS,
        "max_obstacles": MAX_OBSTACLES,
        "max_time_limit_s": MAX_TIME_LIMIT_S,
        "max_pending_plans": MAX_PENDING_PLANS,
        "max_sweep_cells": MAX_SWEEP_CELLS,
    }
    assert found["sweep_request"] == SweepRequest.model_json_schema()
    assert found["sweep_response"] == SweepResponse.model_json_schema()
    assert found["cancel_request"]["properties"]["request"]["pattern"] == "^[0-9a-f]{32}$"
    assert set(found["cancel_reply"]["required"]) == {"request", "cancelled", "worker"}
    assert set(found["selftest"]["required"]) == {
        "worker",
        "passed",
        "checks",
        "seconds",
        "versions",
    }
    assert found["request"]["properties"]["nb_steps"]["maximum"] == MAX_NB_STEPS
    assert set(found["request"]["required"]) == {"robot", "planner", "start", "goal"}
    json.dumps(found, allow_nan=False)


def test_robots_reply_lists_joints_and_tool_frames(executor: PlanExecutor) -> None:
    listed = {r.name: r for r in executor.robots_reply.robots}
    assert sorted(listed) == robots.names()
    arm = robots.load("two_link")
    info = listed["two_link"]
    assert (info.nq, info.task_dim, info.tool_frame) == (arm.nq, 2, arm.tool_frame)
    assert [j.name for j in info.joints] == arm.joint_names
    assert [j.lower for j in info.joints] == arm.lower_limits.tolist()
    assert [j.upper for j in info.joints] == arm.upper_limits.tolist()


def test_encode_request_accepts_numpy_and_keeps_nan() -> None:
    body = json.loads(encode_request({**BASE, "start": np.array([np.nan, 1.5])}))
    assert np.isnan(body["start"][0]) and body["start"][1] == 1.5
    model = PlanRequest.model_validate(BASE)
    assert json.loads(encode_request(model))["robot"] == "point"
    assert encode_request("{oops") == b"{oops"


def test_service_settings_default_to_a_loopback_peer_without_multicast() -> None:
    settings = SessionSettings.for_service()
    config = settings.config()
    assert json.loads(config.get_json("mode")) == "peer"
    assert json.loads(config.get_json("listen/endpoints")) == [DEFAULT_ENDPOINT]
    assert json.loads(config.get_json("scouting/multicast/enabled")) is False
    worker = settings.as_client_of("tcp/127.0.0.1:9")
    assert worker.effective_mode() == "client"
    assert SessionSettings.from_json(worker.to_json()) == worker
    client = SessionSettings.for_client(connect=("tcp/127.0.0.1:9",))
    assert json.loads(client.config().get_json("connect/endpoints")) == ["tcp/127.0.0.1:9"]


def test_sessions_without_a_config_file_reconnect_quickly_and_a_config_file_decides() -> None:
    for settings in (
        SessionSettings.for_service(),
        SessionSettings.for_service(mode="router", listen=("tcp/127.0.0.1:9",)),
        SessionSettings.for_client(connect=("tcp/127.0.0.1:9",)),
        SessionSettings.for_service().as_client_of("tcp/127.0.0.1:9"),
    ):
        config = settings.config()
        assert json.loads(config.get_json("transport/link/tx/lease")) == RECONNECTING.lease_ms
        assert json.loads(config.get_json("connect/retry")) == {
            "period_init_ms": RECONNECTING.retry_init_ms,
            "period_max_ms": RECONNECTING.retry_max_ms,
            "period_increase_factor": RECONNECTING.retry_factor,
        }
        assert SessionSettings.from_json(settings.to_json()) == settings
    assert RECONNECTING.lease_ms < 10_000  # shorter than zenoh's own default
    filed = SessionSettings.for_client(config_file=DEPLOY / "client.json5").config()
    assert json.loads(filed.get_json("transport/link/tx/lease")) == RECONNECTING.lease_ms
    assert json.loads(filed.get_json("connect/retry"))["period_max_ms"] == RECONNECTING.retry_max_ms
    bare = SessionSettings(connect=("tcp/127.0.0.1:9",)).config()
    assert json.loads(bare.get_json("connect/retry")) is None


def test_the_backoff_doubles_to_its_cap_with_jitter_from_its_own_generator() -> None:
    backoff = Backoff(base_s=0.05, max_s=0.4, rng=random.Random(7))
    assert [backoff.ceiling(n) for n in range(1, 6)] == [0.05, 0.1, 0.2, 0.4, 0.4]
    global_state = random.getstate()
    delays = [[backoff.delay(n) for _ in range(200)] for n in range(1, 6)]
    assert random.getstate() == global_state
    for n, drawn in enumerate(delays, start=1):
        ceiling = backoff.ceiling(n)
        assert all(ceiling / 2 <= d <= ceiling for d in drawn)
        assert len(set(drawn)) == len(drawn)  # spread, not one value
    again = Backoff(base_s=0.05, max_s=0.4, rng=random.Random(7))
    assert [again.delay(1) for _ in range(200)] == delays[0]
    assert Backoff().rng is not Backoff().rng


def test_deadlines_cancel_a_query_when_its_wait_runs_out_and_a_later_one_moves_it() -> None:
    deadlines = Deadlines()
    try:
        start = time.monotonic()
        short = deadlines.watch(zenoh.CancellationToken(), start + 0.05)
        moved = deadlines.watch(zenoh.CancellationToken(), start + 0.05)
        moved.extend(start + 0.5)
        moved.extend(start + 0.1)  # an earlier one does not move it back
        ended = deadlines.watch(zenoh.CancellationToken(), start + 0.05)
        ended.end()
        for watch in (short, moved):
            give_up = time.monotonic() + 30.0
            while not watch.token.is_cancelled and time.monotonic() < give_up:
                time.sleep(0.01)
            assert watch.token.is_cancelled and watch.expired
        assert time.monotonic() >= start + 0.5  # the moved one waited for its new deadline
        assert not ended.token.is_cancelled and not ended.expired
    finally:
        deadlines.close()
    again = deadlines.watch(zenoh.CancellationToken(), time.monotonic())
    give_up = time.monotonic() + 30.0
    while not again.expired and time.monotonic() < give_up:
        time.sleep(0.01)
    assert again.expired  # a closed one starts its thread again
    deadlines.close()


def test_keys_under_a_prefix() -> None:
    keys = Keys("site/armplan")
    assert keys.shared(Endpoint.PLAN) == "site/armplan/plan"
    assert keys.worker("abc", Endpoint.HEALTH) == "site/armplan/worker/abc/health"
    assert keys.worker_of_token(keys.token("abc")) == "abc"
    assert keys.worker_of_token("site/armplan/worker/abc/plan") is None
    for bad in ("", "a/*", "a//b", "a/$x"):
        with pytest.raises(InvalidPrefixError):
            Keys(bad)


@dataclass(frozen=True)
class _Sample:
    key_expr: str
    kind: zenoh.SampleKind


def test_registry_spreads_requests_and_cancels_on_loss() -> None:
    keys = Keys()
    registry = WorkerRegistry(keys)

    def event(worker: str, kind: zenoh.SampleKind) -> None:
        registry.on_sample(cast(zenoh.Sample, _Sample(keys.token(worker), kind)))

    event("a", zenoh.SampleKind.PUT)
    event("b", zenoh.SampleKind.PUT)
    assert registry.wait_for(2, 0.0) == ["a", "b"]
    with registry.in_flight("a") as token_a:
        assert {registry.pick(set()) for _ in range(4)} == {"b"}
        assert registry.pick({"b"}) == "a"
        event("a", zenoh.SampleKind.DELETE)
        assert token_a.is_cancelled
        assert registry.pick(set()) == "b"
    assert registry.workers() == ["b"]
    event("b", zenoh.SampleKind.DELETE)
    assert registry.pick(set()) is None


def test_reserved_requests_count_at_once_so_concurrent_ones_spread() -> None:
    keys = Keys()
    registry = WorkerRegistry(keys)
    for worker in ("a", "b"):
        registry.on_sample(cast(zenoh.Sample, _Sample(keys.token(worker), zenoh.SampleKind.PUT)))
    with registry.in_flight("a"):
        # three requests reserved before any starts: b first, then one more to each
        held = [registry.reserve(set()) for _ in range(3)]
        workers = sorted(str(f.worker) for f in held if f is not None)
        assert workers == ["a", "b", "b"]
        for flight in held:
            assert flight is not None
            with flight as token:
                assert not token.is_cancelled
    # every request was withdrawn on exit: the counts are even again
    again = [registry.reserve(set()) for _ in range(2)]
    assert sorted(str(f.worker) for f in again if f is not None) == ["a", "b"]
