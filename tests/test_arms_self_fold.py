"""Self-collision on the Panda: a goal that folds the arm onto itself, judged by the
independent clearance checker, and the self-collision rows in the CLF-CBF QP."""

from __future__ import annotations

import json
import re
from functools import cache
from typing import Any

import numpy as np
import pytest
from benchmark_modules import load as load_benchmark
from numpy.typing import NDArray

import robots
from planners import ClfCbfParams
from planners.qp import BARRIER_SLOTS, BarrierRows, build_qp, enforced_rows
from service.planning import PlanExecutor
from service.protocol import PlanResponse

MODEL = "capsules"
"""The collision model of the fold: its fingers reach link 5 (the meshes' stop 2 cm short)."""
PANDA = robots.load("panda", collision_model=MODEL)
START = [0.0, -0.6, 0.0, -2.2, 0.0, 1.6, 0.8]
FOLD = [0.0, -0.6, 0.0, -2.2, 0.0, float(PANDA.lower_limits[5]), 0.8]
"""The start with joint 6 at its lower limit: the hand folds onto link 5."""
PAIR = re.compile(r"panda_link5_\d / panda_(left|right)finger_\d")
"""How a reason names a self pair of link 5 and a finger."""


@cache
def checker() -> Any:
    """The independent checker of the Panda, without obstacles."""
    clearance = load_benchmark("clearance")
    return clearance.ClearanceChecker(clearance.panda_files(MODEL), [])


@pytest.fixture(scope="module")
def executor() -> PlanExecutor:
    return PlanExecutor("self-fold")


def plan(executor: PlanExecutor, planner: str, **options: Any) -> PlanResponse:
    """A configuration-goal plan from START to FOLD in an empty world."""
    request = {
        "robot": "panda",
        "collision_model": MODEL,
        "planner": planner,
        "start": START,
        "goal": {"configuration": FOLD},
        "world": {"spheres": []},
        **options,
    }
    return executor.plan(json.dumps(request).encode())


def test_the_fold_penetrates_and_the_start_is_free() -> None:
    check = checker()
    assert check.check(np.array([START])).self_clearance > 0.1
    folded = check.check(np.array([FOLD]))
    assert folded.self_clearance < 0.0
    assert folded.self_pair[0].startswith("panda_link5")
    assert "finger" in folded.self_pair[1]


@pytest.mark.parametrize("planner", ["clfcbf", "potential"])
def test_self_collision_keeps_the_pairs_apart_along_the_path(
    executor: PlanExecutor, planner: str
) -> None:
    reply = plan(executor, planner)
    assert reply.self_collision and reply.margin == pytest.approx(0.01)
    assert reply.status != "converged"
    assert any(PAIR.search(w) for w in reply.warnings)
    clear = checker().check(np.array(reply.path))
    assert clear.within_limits
    assert clear.self_clearance >= reply.margin - 1e-6, clear.self_pair


@pytest.mark.parametrize("planner", ["clfcbf", "potential"])
def test_a_stop_that_self_collision_blocks_names_the_two_bodies(
    executor: PlanExecutor, planner: str
) -> None:
    reply = plan(executor, planner)
    assert reply.status != "converged"
    assert PAIR.search(reply.reason), f"{reply.status}: {reply.reason}"


@pytest.mark.parametrize("planner", ["clfcbf", "potential"])
def test_without_self_collision_the_fold_penetrates(executor: PlanExecutor, planner: str) -> None:
    reply = plan(executor, planner, self_collision=False)
    assert not reply.self_collision
    assert reply.status == "converged", reply.reason
    clear = checker().check(np.array(reply.path))
    assert clear.self_clearance < 0.0
    assert clear.self_pair[0].startswith("panda_link5") and "finger" in clear.self_pair[1]


def reference_rows(h: NDArray[np.float64], active: NDArray[np.bool_], slots: int) -> list[int]:
    """The enforced rows by their definition: the smallest ``h`` first, ties by index."""
    chosen = sorted((float(h[i]), i) for i in range(h.size) if active[i])[:slots]
    return sorted(i for _, i in chosen)


