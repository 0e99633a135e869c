"""The self-test's checks, each a function answering a :class:`CheckResult` with its numbers.

A check never raises for a wrong answer: a failure is ``passed = False`` with the numbers that
show it; an exception inside a check (a file that does not load, say) is a failed check that
says so.
"""

from __future__ import annotations

import functools
import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

import robots
from planners import (
    ClfCbfParams,
    PotentialParams,
    Problem,
    QpSolver,
    Shape,
    Sphere,
    World,
    load_world,
)
from planners.classic import POINT_GRADIENT, Scenario
from planners.clfcbf import ClfCbfController
from planners.descent import evaluate
from planners.protection import BodyProtection
from robots import BodyScene

FloatArray = NDArray[np.float64]

LINK = 5.0
"""Length of each link of the sphere world's two-link arm [m]."""
JACOBIAN_TOLERANCE = 1e-9
"""Largest difference of Pinocchio's two-link Jacobian from the closed form [m/rad]."""
GRADIENT_TOLERANCE = 1e-4
"""Largest difference of a distance gradient from central differences [m/rad]."""
FD_STEP = 1e-6
"""Step of the central differences [rad]."""
SMOOTH_SHARE = 0.8
"""Share of the rows that must be smooth (two step sizes agree) for the gradient check [-]."""
KKT_TOLERANCE = 1e-6
"""Largest KKT residual of the CLF-CBF QP's answer (stationarity, feasibility, signs) [-]."""
CLASSIC_STEPS = 589
"""Steps of the classic point-robot gradient plan from start 1 to g2 (α = 0.1, ε = 0.01)."""
CLASSIC_FINAL_DISTANCE = 0.0004966609409305557
"""Its final distance to g2 [m], as the classic report's pinned plans have it."""
CLASSIC_TOLERANCE = 1e-7
"""Largest difference of the final distance from the known one [m]."""


@functools.cache
def _shipped(name: str) -> robots.Robot:
    """A shipped robot, loaded once per process (loading the Panda takes ~0.5 s)."""
    return robots.load(name)


@dataclass(frozen=True)
class CheckResult:
    """One check's outcome.

    Attributes:
        name: The check (``two_link_jacobian``, ``body_gradient``, ``clfcbf_kkt``,
            ``classic_scenario``).
        passed: Whether every number is within its tolerance.
        detail: One sentence with the numbers behind the verdict.
        numbers: The measured values and their tolerances, by name.
        seconds: Wall time of the check [s].
    """

    name: str
    passed: bool
    detail: str
    numbers: dict[str, float] = field(default_factory=dict)
    seconds: float = 0.0


@dataclass(frozen=True)
class SelfTestReport:
    """Every check's outcome.

    Attributes:
        passed: Whether every check passed.
        checks: The checks, in order.
        seconds: Wall time of the whole self-test [s].
    """

    passed: bool
    checks: tuple[CheckResult, ...]
    seconds: float

    @property
    def failed(self) -> tuple[str, ...]:
        """Names of the checks that failed."""
        return tuple(c.name for c in self.checks if not c.passed)


def _analytic_jacobian(theta: FloatArray) -> FloatArray:
    """The two-link arm's tool Jacobian, closed form, (2, 2) [m/rad]."""
    t1, t12 = theta[0], theta[0] + theta[1]
    return np.array(
        [
            [-LINK * (math.sin(t1) + math.sin(t12)), -LINK * math.sin(t12)],
            [LINK * (math.cos(t1) + math.cos(t12)), LINK * math.cos(t12)],
        ]
    )


Loader = Callable[[str], robots.Robot]
"""Gives a shipped robot by name (e.g. a worker's own, already loaded)."""


