"""3-D obstacles: point distances against closed forms, the extended world format."""

from __future__ import annotations

import numpy as np
import pytest

from planners import World, WorldFormatError

QUAT_Z90 = [0.0, 0.0, np.sin(np.pi / 4), np.cos(np.pi / 4)]  # 90 degrees about z, (x, y, z, w)
WORLD = World.from_dict(
    {
        "spheres": [{"center": [0, 0], "radius": -10, "influence": 1}],
        "obstacles": [
            {
                "type": "box",
                "size": [2, 4, 6],
                "position": [1, 2, 3],
                "orientation": QUAT_Z90,
                "influence": 0.5,
            },
            {
                "type": "capsule",
                "radius": 0.5,
                "length": 2,
                "position": [5, 0, 0],
                "rpy": [np.pi / 2, 0, 0],
                "influence": 0.5,
            },
            {
                "type": "cylinder",
                "radius": 0.5,
                "length": 2,
                "position": [-5, 0, 0],
                "influence": 0.5,
            },
            {"type": "sphere", "radius": 1.0, "position": [0, -5, 1], "influence": 0.5},
        ],
    }
)


def box_distance(p: np.ndarray) -> float:
    local = np.array([p[1] - 2, -(p[0] - 1), p[2] - 3])  # rotated by -90 degrees about z
    q = np.abs(local) - np.array([1.0, 2.0, 3.0])
    return float(np.linalg.norm(np.maximum(q, 0)) + min(q.max(), 0.0))


def capsule_distance(p: np.ndarray) -> float:
    # rpy (π/2, 0, 0) turns the local z axis onto -y.
    rel = p - np.array([5.0, 0.0, 0.0])
    t = np.clip(-rel[1], -1.0, 1.0)
    return float(np.linalg.norm(rel - np.array([0.0, -t, 0.0])) - 0.5)


def cylinder_distance(p: np.ndarray) -> float:
    rel = p - np.array([-5.0, 0.0, 0.0])
    dr, dz = np.hypot(rel[0], rel[1]) - 0.5, abs(rel[2]) - 1.0
    return float(np.hypot(max(dr, 0), max(dz, 0)) + min(max(dr, dz), 0.0))


def test_order_labels_and_influence() -> None:
    assert len(WORLD.spheres) == 2 and len(WORLD.solids) == 3
    assert [WORLD.label(i) for i in range(5)] == [
        "sphere 0",
        "sphere 1",
        "box 0",
        "capsule 1",
        "cylinder 2",
    ]
    np.testing.assert_array_equal(WORLD.influence, [1, 0.5, 0.5, 0.5, 0.5])


@pytest.mark.parametrize(
    ("index", "exact", "center"),
    [
        (2, box_distance, [1, 2, 3]),
        (3, capsule_distance, [5, 0, 0]),
        (4, cylinder_distance, [-5, 0, 0]),
    ],
)
def test_solid_distances_equal_closed_forms(index: int, exact: object, center: list[float]) -> None:
    rng = np.random.default_rng(index)
    inside = 0
    for offset in rng.uniform(-4, 4, size=(200, 3)):
        p = np.asarray(center, dtype=float) + offset
        d = WORLD.clearance(p).distance[index]
        assert d == pytest.approx(exact(p), abs=1e-6)  # type: ignore[operator]
        inside += d < 0
    assert inside > 0  # penetration covered


def test_gradients_match_finite_differences_outside() -> None:
    rng = np.random.default_rng(5)
    for p in rng.uniform(-7, 7, size=(30, 3)):
        clr = WORLD.clearance(p)
        for i in range(2, 5):
            if abs(clr.distance[i]) < 0.05:
                continue
            fd = [
                (WORLD.clearance(p + h).distance[i] - WORLD.clearance(p - h).distance[i]) / 2e-6
                for h in np.eye(3) * 1e-6
            ]
            np.testing.assert_allclose(clr.gradient[i], fd, atol=1e-4)


def test_world_roundtrips_with_obstacles() -> None:
    again = World.from_dict(WORLD.to_dict(dim=3))
    p = np.array([0.3, -1.2, 2.0])
    np.testing.assert_allclose(again.clearance(p).distance, WORLD.clearance(p).distance, atol=1e-9)


@pytest.mark.parametrize(
    ("obstacle", "message"),
    [
        ({"type": "torus", "influence": 1}, "obstacles[0].type = 'torus' is not allowed"),
        ({"type": "box", "size": [1, 2], "influence": 1}, "obstacles[0].size must have 3 values"),
        (
            {"type": "box", "size": [1, 2, 3], "orientation": [0, 0, 0, 2], "influence": 1},
            "obstacles[0].orientation must be a unit quaternion",
        ),
        (
            {"type": "capsule", "radius": -1, "length": 1, "influence": 1},
            "obstacles[0].radius = -1.0 is not allowed",
        ),
    ],
)
def test_bad_obstacles_name_the_field(obstacle: dict[str, object], message: str) -> None:
    with pytest.raises(WorldFormatError, match=message.replace("[", r"\[").replace("(", r"\(")):
        World.from_dict({"spheres": [], "obstacles": [obstacle]})