def test_enforced_rows_keeps_every_active_row_when_they_fit() -> None:
    h = np.array([0.3, -0.1, 0.2, 0.0, 0.5])
    active = np.array([True, False, True, True, True])
    assert enforced_rows(h, active, 4).tolist() == [0, 2, 3, 4]
    assert enforced_rows(h, active, 10).tolist() == [0, 2, 3, 4]
    assert enforced_rows(h, np.zeros(5, dtype=bool), 2).tolist() == []
    assert enforced_rows(h, active, 4).dtype == np.int64


def test_enforced_rows_picks_the_smallest_h_with_ties_by_index() -> None:
    h = np.array([0.4, 0.1, 0.1, 0.3, 0.1, 0.2, 0.05])
    active = np.array([True, True, True, True, True, True, False])
    # Three rows tie at 0.1: the two of lowest index go first.
    assert enforced_rows(h, active, 2).tolist() == [1, 2]
    assert enforced_rows(h, active, 4).tolist() == [1, 2, 4, 5]
    rng = np.random.default_rng(4)
    for _ in range(50):
        n = int(rng.integers(1, 80))
        h = rng.choice([-0.01, 0.0, 0.01, 0.02], size=n) + rng.choice([0.0, 1e-3], size=n)
        active = rng.random(n) < 0.7
        slots = int(rng.integers(1, 40))
        assert enforced_rows(h, active, slots).tolist() == reference_rows(h, active, slots)


def test_barrier_block_with_more_rows_than_slots_fills_the_enforced_ones() -> None:
    nv, n = 7, BARRIER_SLOTS + 9
    rng = np.random.default_rng(8)
    gradients = rng.normal(size=(n, nv))
    h = np.round(rng.uniform(0.0, 0.05, n), 2)  # many ties
    active = rng.random(n) < 0.9
    assert active.sum() > BARRIER_SLOTS
    params = ClfCbfParams(c_h=2.0)
    data = build_qp(rng.normal(size=nv), 0.7, gradients, h, params, 1e4, active=active)
    assert BarrierRows(n, params.c_h).selects
    A = data.A.toarray()
    assert A.shape == (1 + BARRIER_SLOTS, nv + 1)
    picked = reference_rows(h, active, BARRIER_SLOTS)
    k = len(picked)
    assert k == BARRIER_SLOTS
    block = slice(1, 1 + BARRIER_SLOTS)
    np.testing.assert_array_equal(A[block][:k, :nv], gradients[picked])
    np.testing.assert_array_equal(A[block][:, nv], 0.0)
    np.testing.assert_array_equal(data.lower[block][:k], -2.0 * h[picked])
    np.testing.assert_array_equal(data.upper[block], np.inf)


def test_barrier_block_leaves_unused_rows_zero_and_unbounded() -> None:
    nv, n = 3, BARRIER_SLOTS + 5
    gradients = np.arange(n * nv, dtype=float).reshape(n, nv) + 1.0
    h = np.linspace(0.0, 0.1, n)
    active = np.zeros(n, dtype=bool)
    active[[3, 17, 36]] = True  # three active rows: the block holds them, then nothing
    data = build_qp(np.ones(nv), 1.0, gradients, h, ClfCbfParams(), 1e4, active=active)
    A = data.A.toarray()[1 : 1 + BARRIER_SLOTS]
    lower = data.lower[1 : 1 + BARRIER_SLOTS]
    np.testing.assert_array_equal(A[:3, :nv], gradients[[3, 17, 36]])
    np.testing.assert_array_equal(lower[:3], -h[[3, 17, 36]])
    np.testing.assert_array_equal(A[3:], 0.0)
    np.testing.assert_array_equal(lower[3:], -np.inf)
    np.testing.assert_array_equal(data.upper[1 : 1 + BARRIER_SLOTS], np.inf)


def test_barrier_block_that_fits_keeps_row_order_and_unbounds_inactive_rows() -> None:
    nv, n = 2, 5
    gradients = np.arange(n * nv, dtype=float).reshape(n, nv) + 1.0
    h = np.array([0.3, 0.1, 0.2, 0.0, 0.4])
    active = np.array([True, False, True, True, False])
    data = build_qp(np.ones(nv), 1.0, gradients, h, ClfCbfParams(c_h=3.0), 1.0, active=active)
    A = data.A.toarray()[1 : 1 + n]
    np.testing.assert_array_equal(A[:, :nv], gradients)
    expected = np.where(active, -3.0 * h, -np.inf)
    np.testing.assert_array_equal(data.lower[1 : 1 + n], expected)