def two_link_jacobian(urdf: Path | None = None, load: Loader = _shipped) -> CheckResult:
    """Pinocchio's tool Jacobian of the two-link arm against the closed form (links of 5 m).

    Args:
        urdf: The arm's URDF; the shipped one (from ``load``) if ``None``.
        load: Gives the shipped robots.
    """
    arm = (
        load("two_link")
        if urdf is None
        else robots.load_urdf(urdf, "tool", task_dim=2, name="two_link")
    )
    rng = np.random.default_rng(7)
    worst = 0.0
    for theta in rng.uniform(-math.pi, math.pi, size=(20, 2)):
        jac = arm.tool_jacobian(theta)
        worst = max(worst, float(np.abs(jac[:2] - _analytic_jacobian(theta)).max()))
        worst = max(worst, float(np.abs(jac[2]).max()))
    passed = worst <= JACOBIAN_TOLERANCE
    return CheckResult(
        "two_link_jacobian",
        passed,
        f"largest difference from the closed form over 20 configurations: {worst:.3g} "
        f"(tolerance {JACOBIAN_TOLERANCE:g})",
        {"max_error": worst, "tolerance": JACOBIAN_TOLERANCE},
    )


def body_gradient(load: Loader = _shipped) -> CheckResult:
    """The Panda's whole-body distance gradients against central differences.

    Every collision body against a sphere, at three configurations; rows where the nearest
    feature switches (two step sizes disagree) are left out, and at least
    :data:`SMOOTH_SHARE` of the rows must be smooth.
    """
    panda = load("panda")
    world = World(spheres=(Sphere(np.array([0.45, 0.1, 0.45]), 0.08, 0.1),))
    scene = BodyProtection(panda, world, 0.0).scene
    rng = np.random.default_rng(11)
    lo, hi = panda.lower_limits, panda.upper_limits
    worst, smooth_rows, rows = 0.0, 0, 0
    for _ in range(3):
        q = rng.uniform(lo + 0.1, hi - 0.1)
        got = scene.at(q).gradient
        coarse = _central(scene, q, 20 * FD_STEP)
        fine = _central(scene, q, FD_STEP)
        smooth = np.abs(coarse - fine).max(axis=1) < GRADIENT_TOLERANCE
        rows += smooth.size
        smooth_rows += int(smooth.sum())
        if smooth.any():
            worst = max(worst, float(np.abs(got[smooth] - fine[smooth]).max()))
    share = smooth_rows / rows if rows else 0.0
    passed = worst <= GRADIENT_TOLERANCE and share >= SMOOTH_SHARE
    return CheckResult(
        "body_gradient",
        passed,
        f"largest difference from central differences over {smooth_rows} smooth rows of "
        f"{rows}: {worst:.3g} m/rad (tolerance {GRADIENT_TOLERANCE:g}, smooth share "
        f"{share:.2f} >= {SMOOTH_SHARE:g})",
        {"max_error": worst, "tolerance": GRADIENT_TOLERANCE, "smooth_share": share},
    )


def _central(scene: BodyScene, q: FloatArray, h: float) -> FloatArray:
    """Central differences of every row's distance at ``q``, (rows, nv)."""
    columns = []
    for j in range(q.size):
        e = np.zeros(q.size)
        e[j] = h
        columns.append((scene.at(q + e).distance - scene.at(q - e).distance) / (2 * h))
    out: FloatArray = np.column_stack(columns)
    return out


