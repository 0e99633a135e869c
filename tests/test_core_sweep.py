"""Sweeps: the point robot's batched cells equal one-at-a-time plans."""

from __future__ import annotations

import numpy as np
import pytest

import robots
from planners import InvalidParameterError, Shape, Status, load_world
from planners.exceptions import UnknownChoiceError
from planners.sweep import SweepGrid, plan_cell, sweep


def test_batched_point_cells_equal_one_at_a_time_plans() -> None:
    world = load_world("sphereworld")
    robot = robots.load("point")
    grid = SweepGrid((0.1, 50.0), (0.01, 0.02), (Shape.QUADRATIC, Shape.CONIC), nb_steps=1000)
    result = sweep(robot, world, grid)
    assert result.batched == len(result.cells) == 8 * 5 * 2
    statuses = set()
    for cell in result.cells:
        alone = plan_cell(robot, world, grid, cell)
        statuses.add(cell.status)
        assert (cell.status, cell.steps) == (alone.status, alone.steps)
        np.testing.assert_allclose(cell.final, alone.final, rtol=0, atol=1e-9)
        assert cell.min_clearance == pytest.approx(alone.min_clearance, abs=1e-9)
        assert cell.final_distance == pytest.approx(alone.final_distance, abs=1e-9)
    assert len(statuses) >= 3


def test_clfcbf_and_arm_cells_run_one_at_a_time() -> None:
    world = load_world("sphereworld")
    grid = SweepGrid((1.0,), (0.5,), planners=("clfcbf",), nb_steps=20)
    result = sweep(robots.load("point"), world, grid)
    assert result.batched == 0
    assert len(result.cells) == 10
    assert all(c.min_clearance >= 0.0 for c in result.cells)
    arm = sweep(robots.load("two_link"), world, SweepGrid((0.005,), (0.0005,), nb_steps=50))
    assert arm.batched == 0 and len(arm.cells) == 10


def test_unknown_planner_is_rejected() -> None:
    with pytest.raises(UnknownChoiceError):
        SweepGrid((1.0,), (0.1,), planners=("rrt",))


def test_a_sweep_past_its_deadline_ends_its_unfinished_cells_timed_out() -> None:
    # conic cells chatter and never stop on the tolerance rule: only the deadline ends them;
    # 100 batched cells × 20,000 steps are far more than 5 ms of work even in compiled code
    world = load_world("sphereworld")
    grid = SweepGrid(
        repulsive_weights=tuple(0.1 + 0.01 * i for i in range(10)),
        epsilons=(0.001,),
        shapes=(Shape.CONIC,),
        planners=("potential", "clfcbf"),
        nb_steps=20000,
        time_limit=0.005,
    )
    result = sweep(robots.load("point"), world, grid)
    assert result.cells and all(c.status is Status.TIMED_OUT for c in result.cells)
    batched = [c for c in result.cells if c.planner == "potential"]
    assert all(0 < c.steps < 19999 for c in batched)
    with pytest.raises(InvalidParameterError, match=r"time_limit = 0\.0 is not allowed"):
        SweepGrid(repulsive_weights=(0.1,), epsilons=(0.01,), time_limit=0.0)
