"""Robots: Pinocchio kinematics against the closed forms of the sphere-world arm."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from urdf_documents import TOOL, one_joint

import robots
from robots.outlines import convex_pieces, link1_outline, link2_outline

L = 5.0


def analytic_jacobian(theta: np.ndarray) -> np.ndarray:
    t1, t12 = theta[0], theta[0] + theta[1]
    return np.array(
        [
            [-L * np.sin(t12) - L * np.sin(t1), -L * np.sin(t12)],
            [L * np.cos(t12) + L * np.cos(t1), L * np.cos(t12)],
        ]
    )


def analytic_tool(theta: np.ndarray) -> np.ndarray:
    t1, t12 = theta[0], theta[0] + theta[1]
    return np.array([L * np.cos(t12) + L * np.cos(t1), L * np.sin(t12) + L * np.sin(t1)])


@pytest.fixture(scope="module")
def two_link() -> robots.Robot:
    return robots.load("two_link")


@pytest.fixture(scope="module")
def point() -> robots.Robot:
    return robots.load("point")


def test_names_lists_both_planar_robots() -> None:
    assert robots.names() == ["panda", "point", "two_link", "ur5"]


def test_unknown_robot_lists_known_names() -> None:
    with pytest.raises(robots.UnknownRobotError) as info:
        robots.load("three_link")
    assert str(info.value) == (
        "unknown robot 'three_link'; known robots: panda, point, two_link, ur5"
    )


def test_two_link_jacobian_check_value(two_link: robots.Robot) -> None:
    velocity = two_link.tool_jacobian([0.0, 1.0])[:2] @ np.array([1.0, 0.0])
    np.testing.assert_allclose(velocity, [-4.2074, 7.7015], atol=5e-5)


def test_two_link_jacobian_equals_analytic_formula(two_link: robots.Robot) -> None:
    rng = np.random.default_rng(20261213)
    for theta in rng.uniform(-np.pi, np.pi, size=(100, 2)):
        jac = two_link.tool_jacobian(theta)
        np.testing.assert_allclose(jac[:2], analytic_jacobian(theta), atol=1e-12)
        np.testing.assert_allclose(jac[2], 0.0, atol=1e-12)


def test_two_link_forward_kinematics_equals_closed_form(two_link: robots.Robot) -> None:
    rng = np.random.default_rng(7)
    for theta in rng.uniform(-np.pi, np.pi, size=(100, 2)):
        pos = two_link.tool_position(theta)
        np.testing.assert_allclose(pos[:2], analytic_tool(theta), atol=1e-12)
        assert pos[2] == 0.0


def test_two_link_jacobian_matches_finite_differences(two_link: robots.Robot) -> None:
    rng = np.random.default_rng(3)
    h = 1e-6
    for theta in rng.uniform(-np.pi, np.pi, size=(10, 2)):
        fd = np.column_stack(
            [
                (two_link.tool_position(theta + h * e) - two_link.tool_position(theta - h * e))
                / (2 * h)
                for e in np.eye(2)
            ]
        )
        np.testing.assert_allclose(two_link.tool_jacobian(theta), fd, atol=1e-7)


def test_point_robot_jacobian_is_identity_and_tool_is_the_point(point: robots.Robot) -> None:
    rng = np.random.default_rng(11)
    for q in rng.uniform(-10, 10, size=(20, 2)):
        kin = point.kinematics(q)
        np.testing.assert_array_equal(kin.jacobian, np.vstack([np.eye(2), np.zeros((1, 2))]))
        np.testing.assert_allclose(kin.position, [q[0], q[1], 0.0], atol=1e-15)


def test_robot_description(two_link: robots.Robot, point: robots.Robot) -> None:
    assert two_link.joint_names == ["joint1", "joint2"]
    assert point.joint_names == ["joint_x", "joint_y"]
    assert (two_link.nq, two_link.nv, two_link.task_dim) == (2, 2, 2)
    np.testing.assert_allclose(two_link.upper_limits, [2 * np.pi, np.pi])
    assert two_link.tool_frame == "tool"


@pytest.mark.parametrize(
    ("values", "error", "message"),
    [
        ([0.0], robots.WrongDimensionError, "start must have 2 values, got 1"),
        (
            [0.0, float("nan")],
            robots.NonFiniteError,
            "start must be finite numbers, got [0.0, nan]",
        ),
        (
            [0.0, 4.0],
            robots.OutOfLimitsError,
            "start: joint 'joint2' = 4 is outside its limits [-3.14159, 3.14159]",
        ),
    ],
)
def test_check_configuration_names_field_and_allowed_values(
    two_link: robots.Robot, values: list[float], error: type[Exception], message: str
) -> None:
    with pytest.raises(error) as info:
        two_link.check_configuration(values, "start")
    assert str(info.value) == message
    assert info.value.field == "start"  # type: ignore[attr-defined]


def test_task_point_pads_planar_goals(point: robots.Robot) -> None:
    np.testing.assert_array_equal(point.task_point([1.0, 2.0]), [1.0, 2.0, 0.0])
    with pytest.raises(robots.WrongDimensionError, match="goal must have 2 values, got 3"):
        point.task_point([1.0, 2.0, 3.0])


def test_two_link_collision_meshes_follow_the_link_outlines(two_link: robots.Robot) -> None:
    pieces = convex_pieces()
    by_mesh = {Path(g.meshPath).stem: g for g in two_link.collision_model.geometryObjects}
    assert sorted(by_mesh) == sorted(pieces)
    union: dict[int, list[np.ndarray]] = {1: [], 2: []}
    for name, polygon in pieces.items():
        geom = by_mesh[name]
        xy = np.unique(np.round(np.asarray(geom.geometry.vertices())[:, :2], 9), axis=0)
        np.testing.assert_allclose(xy, np.unique(np.round(polygon, 9), axis=0), atol=1e-9)
        union[geom.parentJoint].append(xy)
    for joint, outline in ((1, link1_outline()), (2, link2_outline())):
        points = np.unique(np.vstack(union[joint]), axis=0)
        np.testing.assert_allclose(points, np.unique(np.round(outline, 9), axis=0), atol=1e-9)


def test_a_one_joint_arm_has_jacobians_of_one_column(tmp_path: Path) -> None:
    urdf = tmp_path / "one.urdf"
    urdf.write_text(one_joint("<box size='0.1 0.1 0.1'/>"))
    arm = robots.load_urdf(urdf, TOOL)
    q = np.array([0.7])
    state = arm.kinematics(q)
    assert state.jacobian.shape == (3, 1) and arm.tool_twist_jacobian(state).shape == (6, 1)
    assert arm.joint_jacobians(state)[1].shape == (arm.model.njoints, 6, 1)
    h = 1e-6
    numeric = (arm.tool_position(q + h) - arm.tool_position(q - h)) / (2 * h)
    np.testing.assert_allclose(state.jacobian[:, 0], numeric, atol=1e-8)
    np.testing.assert_allclose(state.jacobian[:, 0], 0.5 * np.array([-np.sin(0.7), np.cos(0.7), 0]))
