"""The classic demo plans stay what the 0.1.0 release answered: statuses, steps and reasons to
the letter, end points and clearances to 1e-9 (tests/data/classic_plans.json)."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest

import robots
from planners import PLANNERS, Problem, load_world
from planners.classic import demo_scenarios

PINNED: list[dict[str, Any]] = json.loads(
    (Path(__file__).parent / "data" / "classic_plans.json").read_text()
)["plans"]
WORLD = load_world("sphereworld")
SCENARIOS = demo_scenarios(WORLD)


def test_the_pins_cover_every_demo_scenario() -> None:
    assert [(p["robot"], p["planner"], p["start"], p["goal"]) for p in PINNED] == [
        (s.robot, s.planner, s.start, s.goal) for s in SCENARIOS
    ]


@pytest.mark.parametrize("index", range(len(SCENARIOS)))
def test_classic_plan_equals_its_pin(index: int) -> None:
    scenario, pinned = SCENARIOS[index], PINNED[index]
    robot = robots.load(scenario.robot)
    starts = WORLD.theta_starts if scenario.robot == "two_link" else WORLD.starts[:, :2]
    problem = Problem.create(
        robot, WORLD, starts[scenario.start], WORLD.goals[scenario.goal, :2], scenario.potential
    )
    planner = PLANNERS[scenario.planner].configured(scenario.descent, scenario.clfcbf)
    result = planner.plan(problem)
    assert (str(result.status), result.steps, result.reason) == (
        pinned["status"],
        pinned["steps"],
        pinned["reason"],
    )
    np.testing.assert_allclose(result.path[-1], pinned["final_configuration"], rtol=0, atol=1e-9)
    np.testing.assert_allclose(result.tool_path[-1], pinned["final_tool"], rtol=0, atol=1e-9)
    assert result.min_clearance == pytest.approx(pinned["min_clearance"], rel=0, abs=1e-9)
    assert result.final_distance == pytest.approx(pinned["final_distance"], rel=0, abs=1e-9)
