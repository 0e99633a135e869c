"""The CBF safety filter in-process: KKT conditions checked without OSQP, the reference kept when
no row binds, zero velocity when no velocity is safe, and the tool velocity's map."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest
from scipy.optimize import nnls

import planners
import robots
from planners import FilterStatus, Protect, RowKind, SafetyFilter
from service.planning import build_world
from service.protocol import WorldSpec

START = np.array([0.0, -0.6, 0.0, -2.2, 0.0, 1.6, 0.8])
"""A Panda configuration whose tool is at (0.36, 0, 0.50) [m]."""
SPHERE = {"type": "sphere", "position": [0.5, 0.03, 0.47], "radius": 0.08, "influence": 0.1}
"""A sphere just ahead of the tool (+x), a little off its line."""
TOL = 1e-7


def world(*obstacles: dict[str, object]) -> planners.World:
    return build_world(WorldSpec.model_validate({"spheres": [], "obstacles": list(obstacles)}))


@pytest.fixture(scope="module")
def panda() -> robots.Robot:
    return robots.load("panda")


@pytest.fixture(scope="module")
def sphere_filter(panda: robots.Robot) -> SafetyFilter:
    return SafetyFilter(panda, world(SPHERE), margin=0.01, self_collision=True)


def kkt_residual(filt: SafetyFilter, q: np.ndarray, ref: np.ndarray, qdot: np.ndarray) -> float:
    """Stationarity residual of ``qdot`` with nonnegative multipliers on its binding rows.

    The QP is min ||u - ref||^2 s.t. l <= A u <= u_: at the optimum 2 (u - ref) equals
    sum_i y_i A_i with y_i >= 0 on rows at their lower bound and y_i <= 0 at their upper
    bound (zero elsewhere). The multipliers come from a nonnegative least-squares fit.
    """
    qp = filt.build(q, ref)
    a, lower, upper = qp.matrix, qp.data.lower, qp.data.upper
    values = a @ qdot
    assert np.all(values >= lower - TOL * (1 + np.abs(lower))), "primal infeasible (lower)"
    assert np.all(values <= upper + TOL * (1 + np.abs(upper))), "primal infeasible (upper)"
    at_lower = np.isfinite(lower) & (values - lower <= 1e-6 * (1 + np.abs(lower)))
    at_upper = np.isfinite(upper) & (upper - values <= 1e-6 * (1 + np.abs(upper)))
    columns = np.vstack([a[at_lower], -a[at_upper]]).T
    target = 2.0 * (qdot - ref)
    if columns.shape[1] == 0:
        return float(np.abs(target).max())
    _, residual = nnls(columns, target)
    return float(residual)


def test_modified_answers_satisfy_the_kkt_conditions(
    panda: robots.Robot, sphere_filter: SafetyFilter
) -> None:
    rng = np.random.default_rng(7)
    modified = 0
    q = START.copy()
    for _ in range(40):
        toward = np.array([1.0, 0.0, 0.0]) + 0.3 * rng.standard_normal(3)
        ref = sphere_filter.reference(q, tool=0.4 * toward)
        ref = ref + 0.2 * rng.standard_normal(panda.nv)
        result = sphere_filter.compute(q, qdot_ref=ref)
        assert result.status is not FilterStatus.INFEASIBLE, result.reason
        if result.status is FilterStatus.MODIFIED:
            modified += 1
            assert result.active, result
            assert kkt_residual(sphere_filter, q, ref, result.qdot) <= 1e-6
            assert np.linalg.norm(result.qdot - ref) > 0.0
        q = q + 0.02 * result.qdot  # walk toward the sphere, kept clear by the filter
    assert modified >= 10


def test_the_reference_is_the_answer_when_no_row_binds(
    panda: robots.Robot, sphere_filter: SafetyFilter
) -> None:
    ref = np.array([0.0, -0.05, 0.02, -0.03, 0.01, 0.0, 0.04])  # away from the sphere, slow
    result = sphere_filter.compute(START, qdot_ref=ref)
    assert result.status is FilterStatus.OK and result.active == ()
    assert np.array_equal(result.qdot, ref)
    assert result.iterations == 0
    assert kkt_residual(sphere_filter, START, ref, result.qdot) == 0.0


def test_a_too_fast_reference_is_cut_to_the_velocity_limits(panda: robots.Robot) -> None:
    free = SafetyFilter(panda, world(), margin=0.01, self_collision=True)
    ref = np.full(panda.nv, 5.0)  # above every Panda limit (2.175-2.61 rad/s)
    result = free.compute(START, qdot_ref=ref)
    assert result.status is FilterStatus.MODIFIED
    np.testing.assert_allclose(result.qdot, np.minimum(ref, panda.velocity_limits), atol=1e-7)
    kinds = {row.kind for row in result.active}
    assert kinds == {RowKind.VELOCITY}
    assert kkt_residual(free, START, ref, result.qdot) <= 1e-6


def test_the_barrier_row_named_is_the_pair_that_binds(sphere_filter: SafetyFilter) -> None:
    ref = sphere_filter.reference(START, tool=np.array([0.5, 0.0, 0.0]))
    result = sphere_filter.compute(START, qdot_ref=ref)
    assert result.status is FilterStatus.MODIFIED
    pairs = [row for row in result.active if row.kind is RowKind.OBSTACLE]
    assert pairs and all(row.label.endswith("/ sphere 0") for row in pairs)
    qp = sphere_filter.build(START, ref)
    for row in pairs:  # the binding row keeps d' = -c_h (h - buffer) exactly
        i = next(k for k in range(qp.barrier_rows.size) if sphere_filter.row(qp, k)[1] == row.label)
        value = qp.matrix[i] @ result.qdot
        assert value == pytest.approx(qp.data.lower[i], abs=1e-7)
        assert row.h == pytest.approx(qp.h[qp.barrier_rows[i]])


def test_no_safe_velocity_gives_zero_velocity(panda: robots.Robot) -> None:
    # A 0.3 m margin around a sphere 0.15 m from the tool: the rows ask to move away faster
    # than the (tiny) velocity limits allow.
    filt = SafetyFilter(
        panda, world(SPHERE), margin=0.3, self_collision=False,
        velocity_limits=np.full(panda.nv, 1e-4),
    )  # fmt: skip
    result = filt.compute(START, qdot_ref=np.zeros(panda.nv))
    assert result.status is FilterStatus.INFEASIBLE
    assert np.array_equal(result.qdot, np.zeros(panda.nv))
    assert result.h_min < 0.0


def test_a_tool_velocity_becomes_the_joint_velocity_that_moves_the_tool_so(
    panda: robots.Robot,
) -> None:
    free = SafetyFilter(panda, world(), margin=0.01, self_collision=True)
    twist = np.array([0.05, -0.02, 0.03, 0.0, 0.1, 0.0])
    result = free.compute(START, tool=twist)
    assert result.status is FilterStatus.OK
    model = panda.model
    data = model.createData()
    jac = pin.computeFrameJacobian(model, data, START, panda.tool_frame_id, pin.LOCAL_WORLD_ALIGNED)
    np.testing.assert_allclose(jac @ result.qdot, twist, atol=1e-4)
    linear = free.compute(START, tool=twist[:3])
    np.testing.assert_allclose(jac[:3] @ linear.qdot, twist[:3], atol=1e-4)


def test_the_planar_arm_keeps_its_tool_out_of_the_classic_spheres() -> None:
    arm = robots.load("two_link")
    spheres = planners.load_world("sphereworld")
    filt = SafetyFilter(arm, spheres, protect=Protect.TOOL, cbf_rate=2.0)
    q = np.array(spheres.theta_starts[0], dtype=float)
    for _ in range(400):  # 2 s at 200 Hz, joint 1 turning as fast as allowed
        result = filt.compute(q, qdot_ref=np.array([2.0, 0.0]))
        assert result.status is not FilterStatus.INFEASIBLE
        q = q + 0.005 * result.qdot
        assert spheres.clearance(arm.tool_position(q)).distance.min() > 0.0


def test_a_filter_refuses_what_it_cannot_use(panda: robots.Robot) -> None:
    with pytest.raises(planners.InvalidParameterError, match="cbf_rate"):
        SafetyFilter(panda, world(), cbf_rate=0.0)
    with pytest.raises(planners.InvalidParameterError, match="velocity_limits"):
        SafetyFilter(panda, world(), velocity_limits=np.ones(3))
    with pytest.raises(planners.InvalidParameterError, match="cbf_rate"):
        SafetyFilter(panda, world(), cbf_rate=float("nan"))


def test_the_compiled_filter_gives_the_python_rows_answer(
    panda: robots.Robot, sphere_filter: SafetyFilter
) -> None:
    arm = robots.load("two_link")
    classic = SafetyFilter(arm, planners.load_world("sphereworld"), protect=Protect.TOOL)
    rng = np.random.default_rng(3)
    cases = [(sphere_filter, START + 0.1 * rng.standard_normal(7), rng.standard_normal(7))
             for _ in range(20)]  # fmt: skip
    cases += [(classic, rng.uniform(-3, 3, 2), 3.0 * rng.standard_normal(2)) for _ in range(20)]
    seen = set()
    for filt, q, ref in cases:
        compiled = filt.compute(q, qdot_ref=ref)
        python = filt.solve(filt.build(q, ref))
        seen.add(compiled.status)
        assert compiled.status is python.status
        np.testing.assert_allclose(compiled.qdot, python.qdot, rtol=0, atol=1e-9)
        assert [r.label for r in compiled.active] == [r.label for r in python.active]
        assert compiled.h_min == pytest.approx(python.h_min, abs=1e-12)
        assert compiled.closest == python.closest
    assert {FilterStatus.OK, FilterStatus.MODIFIED} <= seen
