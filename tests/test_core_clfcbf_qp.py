"""The CLF-CBF QP: rows built without solving, solutions against closed forms, an
independent active-set enumeration and fresh tight OSQP solves, infeasibility."""

from __future__ import annotations

import itertools

import numpy as np
import osqp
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
    SolveScheme,
    Sphere,
    World,
    build_qp,
    clfcbf_layout,
    invalid_data,
    load_world,
)
from planners.clfcbf import ClfCbfController
from planners.descent import StepState, evaluate
from planners.qp import QpBuilder, QpInputs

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
    # The pattern is the blocks' structure, fixed for the plan: the CLF row over (u, δ), the
    # barrier rows over u only; the slack's entries of the barrier rows are not stored.
    assert data.A.nnz == 3 + 2 * len(WORLD.spheres) == data.pattern.nnz


def test_clf_only_solution_equals_the_closed_form() -> None:
    rng = np.random.default_rng(1)
    for _ in range(20):
        g = rng.normal(size=2)
        value = float(rng.uniform(0.1, 5.0))
        m, c = float(rng.uniform(0.1, 10.0)), float(rng.uniform(0.1, 3.0))
        data = build_qp(g, value, np.zeros((0, 2)), np.zeros(0), ClfCbfParams(c_v=c), m)
        sol = QpSolver(data).solve(data)
        assert sol.velocity is not None and sol.slack is not None
        assert sol.found and sol.status == "solved"
        np.testing.assert_allclose(sol.velocity, -c * value * g / (g @ g + 1.0 / m), atol=1e-6)
        assert sol.slack == pytest.approx(c * value / (m * (g @ g) + 1.0), abs=1e-6)


def test_solution_with_an_active_barrier_equals_an_independent_solve() -> None:
    point = robots.load("point")
    # Next to sphere 1, goal behind it: the CBF row is active.
    state = state_at(point, WORLD, [6.9, 0.0], [-1.0, 0.0])
    data = ClfCbfController(ClfCbfParams(), 1.0).build(state)
    sol = QpSolver(data).solve(data)
    assert sol.velocity is not None and sol.slack is not None
    assert sol.found
    exact = active_set_solve(data)
    np.testing.assert_allclose(sol.velocity, exact[:2], atol=1e-6)
    assert sol.slack == pytest.approx(exact[2], abs=1e-6)
    A = data.A.toarray()
    z = np.array([*sol.velocity, sol.slack])
    assert A[2] @ z == pytest.approx(data.lower[2], abs=1e-6)  # sphere 1's row is active


def fresh_tight_solve(data: QpData) -> np.ndarray:
    """A new OSQP problem per QP with tolerances of 1e-9 and polishing (the reference's)."""
    solver = osqp.OSQP()
    solver.setup(
        data.P, data.q, data.A, data.lower, data.upper,
        verbose=False, eps_abs=1e-9, eps_rel=1e-9, polishing=True, max_iter=20000,
    )  # fmt: skip
    res = solver.solve(raise_error=False)
    assert res.info.status == "solved"
    return np.asarray(res.x, dtype=float)


@pytest.mark.parametrize(("start", "goal"), [(s, g) for s in range(5) for g in range(2)])
def test_updated_solver_equals_an_active_set_enumeration_along_a_plan(
    start: int, goal: int
) -> None:
    point = robots.load("point")
    problem = Problem.create(
        point, WORLD, WORLD.starts[start, :2], WORLD.goals[goal, :2],
        PotentialParams(Shape.QUADRATIC, 1.0),
    )  # fmt: skip
    result = ClfCbfPlanner(DescentParams(epsilon=0.5, nb_steps=20)).plan(problem)
    assert result.status == "max_steps" and result.min_clearance > 0.0
    controller = ClfCbfController(ClfCbfParams(), 1.0)
    potential = problem.total_potential()
    reused: QpSolver | None = None
    for k, q in enumerate(result.path):
        data = controller.build(evaluate(problem, potential, q))
        reused = reused or QpSolver(data)
        sol = reused.solve(data)
        assert sol.velocity is not None and sol.slack is not None
        assert sol.found
        exact = active_set_solve(data)
        np.testing.assert_allclose(sol.velocity, exact[:2], rtol=0, atol=1e-9)
        assert sol.slack == pytest.approx(exact[2], rel=0, abs=1e-9)
        np.testing.assert_allclose(sol.velocity, fresh_tight_solve(data)[:2], rtol=0, atol=1e-9)
        if k < len(result.path) - 1:  # the plan took exactly this step
            np.testing.assert_allclose(
                (result.path[k + 1] - q) / 0.5, sol.velocity, rtol=0, atol=1e-9
            )


