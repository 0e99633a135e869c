"""Distances in messages: metres apart, a real depth, or "in contact" when coal gave none."""

from __future__ import annotations

import numpy as np
import pytest

from robots.distance_text import apart_text, distance_text, measured

COAL_FAILED_DEPTH = -float(np.finfo(np.float64).max)
"""What coal returns when its penetration search fails: -1.798e+308."""


@pytest.mark.parametrize("value", [COAL_FAILED_DEPTH, -1e301, -np.inf, np.nan])
def test_a_depth_coal_could_not_measure_reads_in_contact(value: float) -> None:
    assert not measured(value)
    assert distance_text(value) == "in contact, depth unknown"
    assert apart_text(value, "panda_leftfinger_0 / cylinder 1") == (
        "in contact with panda_leftfinger_0 / cylinder 1 (depth unknown)"
    )
    assert "e+30" not in distance_text(value) + apart_text(value, "x")


def test_real_distances_keep_their_numbers() -> None:
    assert measured(-0.0021) and measured(0.0) and measured(np.inf)
    assert distance_text(np.inf) == "d = inf m"
    assert distance_text(0.012345) == "d = 0.01235 m"
    assert distance_text(-0.0021) == "d = -0.0021 m"
    assert distance_text(-0.0) == "d = 0 m"
    assert apart_text(0.012345, "link / box 0") == "0.01235 m from link / box 0"
    assert apart_text(-0.0021, "link / box 0") == "in contact with link / box 0 (d = -0.0021 m)"
    assert apart_text(0.0, "link / box 0") == "in contact with link / box 0 (d = 0 m)"
