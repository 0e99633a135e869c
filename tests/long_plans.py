"""A slow plan the cancellation and progress tests share: the Panda among 64 boxes."""

from __future__ import annotations

from typing import Any

BOXES = [
    {
        "type": "box",
        "size": [0.04, 0.04, 0.04],
        "position": [0.2 + 0.6 * (i % 8) / 7.0, -0.3 + 0.6 * (i // 8) / 7.0, 1.2],
        "influence": 0.5,
    }
    for i in range(64)
]
"""A grid of 8 × 8 small boxes above the Panda: every body's rows are inside their influence."""


def long_plan(nb_steps: int, **options: Any) -> dict[str, Any]:
    """A Panda whole-body CLF-CBF plan among :data:`BOXES` toward a goal beyond its reach.

    It never meets its tolerance and its no-progress rule is off, so it takes all ``nb_steps``
    steps (~0.17 ms each: the capsule model, whose 39 bodies give 2,496 rows inside their
    influence).
    """
    return {
        "robot": "panda",
        "collision_model": "capsules",
        "planner": "clfcbf",
        "start": [0.0, 0.0, 0.0, -1.5, 0.0, 1.5, 0.8],
        "goal": [1.5, 0.0, 0.5],
        "world": {"spheres": [], "obstacles": BOXES},
        "nb_steps": nb_steps,
        "tolerance": 0.0,
        "progress_window": 0,
        **options,
    }