def clfcbf_kkt(load: Loader = _shipped) -> CheckResult:
    """A CLF-CBF QP of the point robot in the sphere world, solved by OSQP, against its KKT.

    The multipliers of the rows at their bounds are recovered by least squares (not from
    OSQP), and stationarity, primal feasibility and the multipliers' signs are checked.
    """
    world = load_world("sphereworld")
    point = load("point")
    problem = Problem.create(
        point, world, world.starts[0, :2], world.goals[1, :2], PotentialParams(Shape.QUADRATIC, 1.0)
    )
    state = evaluate(problem, problem.total_potential(), problem.start)
    params = ClfCbfParams(c_v=1.0, c_h=1.0, m=1.0)
    data = ClfCbfController(params, 1.0).build(state)
    solution = QpSolver(data).solve(data)
    if solution.velocity is None or solution.slack is None:
        return CheckResult("clfcbf_kkt", False, f"OSQP found no answer ({solution.status})")
    z = np.concatenate([solution.velocity, [solution.slack]])
    p, a = data.P.toarray(), data.A.toarray()
    az = a @ z
    scale = 1.0 + float(np.abs(az).max())
    feasibility = float(max(0.0, (data.lower - az).max(), (az - data.upper).max())) / scale
    at_upper = np.isfinite(data.upper) & (np.abs(az - data.upper) <= 1e-6 * scale)
    at_lower = np.isfinite(data.lower) & (np.abs(az - data.lower) <= 1e-6 * scale)
    active = at_upper | at_lower
    gradient = p @ z + data.q
    # P z + q + A_activeᵀ y = 0, y ≥ 0 on upper bounds and ≤ 0 on lower bounds.
    y = np.zeros(a.shape[0])
    if active.any():
        y[active] = np.linalg.lstsq(a[active].T, -gradient, rcond=None)[0]
    stationarity = float(np.abs(gradient + a.T @ y).max()) / (1.0 + float(np.abs(gradient).max()))
    wrong_sign = float(max(0.0, (-y[at_upper & ~at_lower]).max(initial=0.0),
                           y[at_lower & ~at_upper].max(initial=0.0)))  # fmt: skip
    worst = max(stationarity, feasibility, wrong_sign)
    passed = worst <= KKT_TOLERANCE
    return CheckResult(
        "clfcbf_kkt",
        passed,
        f"stationarity {stationarity:.3g}, feasibility {feasibility:.3g}, multiplier signs "
        f"{wrong_sign:.3g} with {int(active.sum())} active rows (tolerance {KKT_TOLERANCE:g})",
        {
            "stationarity": stationarity,
            "feasibility": feasibility,
            "multiplier_sign": wrong_sign,
            "tolerance": KKT_TOLERANCE,
        },
    )


def classic_scenario(load: Loader = _shipped) -> CheckResult:
    """The classic point-robot gradient plan from start 1 to g2 against its known result."""
    world = load_world("sphereworld")
    result = Scenario("point", "potential", 0, 1, *POINT_GRADIENT).run(world, load("point"))
    error = abs(result.final_distance - CLASSIC_FINAL_DISTANCE)
    passed = (
        result.status == "converged" and result.steps == CLASSIC_STEPS
    ) and error <= CLASSIC_TOLERANCE
    return CheckResult(
        "classic_scenario",
        passed,
        f"{result.status} in {result.steps} steps, {result.final_distance:.10g} m from g2 "
        f"(known: converged in {CLASSIC_STEPS} steps, {CLASSIC_FINAL_DISTANCE:.10g} m)",
        {
            "steps": float(result.steps),
            "known_steps": float(CLASSIC_STEPS),
            "final_distance_error": error,
            "tolerance": CLASSIC_TOLERANCE,
        },
    )


def run_selftest(two_link_urdf: Path | None = None, load: Loader = _shipped) -> SelfTestReport:
    """Every check, in order; a check that raises is a failed check naming the error.

    Args:
        two_link_urdf: The two-link arm's URDF for its Jacobian check (the shipped one if
            ``None``).
        load: Gives the shipped robots (loaded once per process by default).
    """
    began = time.perf_counter()
    checks: list[tuple[str, Callable[[], CheckResult]]] = [
        ("two_link_jacobian", lambda: two_link_jacobian(two_link_urdf, load)),
        ("body_gradient", lambda: body_gradient(load)),
        ("clfcbf_kkt", lambda: clfcbf_kkt(load)),
        ("classic_scenario", lambda: classic_scenario(load)),
    ]
    results = []
    for name, check in checks:
        start = time.perf_counter()
        try:
            result = check()
        except Exception as exc:  # a check that cannot run is a failed check
            result = CheckResult(
                name, False, f"the check could not run: {type(exc).__name__}: {exc}"
            )
        elapsed = time.perf_counter() - start
        results.append(
            CheckResult(result.name, result.passed, result.detail, result.numbers, elapsed)
        )
    return SelfTestReport(
        all(r.passed for r in results), tuple(results), time.perf_counter() - began
    )
