"""The CLF-CBF QP: rows built without solving, solutions against closed forms and an
independent active-set solve, infeasibility."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

import robots
from planners import (
    ClfCbfParams,
    ClfCbfPlanner,
    DescentParams,
    PotentialParams,
    Problem,
    QpData,
    QpSolver,
    Shape,
    Sphere,
    World,
    build_qp,
    load_world,
)
from planners.clfcbf import ClfCbfController
from planners.descent import StepState, evaluate

WORLD = load_world("sphereworld")


def state_at(robot: robots.Robot, world: World, q: list[float], goal: list[float]) -> StepState:
    problem = Problem.create(robot, world, q, goal, PotentialParams(Shape.QUADRATIC, 1.0))
    return evaluate(problem, problem.total_potential(), problem.start)


def active_set_solve(data: QpData) -> np.ndarray:
    """Exact QP solution by enumerating active sets (independent of OSQP)."""
    P = data.P.toarray()
    A = data.A.toarray()
    rows = []  # each constraint as g_i . z <= b_i
    for a, lo, up in zip(A, data.lower, data.upper, strict=True):
        if np.isfinite(up):
            rows.append((a, up))
        if np.isfinite(lo):
            rows.append((-a, -lo))
    G = np.array([r[0] for r in rows])
    b = np.array([r[1] for r in rows])
    best, best_cost = None, np.inf
    n = P.shape[0]
    for size in range(len(rows) + 1):
        for active in itertools.combinations(range(len(rows)), size):
            idx = list(active)
            kkt = np.block([[P, G[idx].T], [G[idx], np.zeros((size, size))]])
            rhs = np.concatenate([-data.q, b[idx]])
            try:
                sol = np.linalg.solve(kkt, rhs)
            except np.linalg.LinAlgError:
                continue
            z, lam = sol[:n], sol[n:]
            if np.all(lam >= -1e-12) and np.all(G @ z <= b + 1e-12):
                cost = 0.5 * z @ P @ z + data.q @ z
                if cost < best_cost:
                    best, best_cost = z, cost
    if best is None:
        raise ValueError("no feasible active set")
    return best


def test_rows_equal_the_formulas_for_the_two_link_arm() -> None:
    arm = robots.load("two_link")
    params = ClfCbfParams(c_v=0.7, c_h=1.3, m=2.5)
    state = state_at(arm, WORLD, [0.4, 1.1], [8.25, 0.0])
    data = ClfCbfController(params, 2.5).build(state)
    jac = arm.tool_jacobian([0.4, 1.1])
    goal = np.array([8.25, 0.0, 0.0])
    e = arm.tool_position([0.4, 1.1]) - goal
    A = data.A.toarray()
    np.testing.assert_allclose(A[0], [*(jac.T @ (2 * e)), -1.0], atol=1e-12)
    assert data.upper[0] == pytest.approx(-0.7 * (e @ e))
    assert data.lower[0] == -np.inf
    for i, sphere in enumerate(WORLD.spheres):
        offset = arm.tool_position([0.4, 1.1]) - sphere.center
        norm = np.linalg.norm(offset)
        sign = 1.0 if sphere.radius > 0 else -1.0
        d = sign * (norm - abs(sphere.radius))
        np.testing.assert_allclose(A[1 + i], [*(jac.T @ (sign * offset / norm)), 0.0], atol=1e-12)
        assert data.lower[1 + i] == pytest.approx(-1.3 * d)
        assert data.upper[1 + i] == np.inf
    np.testing.assert_array_equal(data.P.toarray(), np.diag([2.0, 2.0, 5.0]))
    np.testing.assert_array_equal(data.q, 0.0)
    assert data.A.nnz == A.size  # dense pattern, so that updates never change the structure


def test_clf_only_solution_equals_the_closed_form() -> None:
    rng = np.random.default_rng(1)
    for _ in range(20):
        g = rng.normal(size=2)
        value = float(rng.uniform(0.1, 5.0))
        m, c = float(rng.uniform(0.1, 10.0)), float(rng.uniform(0.1, 3.0))
        data = build_qp(g, value, np.zeros((0, 2)), np.zeros(0), ClfCbfParams(c_v=c), m)
        sol = QpSolver(data).solve(data)
        assert sol.found and sol.status == "solved"
        np.testing.assert_allclose(sol.velocity, -c * value * g / (g @ g + 1.0 / m), atol=1e-6)
        assert sol.slack == pytest.approx(c * value / (m * (g @ g) + 1.0), abs=1e-6)


def test_solution_with_an_active_barrier_equals_an_independent_solve() -> None:
    point = robots.load("point")
    # Next to sphere 1, goal behind it: the CBF row is active.
    state = state_at(point, WORLD, [6.9, 0.0], [-1.0, 0.0])
    data = ClfCbfController(ClfCbfParams(), 1.0).build(state)
    sol = QpSolver(data).solve(data)
    assert sol.found
    exact = active_set_solve(data)
    np.testing.assert_allclose(sol.velocity, exact[:2], atol=1e-6)
    assert sol.slack == pytest.approx(exact[2], abs=1e-6)
    A = data.A.toarray()
    z = np.array([*sol.velocity, sol.slack])
    assert A[2] @ z == pytest.approx(data.lower[2], abs=1e-6)  # sphere 1's row is active


def test_updated_solver_equals_a_fresh_solve_along_a_plan() -> None:
    point = robots.load("point")
    problem = Problem.create(
        point, WORLD, WORLD.starts[2, :2], WORLD.goals[0, :2], PotentialParams(Shape.QUADRATIC, 1.0)
    )
    result = ClfCbfPlanner(DescentParams(epsilon=0.5, nb_steps=20)).plan(problem)
    controller = ClfCbfController(ClfCbfParams(), 1.0)
    potential = problem.total_potential()
    reused: QpSolver | None = None
    for q in result.path[:-1]:
        data = controller.build(evaluate(problem, potential, q))
        reused = reused or QpSolver(data)
        a, b = reused.solve(data), QpSolver(data).solve(data)
        assert a.found and b.found
        np.testing.assert_allclose(a.velocity, b.velocity, atol=1e-6)
        np.testing.assert_allclose(a.velocity, active_set_solve(data)[:2], atol=1e-6)
    np.testing.assert_allclose(
        np.diff(result.path, axis=0)[0] / 0.5,
        QpSolver(controller.build(evaluate(problem, potential, result.path[0]))).solve().velocity,
        atol=1e-6,
    )


def test_infeasible_qp_reports_infeasible_without_a_solution() -> None:
    point = robots.load("point")
    overlap = World(
        spheres=(
            Sphere(np.array([-1.0, 0.0, 0.0]), 2.0, 1.0),
            Sphere(np.array([1.0, 0.0, 0.0]), 2.0, 1.0),
        )
    )
    # At the origin, inside both: one row asks u_x >= 1, the other -u_x >= 1.
    state = state_at(point, overlap, [0.0, 0.0], [5.0, 5.0])
    controller = ClfCbfController(ClfCbfParams(), 1.0)
    data = controller.build(state)
    sol = QpSolver(data).solve(data)
    assert not sol.found
    assert sol.status == "primal infeasible"
    assert np.all(np.isnan(sol.velocity))
    control = controller.compute_control(state)
    assert control.failure == "QP not solved: primal infeasible"


def test_qp_data_osqp_would_reject_ends_the_plan_as_infeasible() -> None:
    # A goal so far away that U_attr overflows: the CLF row's bound is -inf.
    point = robots.load("point")
    problem = Problem.create(point, WORLD, WORLD.starts[0, :2], [1e300, 0.0])
    result = ClfCbfPlanner().plan(problem)
    assert result.status == "infeasible"
    assert result.failed_step == 0
    assert result.reason == (
        "no control at step 0: QP not solved: row 0 has no feasible value (l = -inf, u = -inf)"
    )