def test_rejected_polished_points_fall_back_to_tight_and_fresh_solves(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    # With no polished point accepted, every step goes through the warm-started retries and
    # then a fresh tight problem; the answers stay the exact ones.
    never_exact = SolveScheme(exact_residual=-1.0)
    point = robots.load("point")
    problem = Problem.create(
        point, WORLD, WORLD.starts[1, :2], WORLD.goals[0, :2], PotentialParams(Shape.QUADRATIC, 1.0)
    )
    controller = ClfCbfController(ClfCbfParams(), 1.0)
    potential = problem.total_potential()
    solver: QpSolver | None = None
    q = problem.start
    for _ in range(8):
        data = controller.build(evaluate(problem, potential, q))
        solver = solver or QpSolver(data, never_exact)
        sol = solver.solve(data)
        assert sol.velocity is not None and sol.slack is not None
        assert sol.found and not sol.exact
        np.testing.assert_allclose(sol.velocity, active_set_solve(data)[:2], rtol=0, atol=1e-9)
        q = q + 0.5 * sol.velocity


def test_accepted_solves_are_polished_and_exact() -> None:
    point = robots.load("point")
    state = state_at(point, WORLD, [6.9, 0.0], [-1.0, 0.0])
    data = ClfCbfController(ClfCbfParams(), 1.0).build(state)
    sol = QpSolver(data).solve(data)
    assert sol.velocity is not None and sol.slack is not None
    assert sol.found and sol.exact
    np.testing.assert_allclose(sol.velocity, active_set_solve(data)[:2], rtol=0, atol=1e-9)


def test_two_link_body_plan_equals_fresh_tight_solves_at_every_step() -> None:
    # Many barrier rows, large values and active sets that change: the updated, loosely
    # solved and polished QPs must still give the fresh tight solve at every step.
    arm = robots.load("two_link")
    problem = Problem.create(
        arm, WORLD, [-2.951, 1.3], WORLD.goals[1, :2], PotentialParams(Shape.QUADRATIC, 1.0),
        protect="body",
    )  # fmt: skip
    planner = ClfCbfPlanner(DescentParams(epsilon=0.1, nb_steps=200))
    result = planner.plan(problem)
    assert result.status == "stalled" and result.steps == 75 and result.min_clearance >= 0.0
    controller = ClfCbfController(ClfCbfParams(), 1.0)
    potential = problem.total_potential()
    solver: QpSolver | None = None
    for k, q in enumerate(result.path[:-1]):
        data = controller.build(evaluate(problem, potential, q))
        solver = solver or QpSolver(data)
        sol = solver.solve(data)
        assert sol.velocity is not None and sol.slack is not None
        np.testing.assert_allclose(sol.velocity, fresh_tight_solve(data)[:2], rtol=0, atol=1e-9)
        np.testing.assert_allclose((result.path[k + 1] - q) / 0.1, sol.velocity, rtol=0, atol=1e-9)


def test_built_data_is_a_copy_that_later_fills_leave_alone() -> None:
    point = robots.load("point")
    controller = ClfCbfController(ClfCbfParams(), 1.0)
    first = controller.build(state_at(point, WORLD, [-7.5, 1.5], [8.25, 0.0]))
    kept = (first.A_data.copy(), first.lower.copy(), first.upper.copy())
    second = controller.build(state_at(point, WORLD, [1.5, 7.5], [7.25, 0.0]))
    assert second.pattern is first.pattern
    assert not np.array_equal(second.A_data, first.A_data)
    for a, b in zip(kept, (first.A_data, first.lower, first.upper), strict=True):
        np.testing.assert_array_equal(a, b)


@pytest.mark.parametrize(
    ("row", "lower", "upper", "entry", "reason"),
    [
        (2, np.nan, np.inf, 0.0, "NaN bound"),
        (0, -np.inf, np.nan, 0.0, "NaN bound"),
        (3, 1.0, 0.5, 0.0, "row 3 has no feasible value (l = 1, u = 0.5)"),
        (1, np.inf, np.inf, 0.0, "row 1 has no feasible value (l = inf, u = inf)"),
        (4, -np.inf, -np.inf, 0.0, "row 4 has no feasible value (l = -inf, u = -inf)"),
        (1, -1.0, np.inf, np.nan, "non-finite constraint matrix"),
        (1, -1.0, np.inf, np.inf, "non-finite constraint matrix"),
    ],
)
def test_data_osqp_would_reject_is_reported_before_solving(
    row: int, lower: float, upper: float, entry: float, reason: str
) -> None:
    point = robots.load("point")
    controller = ClfCbfController(ClfCbfParams(), 1.0)
    good = controller.build(state_at(point, WORLD, [-7.5, 1.5], [8.25, 0.0]))
    solver = QpSolver(good)
    assert solver.solve(good).found
    bad = controller.build(state_at(point, WORLD, [-7.5, 1.5], [8.25, 0.0]))
    bad.lower[row], bad.upper[row] = lower, upper
    if not np.isfinite(entry):
        bad.A_data[row] = entry
    assert invalid_data(bad) == reason
    sol = solver.solve(bad)
    assert not sol.found and sol.status == reason
    assert sol.velocity is None and sol.slack is None
    after = solver.solve(good)  # the solver is still usable
    assert after.velocity is not None and after.slack is not None
    assert after.found
    np.testing.assert_allclose(after.velocity, active_set_solve(good)[:2], rtol=0, atol=1e-9)


def test_limit_rows_bound_each_joint_at_the_configuration() -> None:
    layout = clfcbf_layout(2, 1, 1.0, 2.0, 1.0, limits=(np.array([-1.0, -1.0]), np.ones(2)))
    builder = QpBuilder(layout)
    q = np.array([0.5, -0.25])
    builder.fill(QpInputs(q, np.ones(2), 1.0, np.ones((1, 2)), np.ones(1), np.ones(1, bool)))
    np.testing.assert_array_equal(builder.lower[2:], -2.0 * (q + 1.0))
    np.testing.assert_array_equal(builder.upper[2:], 2.0 * (1.0 - q))
    dense = builder.data().A.toarray()
    np.testing.assert_array_equal(dense[2:, :2], np.eye(2))
    np.testing.assert_array_equal(dense[2:, 2], 0.0)


def test_velocity_rows_bound_each_joint_by_its_own_bound() -> None:
    layout = clfcbf_layout(3, 0, 1.0, 1.0, 1.0, velocity_bound=[0.5, 1.0, 2.0])
    assert [b.kind for b in layout.blocks] == ["clf", "barrier", "velocity"]
    assert layout.offsets == (0, 1, 1, 4)
    builder = QpBuilder(layout)
    builder.fill(
        QpInputs(np.zeros(3), np.ones(3), 1.0, np.zeros((0, 3)), np.zeros(0), np.ones(0, bool))
    )
    np.testing.assert_array_equal(builder.upper[1:], [0.5, 1.0, 2.0])
    np.testing.assert_array_equal(builder.lower[1:], [-0.5, -1.0, -2.0])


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
    assert sol.velocity is None and sol.slack is None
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
