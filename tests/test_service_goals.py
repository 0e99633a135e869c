"""Goals in the service's protocol: every goal form through the in-process executor, and
the structured errors of goals it cannot take."""

from __future__ import annotations

import json
from typing import Any

import numpy as np
import pinocchio as pin
import pytest
from numpy.typing import ArrayLike

import robots
from service.errors import error_detail
from service.planning import PlanExecutor
from service.protocol import ErrorCode, PlanResponse, schemas

PANDA = robots.load("panda")
START = [0.0, -0.6, 0.0, -2.2, 0.0, 1.6, 0.8]
GOAL_FORMS = "goal must be a tool position [x, y(, z)] or an object with position, orientation"


def tool_pose(q: ArrayLike, frame: str = "panda_hand_tcp") -> pin.SE3:
    """Pose of ``frame`` at ``q`` on a fresh data."""
    data = PANDA.model.createData()
    pin.framesForwardKinematics(PANDA.model, data, np.asarray(q, dtype=float))
    return pin.SE3(data.oMf[PANDA.model.getFrameId(frame)])


GOAL_Q = [0.2, -0.4, 0.1, -2.0, 0.1, 1.8, 0.6]
TARGET = tool_pose(GOAL_Q)
QUAT = [float(v) for v in pin.Quaternion(TARGET.rotation).coeffs()]  # x, y, z, w
RPY = [float(v) for v in pin.rpy.matrixToRpy(TARGET.rotation)]
POSITION = [float(v) for v in TARGET.translation]


@pytest.fixture(scope="module")
def executor() -> PlanExecutor:
    return PlanExecutor("goals")


def payload(**changes: Any) -> bytes:
    """A Panda CLF-CBF request in an empty world, with ``changes``."""
    base: dict[str, Any] = {
        "robot": "panda",
        "planner": "clfcbf",
        "start": START,
        "goal": POSITION,
        "world": {"spheres": []},
    }
    return json.dumps({**base, **changes}).encode()


def angle(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.linalg.norm(pin.log3(a.T @ b)))


FORMS: list[tuple[str, dict[str, Any], str]] = [
    ("position list", {"goal": POSITION}, "position"),
    ("position object", {"goal": {"position": POSITION}}, "position"),
    ("pose quaternion", {"goal": {"position": POSITION, "orientation": QUAT}}, "pose"),
    ("pose rpy", {"goal": {"position": POSITION, "rpy": RPY}}, "pose"),
    ("orientation only", {"goal": {"orientation": QUAT}}, "orientation"),
    ("rpy only", {"goal": {"rpy": RPY}}, "orientation"),
    ("configuration", {"goal": {"configuration": GOAL_Q}}, "configuration"),
    (
        "other frame",
        {"goal": [float(v) for v in tool_pose(GOAL_Q, "panda_link7").translation],
         "tool_frame": "panda_link7"},
        "position",
    ),
]  # fmt: skip


@pytest.mark.parametrize(("changes", "kind"), [pytest.param(c, k, id=n) for n, c, k in FORMS])
def test_every_goal_form_is_planned(
    executor: PlanExecutor, changes: dict[str, Any], kind: str
) -> None:
    reply: PlanResponse = executor.plan(payload(**changes))
    assert reply.goal_kind == kind
    assert reply.status == "converged", reply.reason
    assert reply.tool_frame == changes.get("tool_frame", "panda_hand_tcp")
    assert reply.tool_frame is not None
    end = tool_pose(np.asarray(reply.path[-1], dtype=float), reply.tool_frame)
    goal = changes["goal"]
    position = goal if isinstance(goal, list) else goal.get("position")
    if position is not None:
        assert float(np.linalg.norm(end.translation - np.asarray(position))) <= 1e-3
        assert reply.final_distance is not None and reply.final_distance <= 1e-3
    if kind in ("pose", "orientation"):
        assert angle(end.rotation, TARGET.rotation) <= 0.01
        assert reply.final_orientation_error is not None
        assert reply.final_orientation_error <= 0.01
    else:
        assert reply.final_orientation_error is None
    if kind == "configuration":
        assert reply.final_joint_error is not None and reply.final_joint_error <= 1e-3
        assert float(np.abs(np.asarray(reply.path[-1]) - GOAL_Q).max()) <= 1e-3
    else:
        assert reply.final_joint_error is None


