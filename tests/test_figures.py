"""``armplan figures``: all 19 files, and the data behind each equals the planners' output.

The expected parameters of each figure are written out here from the classic report, apart
from :mod:`figures.drawing`, so that a figure drawn with the wrong parameters fails.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pytest
from PIL import Image

import robots
from armplan.cli.main import main
from armplan.figures import data as fd
from armplan.figures.drawing import FIGURES, Inputs, Resolution
from armplan.rrt import RrtConnectPlanner, RrtParams
from planners import (
    Attractive,
    ClfCbfParams,
    ClfCbfPlanner,
    DescentParams,
    GradientPlanner,
    Potential,
    PotentialParams,
    Problem,
    Repulsive,
    Shape,
    Status,
    Total,
    load_world,
)
from planners.sweep import SweepGrid, sweep

WORLD = load_world("sphereworld")
POINT = robots.load("point")
ARM = robots.load("two_link")
G1, G2 = 0, 1
GRID = 21
CONTROL_GRID = 7
LOW = Resolution(grid=GRID, control_grid=CONTROL_GRID, arrows=10, dpi=40)

Q, C = Shape.QUADRATIC, Shape.CONIC
PATH_FIGURES: dict[int, list[tuple[str, PotentialParams, DescentParams]]] = {
    6: [("potential", PotentialParams(C, 0.1), DescentParams(epsilon=0.01, nb_steps=5000))],
    7: [("potential", PotentialParams(C, 0.1), DescentParams(epsilon=0.1, nb_steps=1000))],
    8: [("potential", PotentialParams(Q, 0.1), DescentParams(epsilon=0.01, nb_steps=1000))],
    9: [("potential", PotentialParams(Q, 50.0), DescentParams(epsilon=0.01, nb_steps=5000))],
    10: [("potential", PotentialParams(Q, 50.0), DescentParams(epsilon=0.02, nb_steps=5000))],
    14: [
        ("potential", PotentialParams(Q, 50.0), DescentParams(epsilon=0.01, nb_steps=5000)),
        ("potential", PotentialParams(Q, 50.0), DescentParams(epsilon=0.02, nb_steps=5000)),
    ],
    15: [("clfcbf", PotentialParams(Q, 1.0), DescentParams(epsilon=0.5, nb_steps=20))],
}
"""Per path figure: planner, potential and descent parameters of each of its sets."""


def _total(goal: int, shape: Shape, weight: float) -> Potential:
    return Total(Attractive(WORLD.goals[goal], shape), Repulsive(WORLD), weight)


FIELD_FIGURES: dict[int, list[Potential]] = {
    3: [Attractive(WORLD.goals[G2], C), Attractive(WORLD.goals[G2], Q)],
    4: [Repulsive(WORLD)],
    5: [_total(G1, Q, 1.0), _total(G2, Q, 1.0)],
    11: [_total(G1, C, 0.1), _total(G2, C, 0.1)],
    12: [_total(G1, Q, 0.1), _total(G2, Q, 0.1)],
    13: [_total(G1, Q, 50.0), _total(G2, Q, 50.0)],
}
"""Per field figure: the potential of each of its rows."""


@pytest.fixture(scope="module")
def data() -> dict[int, Any]:
    inputs = Inputs.load(LOW)
    return {spec.number: spec.compute(inputs) for spec in FIGURES}


def test_command_writes_all_19_figures(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "figures"
    code = main(["figures", "--out", str(out), "--grid", "21", "--control-grid", "5"])
    files = sorted(out.iterdir())

    assert code == 0
    assert [f.name[:5] for f in files] == [f"fig{n:02d}" for n in range(1, 20)]
    assert [f.name for f in files] == sorted(spec.filename for spec in FIGURES)
    for f in files:
        with Image.open(f) as img:
            assert img.format == "PNG" and img.width >= 600 and img.height >= 400
            assert np.asarray(img.convert("L")).std() > 10.0  # not a blank page
    assert f"wrote 19 figures to {out}" in capsys.readouterr().err


def test_every_figure_has_data_and_a_titled_spec(data: dict[int, Any]) -> None:
    assert sorted(data) == list(range(1, 20))
    assert set(PATH_FIGURES) | set(FIELD_FIGURES) | {1, 2, 16, 17, 18, 19} == set(data)
    for spec in FIGURES:
        assert spec.title and spec.filename.endswith(".png")
    assert "α = 50" in FIGURES[12].title and "ε = 0.02" in FIGURES[9].title


def test_figure_1_signs_match_the_distance_formulas(data: dict[int, Any]) -> None:
    filled, hollow = data[1]
    for sample, sign in ((filled, 1.0), (hollow, -1.0)):
        r = np.linalg.norm(sample.points, axis=1)
        assert sample.points.shape == (100, 2)
        np.testing.assert_allclose(sample.distance, sign * (r - 1.0), atol=1e-9)
        assert (sample.distance > 0).any() and (sample.distance < 0).any()


def test_figure_2_is_the_shipped_world(data: dict[int, Any]) -> None:
    world = data[2]
    np.testing.assert_array_equal(world.goals, WORLD.goals)
    assert [(s.radius, tuple(s.center)) for s in world.spheres] == [
        (s.radius, tuple(s.center)) for s in WORLD.spheres
    ]


@pytest.mark.parametrize("number", sorted(FIELD_FIGURES))
def test_field_figures_equal_the_potentials(data: dict[int, Any], number: int) -> None:
    fields = data[number]
    assert len(fields) == len(FIELD_FIGURES[number])
    grid = fd.Grid.over(WORLD, GRID)
    for field, potential in zip(fields, FIELD_FIGURES[number], strict=True):
        np.testing.assert_array_equal(field.grid.x, grid.x)
        np.testing.assert_array_equal(field.grid.y, grid.y)
        values = [potential.compute(p) for p in grid.points3()]
        expected = np.array([v.value for v in values]).reshape(GRID, GRID)
        gradient = np.array([v.gradient[:2] for v in values]).reshape(GRID, GRID, 2)
        np.testing.assert_array_equal(field.value, expected)
        np.testing.assert_array_equal(field.gradient, gradient)


def test_figure_3_quadratic_is_the_squared_distance(data: dict[int, Any]) -> None:
    quadratic = data[3][1]
    xx, yy = np.meshgrid(quadratic.grid.x, quadratic.grid.y)
    g = WORLD.goals[G2]
    np.testing.assert_allclose(quadratic.value, (xx - g[0]) ** 2 + (yy - g[1]) ** 2, rtol=1e-12)


def _plan(planner: str, pot: PotentialParams, desc: DescentParams, start: int, goal: int) -> Any:
    problem = Problem.create(POINT, WORLD, WORLD.starts[start, :2], WORLD.goals[goal, :2], pot)
    if planner == "clfcbf":
        return ClfCbfPlanner(desc, ClfCbfParams()).plan(problem)
    return GradientPlanner(desc).plan(problem)


@pytest.mark.parametrize("number", sorted(PATH_FIGURES))
def test_path_figures_equal_the_planners(data: dict[int, Any], number: int) -> None:
    sets = data[number]
    assert len(sets) == len(PATH_FIGURES[number])
    for pset, (planner, pot, desc) in zip(sets, PATH_FIGURES[number], strict=True):
        pairs = {(r.scenario.goal, r.scenario.start) for r in pset.runs}
        assert pairs == {(g, s) for g in (G1, G2) for s in range(len(WORLD.starts))}
        for run in pset.runs:
            expected = _plan(planner, pot, desc, run.scenario.start, run.scenario.goal)
            assert run.result.status is expected.status
            np.testing.assert_array_equal(run.result.path, expected.path)
            np.testing.assert_array_equal(run.result.potential, expected.potential)


def test_path_figures_show_the_report_findings(data: dict[int, Any]) -> None:
    def results(number: int, index: int = 0, goal: int | None = None) -> list[Any]:
        runs = data[number][index].runs
        return [r.result for r in runs if goal is None or r.scenario.goal == goal]

    assert all(r.final_distance < 0.2 for r in results(6) + results(7))
    assert all(r.status is Status.CONVERGED for r in results(8, goal=G2))
    assert not any(r.goal_reached for r in results(9, goal=G1))  # α = 50 stops short of g1
    assert all(r.status is Status.CONVERGED for r in results(9, goal=G2))
    assert any(r.status is Status.COLLISION for r in results(10))
    assert not any(r.status is Status.COLLISION for r in results(14, 0))
    assert any(r.status is Status.COLLISION for r in results(14, 1))
    assert all(r.min_clearance >= 0.0 for r in results(15))


def test_figure_16_is_the_first_step_of_clfcbf_plans(data: dict[int, Any]) -> None:
    pot = PotentialParams(Q, 1.0)
    one_step = ClfCbfPlanner(DescentParams(epsilon=0.5, nb_steps=2), ClfCbfParams())
    checked = 0
    for goal, field in enumerate(data[16]):
        assert field.grid.x.size == CONTROL_GRID
        for i, p in enumerate(field.grid.points3()):
            u = field.velocity.reshape(-1, 2)[i]
            if WORLD.clearance(p).minimum <= 0.0:
                assert np.isnan(u).all()
                continue
            problem = Problem.create(POINT, WORLD, p[:2], WORLD.goals[goal, :2], pot)
            plan = one_step.plan(problem)
            if len(plan.path) == 2:
                step = (plan.path[1] - plan.path[0]) / 0.5
                np.testing.assert_allclose(u, step, rtol=1e-12, atol=1e-12)
                checked += 1
    assert checked >= CONTROL_GRID  # most points are free space


def test_figure_17_outlines_follow_the_arm_plans(data: dict[int, Any]) -> None:
    pot, desc = PotentialParams(Q, 0.005), DescentParams(epsilon=0.0005, nb_steps=5000)
    panels = data[17]
    assert [p.run.scenario.start for p in panels] == list(range(len(WORLD.theta_starts)))
    for panel in panels:
        start = WORLD.theta_starts[panel.run.scenario.start]
        problem = Problem.create(ARM, WORLD, start, WORLD.goals[G2, :2], pot)
        expected = GradientPlanner(desc).plan(problem)
        np.testing.assert_array_equal(panel.run.result.path, expected.path)
        assert panel.frames[0] == 0 and panel.frames[-1] == len(expected.path) - 1
        np.testing.assert_allclose(panel.tool, expected.tool_path[panel.frames], atol=1e-9)
        th = expected.path[panel.frames]
        t1, t12 = th[:, 0], th[:, 0] + th[:, 1]
        # Link 1's first vertex (0, -1.11) and link 2's (0, -0.47) in their own frames.
        link1 = np.column_stack([1.11 * np.sin(t1), -1.11 * np.cos(t1)])
        elbow = 5.0 * np.column_stack([np.cos(t1), np.sin(t1)])
        link2 = elbow + np.column_stack([0.47 * np.sin(t12), -0.47 * np.cos(t12)])
        np.testing.assert_allclose(panel.link1[:, 0], link1, atol=1e-9)
        np.testing.assert_allclose(panel.link2[:, 0], link2, atol=1e-9)


def test_figure_18_fractions_equal_the_sweep(data: dict[int, Any]) -> None:
    alphas, epsilons = (0.05, 0.1, 0.5, 1.0, 5.0, 10.0, 50.0), (0.005, 0.01, 0.02, 0.05, 0.1)
    grid = SweepGrid(alphas, epsilons, (C, Q), nb_steps=5000)
    expected = sweep(POINT, WORLD, grid)
    success = data[18]
    assert success.sweep.grid == grid
    assert success.fraction.shape == (2, len(alphas), len(epsilons))
    pairs = len(WORLD.starts) * len(WORLD.goals)
    for k, cell in enumerate(success.sweep.cells):
        other = expected.cells[k]
        assert (cell.status, cell.steps, cell.final) == (other.status, other.steps, other.final)
    for i, shape in enumerate((C, Q)):
        for j, alpha in enumerate(alphas):
            for k, eps in enumerate(epsilons):
                cells = [
                    c
                    for c in expected.cells
                    if (c.shape, c.repulsive_weight, c.epsilon) == (shape, alpha, eps)
                ]
                arrived = [
                    c.status not in (Status.COLLISION, Status.DIVERGED) and c.final_distance <= 0.01
                    for c in cells
                ]
                assert len(cells) == pairs
                assert success.fraction[i, j, k] == sum(arrived) / pairs
    assert success.fraction.min() < 0.5 < success.fraction.max()


def test_figure_19_shows_the_stalled_plans_and_the_fallback_s_from_the_same_starts(
    data: dict[int, Any],
) -> None:
    local, fallback = data[19]
    expected = fd.path_set(WORLD, POINT, fd.QUADRATIC_STRONG, goals=(0,))
    assert [r.scenario for r in local.runs] == [r.scenario for r in expected.runs]
    assert len(local.runs) == len(fallback.runs) == 5
    for run, other in zip(local.runs, expected.runs, strict=True):
        assert run.result.status == other.result.status == "stalled"
        np.testing.assert_array_equal(run.result.path, other.result.path)
    planner = RrtConnectPlanner(RrtParams(seed=fd.FALLBACK_SEED))
    goal = WORLD.goals[0, :2]
    for run in fallback.runs:
        assert run.result.status == "converged" and run.result.goal_reached
        assert np.linalg.norm(run.result.path[-1] - goal) <= 0.01
        again = planner.plan(run.scenario.problem(WORLD, POINT))
        np.testing.assert_array_equal(run.result.path, again.path)
