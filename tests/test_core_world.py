"""Sphere worlds: coal signed distances against the closed forms."""

from __future__ import annotations

import numpy as np
import pytest

from planners import Sphere, World, WorldFormatError, load_world, shipped_worlds
from planners.exceptions import UnknownWorldError

CENTER = np.array([1.0, -2.0, 0.0])


def closed_form(x: np.ndarray, radius: float) -> tuple[float, np.ndarray]:
    offset = x - CENTER
    norm = float(np.linalg.norm(offset))
    grad = offset / norm if norm > 0 else np.zeros(3)
    if radius > 0:
        return norm - radius, grad
    return abs(radius) - norm, -grad


POINTS = {
    "outside": CENTER + np.array([3.0, 4.0, 0.0]),
    "inside": CENTER + np.array([0.3, -0.4, 0.0]),
    "on_surface": CENTER + 2.0 * np.array([0.6, 0.8, 0.0]),
    "center": CENTER.copy(),
    "outside_3d": CENTER + np.array([1.0, 2.0, 2.0]),
}


@pytest.mark.parametrize("radius", [2.0, -2.0], ids=["filled", "hollow"])
@pytest.mark.parametrize("where", sorted(POINTS))
def test_signed_distance_and_gradient_equal_closed_form(radius: float, where: str) -> None:
    world = World(spheres=(Sphere(CENTER.copy(), radius, 1.0),))
    x = POINTS[where]
    clearance = world.clearance(x)
    d, grad = closed_form(x, radius)
    assert clearance.distance[0] == pytest.approx(d, abs=1e-12)
    np.testing.assert_allclose(clearance.gradient[0], grad, atol=1e-12)


def test_hollow_is_the_negated_filled_sphere() -> None:
    rng = np.random.default_rng(5)
    filled = World(spheres=(Sphere(CENTER.copy(), 2.0, 1.0),))
    hollow = World(spheres=(Sphere(CENTER.copy(), -2.0, 1.0),))
    for x in rng.uniform(-5, 5, size=(50, 3)):
        a, b = filled.clearance(x), hollow.clearance(x)
        np.testing.assert_allclose(a.distance, -b.distance, atol=1e-12)
        np.testing.assert_allclose(a.gradient, -b.gradient, atol=1e-12)


def test_gradient_matches_finite_differences() -> None:
    world = load_world("sphereworld")
    rng = np.random.default_rng(9)
    h = 1e-6
    for x in rng.uniform(-9, 9, size=(30, 2)):
        p = np.array([x[0], x[1], 0.0])
        fd = np.column_stack(
            [
                (world.clearance(p + h * e).distance - world.clearance(p - h * e).distance)
                / (2 * h)
                for e in np.eye(3)
            ]
        )
        np.testing.assert_allclose(world.clearance(p).gradient, fd, atol=1e-6)


def test_shipped_sphereworld_holds_the_classic_data() -> None:
    assert "sphereworld" in shipped_worlds()
    world = load_world("sphereworld")
    table = [((0, 0), -10, 1), ((3.75, 0), 3, 1), ((0, -5), 1.5, 1), ((-3.75, 3.75), 2.5, 1)]
    for sphere, (center, radius, influence) in zip(world.spheres, table, strict=True):
        np.testing.assert_array_equal(sphere.center, [*center, 0.0])
        assert (sphere.radius, sphere.influence) == (radius, influence)
    np.testing.assert_array_equal(world.goals[:, :2], [[7.25, 0.0], [8.25, 0.0]])
    assert world.starts.shape == (5, 3)
    np.testing.assert_array_equal(world.theta_starts[4], [-1.69353791, -2.82227652])
    d_g1 = world.clearance(world.goals[0]).distance
    assert d_g1[1] == pytest.approx(0.5)


def test_world_roundtrips_through_the_file_format() -> None:
    world = load_world("sphereworld")
    again = World.from_dict(world.to_dict())
    for a, b in zip(world.spheres, again.spheres, strict=True):
        np.testing.assert_array_equal(a.center, b.center)
        assert (a.radius, a.influence) == (b.radius, b.influence)


@pytest.mark.parametrize(
    ("data", "field", "message"),
    [
        ({}, "spheres", "spheres must be a list of spheres"),
        (
            {"spheres": [{"center": [0, 0], "influence": 1}]},
            "spheres[0]",
            "spheres[0] must be an object with center and radius (influence and name optional)",
        ),
        (
            {"spheres": [{"center": [0, 0], "radius": 0, "influence": 1}]},
            "spheres[0].radius",
            "spheres[0].radius = 0.0 is not allowed; radius must be a finite non-zero number "
            "(negative for a hollow sphere)",
        ),
        (
            {"spheres": [{"center": [0, 0], "radius": 1, "influence": -1}]},
            "spheres[0].influence",
            "spheres[0].influence = -1.0 is not allowed; influence must be a finite number > 0",
        ),
        (
            {"spheres": [{"center": [0, 0, 0, 0], "radius": 1, "influence": 1}]},
            "spheres[0].center",
            "spheres[0].center must have 2 or 3 values, got 4",
        ),
    ],
)
def test_bad_world_names_the_field(data: dict[str, object], field: str, message: str) -> None:
    with pytest.raises(WorldFormatError) as info:
        World.from_dict(data)
    assert info.value.field == field
    assert str(info.value) == message


def test_unknown_world_lists_shipped_worlds() -> None:
    with pytest.raises(UnknownWorldError) as info:
        load_world("moon")
    assert str(info.value) == "world = 'moon' is not allowed; choose one of: sphereworld"