def test_tolerances_of_the_request_are_the_ones_in_force(executor: PlanExecutor) -> None:
    loose = executor.plan(
        payload(
            goal={"position": POSITION, "orientation": QUAT},
            goal_tolerance=0.02,
            orientation_tolerance=0.1,
        )
    )
    tight = executor.plan(payload(goal={"position": POSITION, "orientation": QUAT}))
    assert loose.status == tight.status == "converged"
    assert len(loose.path) < len(tight.path)
    assert loose.final_distance is not None and 1e-3 < loose.final_distance <= 0.02
    joint = executor.plan(payload(goal={"configuration": GOAL_Q}, joint_tolerance=0.05))
    assert joint.status == "converged"
    assert joint.final_joint_error is not None and 1e-3 < joint.final_joint_error <= 0.05


def detail_of(executor: PlanExecutor, data: bytes) -> Any:
    """The error detail of a request the executor refuses."""
    with pytest.raises(Exception) as caught:
        executor.plan(data)
    return error_detail(caught.value)


def test_orientation_and_rpy_together_are_refused(executor: PlanExecutor) -> None:
    goal = {"position": POSITION, "orientation": QUAT, "rpy": RPY}
    detail = detail_of(executor, payload(goal=goal))
    assert detail.code is ErrorCode.INVALID_REQUEST
    assert "give orientation or rpy, not both" in detail.message
    # The same field as a zero quaternion's (goals.InvalidGoalError) names.
    assert detail.field == "goal.orientation", detail.field


def test_configuration_with_a_position_is_refused(executor: PlanExecutor) -> None:
    detail = detail_of(executor, payload(goal={"position": POSITION, "configuration": GOAL_Q}))
    assert detail.code is ErrorCode.INVALID_REQUEST
    assert "a configuration goal takes no position, orientation or rpy" in detail.message
    assert detail.field == "goal.configuration", detail.field


def test_an_empty_goal_object_is_refused(executor: PlanExecutor) -> None:
    detail = detail_of(executor, payload(goal={}))
    assert detail.code is ErrorCode.INVALID_REQUEST
    assert "position, orientation, rpy (a pose) or configuration" in detail.message
    assert detail.field is not None and detail.field.startswith("goal")


@pytest.mark.parametrize("goal", ["home", 3, 0.5, True, None])
def test_a_goal_neither_list_nor_object_names_the_goal_forms(
    executor: PlanExecutor, goal: Any
) -> None:
    detail = detail_of(executor, payload(goal=goal))
    assert detail.code is ErrorCode.INVALID_REQUEST
    assert detail.field == "goal"
    assert GOAL_FORMS in detail.message and "configuration" in detail.message


@pytest.mark.parametrize("size", [2, 4])
def test_a_goal_list_of_the_wrong_size_is_wrong_dimension(
    executor: PlanExecutor, size: int
) -> None:
    detail = detail_of(executor, payload(goal=[0.4] * size))
    assert (detail.code, detail.field) == (ErrorCode.WRONG_DIMENSION, "goal")
    assert detail.message == f"goal must have 3 values, got {size}"


def test_a_configuration_of_the_wrong_size_or_out_of_limits(executor: PlanExecutor) -> None:
    size = detail_of(executor, payload(goal={"configuration": GOAL_Q[:6]}))
    assert (size.code, size.field) == (ErrorCode.WRONG_DIMENSION, "goal.configuration")
    beyond = list(GOAL_Q)
    beyond[0] = 5.0
    limits = detail_of(executor, payload(goal={"configuration": beyond}))
    assert (limits.code, limits.field) == (ErrorCode.OUT_OF_LIMITS, "goal.configuration")
    assert "panda_joint1" in limits.message


def test_a_zero_quaternion_is_refused_with_its_field(executor: PlanExecutor) -> None:
    detail = detail_of(executor, payload(goal={"orientation": [0.0, 0.0, 0.0, 0.0]}))
    assert (detail.code, detail.field) == (ErrorCode.INVALID_REQUEST, "goal.orientation")
    assert "norm > 0" in detail.message


