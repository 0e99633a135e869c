"""Potentials: every gradient against central finite differences."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import pytest

import robots
from planners import (
    Attractive,
    JointPotential,
    Repulsive,
    Shape,
    Sphere,
    Total,
    World,
    load_world,
)
from planners.exceptions import UnknownChoiceError

H = 1e-6
WORLD = load_world("sphereworld")
GOAL = np.array([8.25, 0.0, 0.0])


def central_difference(f: Callable[[np.ndarray], float], x: np.ndarray) -> np.ndarray:
    return np.array([(f(x + H * e) - f(x - H * e)) / (2 * H) for e in np.eye(x.size)])


def planar_points(n: int, seed: int) -> list[np.ndarray]:
    """Random points of the free space of the sphere world, z = 0."""
    rng = np.random.default_rng(seed)
    out: list[np.ndarray] = []
    while len(out) < n:
        x = np.array([*rng.uniform(-9.5, 9.5, 2), 0.0])
        if WORLD.clearance(x).minimum > 0.05:
            out.append(x)
    return out


def influence_points(n: int, seed: int) -> list[np.ndarray]:
    """Points inside some sphere's influence region (where U_rep is not zero)."""
    rng = np.random.default_rng(seed)
    out: list[np.ndarray] = []
    while len(out) < n:
        x = np.array([*rng.uniform(-9.9, 9.9, 2), 0.0])
        d = WORLD.clearance(x).distance
        if d.min() > 0.05 and np.any(d < 0.95):
            out.append(x)
    return out


@pytest.mark.parametrize("shape", [Shape.CONIC, Shape.QUADRATIC])
def test_attractive_gradient_matches_finite_differences(shape: Shape) -> None:
    att = Attractive(GOAL, shape)
    for x in planar_points(20, 1):
        np.testing.assert_allclose(att.gradient(x), central_difference(att.value, x), atol=1e-6)


@pytest.mark.parametrize("shape", [Shape.CONIC, Shape.QUADRATIC])
def test_attractive_is_zero_with_zero_gradient_at_the_goal(shape: Shape) -> None:
    value = Attractive(GOAL, shape).compute(GOAL)
    assert value.value == 0.0
    np.testing.assert_array_equal(value.gradient, 0.0)


def test_attractive_values_are_the_closed_forms() -> None:
    x = GOAL + np.array([3.0, 4.0, 0.0])
    assert Attractive(GOAL, Shape.CONIC).value(x) == pytest.approx(5.0)
    assert Attractive(GOAL, Shape.QUADRATIC).value(x) == pytest.approx(25.0)


def test_repulsive_gradient_matches_finite_differences() -> None:
    rep = Repulsive(WORLD)
    for x in influence_points(30, 2):
        assert rep.value(x) > 0.0
        np.testing.assert_allclose(
            rep.gradient(x), central_difference(rep.value, x), rtol=1e-5, atol=1e-6
        )


def test_repulsive_value_is_the_closed_form() -> None:
    sphere = Sphere(np.zeros(3), 1.0, 2.0)
    rep = Repulsive(World(spheres=(sphere,)))
    x = np.array([1.5, 0.0, 0.0])
    assert rep.value(x) == pytest.approx(0.5 * (1 / 0.5 - 1 / 2.0) ** 2)
    assert rep.value(np.array([3.0, 0.0, 0.0])) == 0.0
    assert rep.value(np.array([3.5, 0.0, 0.0])) == 0.0


@pytest.mark.parametrize("x", [[1.0, 0.0, 0.0], [0.5, 0.0, 0.0], [0.0, 0.0, 0.0]])
def test_repulsive_is_nan_where_undefined(x: list[float]) -> None:
    rep = Repulsive(World(spheres=(Sphere(np.zeros(3), 1.0, 2.0),)))
    value = rep.compute(np.array(x))
    assert np.isnan(value.value)
    assert np.all(np.isnan(value.gradient))


@pytest.mark.parametrize("shape", [Shape.CONIC, Shape.QUADRATIC])
def test_total_gradient_matches_finite_differences(shape: Shape) -> None:
    total = Total(Attractive(GOAL, shape), Repulsive(WORLD), 0.7)
    for x in influence_points(20, 3) + planar_points(10, 4):
        np.testing.assert_allclose(
            total.gradient(x), central_difference(total.value, x), rtol=1e-5, atol=1e-6
        )
        expected = Attractive(GOAL, shape).value(x) + 0.7 * Repulsive(WORLD).value(x)
        assert total.value(x) == pytest.approx(expected)


@pytest.mark.parametrize("name", ["point", "two_link"])
@pytest.mark.parametrize("shape", [Shape.CONIC, Shape.QUADRATIC])
def test_pulled_back_gradient_matches_finite_differences(name: str, shape: Shape) -> None:
    robot = robots.load(name)
    joint = JointPotential(robot, Total(Attractive(GOAL, shape), Repulsive(WORLD), 0.3))
    rng = np.random.default_rng(12)
    checked = 0
    while checked < 15:
        q = rng.uniform(-3.0, 3.0, 2) * (3.0 if name == "point" else 1.0)
        if WORLD.clearance(robot.tool_position(q)).minimum < 0.05:
            continue
        value = joint.compute(q)
        fd = central_difference(lambda v: joint.compute(v).value, q)
        np.testing.assert_allclose(value.gradient, fd, rtol=1e-5, atol=1e-5)
        checked += 1


def test_unknown_shape_lists_the_choices() -> None:
    with pytest.raises(UnknownChoiceError) as info:
        Attractive(GOAL, "cubic")
    assert str(info.value) == (
        "potential.shape = 'cubic' is not allowed; choose one of: conic, quadratic"
    )
    assert info.value.field == "potential.shape"