def test_an_orientation_on_a_planar_robot_is_refused(executor: PlanExecutor) -> None:
    data = json.dumps(
        {
            "robot": "two_link",
            "planner": "clfcbf",
            "start": [-2.951, 1.3],
            "goal": {"position": [1.0, 1.0], "rpy": [0.0, 0.0, 0.5]},
        }
    ).encode()
    detail = detail_of(executor, data)
    assert (detail.code, detail.field) == (ErrorCode.INVALID_REQUEST, "goal.orientation")
    assert "planar" in detail.message


def test_an_unknown_tool_frame_lists_the_frames(executor: PlanExecutor) -> None:
    detail = detail_of(executor, payload(tool_frame="no_such_frame"))
    assert (detail.code, detail.field) == (ErrorCode.INVALID_REQUEST, "tool_frame")
    frames = [str(f.name) for f in PANDA.model.frames]
    assert detail.allowed == frames
    assert "'no_such_frame'" in detail.message and "panda_hand_tcp" in detail.message


@pytest.mark.parametrize("value", [-1, -0.001])
def test_a_negative_margin_is_refused(executor: PlanExecutor, value: float) -> None:
    detail = detail_of(executor, payload(margin=value))
    assert (detail.code, detail.field) == (ErrorCode.INVALID_REQUEST, "margin")
    assert detail.message.startswith("margin: ")


@pytest.mark.parametrize(
    "field", ["orientation_tolerance", "joint_tolerance", "orientation_weight", "goal_tolerance"]
)
def test_non_positive_tolerances_and_weights_are_refused(
    executor: PlanExecutor, field: str
) -> None:
    detail = detail_of(executor, payload(**{field: 0}))
    assert (detail.code, detail.field) == (ErrorCode.INVALID_REQUEST, field)


def test_margin_and_self_collision_of_the_request_are_in_force(executor: PlanExecutor) -> None:
    reply = executor.plan(payload(margin=0.02, self_collision=False))
    assert reply.margin == 0.02 and reply.self_collision is False
    default = executor.plan(payload())
    assert default.margin == 0.01 and default.self_collision is True
    tool = executor.plan(payload(protect="tool"))
    assert tool.self_collision is False


def test_the_schema_holds_the_new_fields() -> None:
    found = schemas()
    request = found["request"]["properties"]
    for name in (
        "tool_frame",
        "orientation_tolerance",
        "joint_tolerance",
        "orientation_weight",
        "margin",
        "self_collision",
        "goal_tolerance",
    ):
        assert name in request and request[name].get("description"), name
    goal_text = json.dumps(found["request"])
    for name in ("orientation", "rpy", "configuration"):
        assert f'"{name}"' in goal_text
    response = found["response"]["properties"]
    for name in (
        "final_orientation_error",
        "final_joint_error",
        "goal_kind",
        "tool_frame",
        "margin",
        "self_collision",
    ):
        assert name in response, name
    kinds = json.dumps(response["goal_kind"])
    for kind in ("position", "pose", "orientation", "configuration"):
        assert f'"{kind}"' in kinds


@pytest.mark.parametrize(
    ("data", "code", "field"),
    [
        (b'{"goal": [NaN, 0, 0.4]}', ErrorCode.NON_FINITE, "goal[0]"),
        (b'{"goal": {"position": [0.4, NaN, 0.4]}}', ErrorCode.NON_FINITE, "goal.position[1]"),
        (b'{"goal": [0.4, "a", 0.4]}', ErrorCode.INVALID_REQUEST, "goal[1]"),
        (b'{"goal": {"position": [0.4, 0.1]}}', ErrorCode.WRONG_DIMENSION, "goal.position"),
        (b'{"goal": {"rpy": [0.1, 0.2]}}', ErrorCode.INVALID_REQUEST, "goal.rpy"),
    ],
)
def test_goal_errors_name_the_field_without_union_tags(
    executor: PlanExecutor, data: bytes, code: ErrorCode, field: str
) -> None:
    changes = json.loads(data.replace(b"NaN", b'"__nan__"'))
    text = payload(**changes).replace(b'"__nan__"', b"NaN")
    detail = detail_of(executor, text)
    assert (detail.code, detail.field) == (code, field), detail.message
    assert detail.message.startswith(field) or field in detail.message
