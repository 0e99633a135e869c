"""Inverse kinematics by CLF-CBF descents from several seeds, each answer verified.

An attempt starts from a seed configuration (the initial guess first, then uniform draws inside
the joint limits) and runs the CLF-CBF planner toward the goal with the barrier rows of one
:class:`planners.Problem` (clearance margin, self-collision, joint limits). The planner's CLF
is one scalar row on ``||e||``: its minimum-norm velocity follows the gradient, which on an
ill-conditioned pose Jacobian zig-zags millimetres to centimetres short of the goal. Every
attempt that ends clear of obstacles is therefore polished by damped Gauss-Newton steps
``min ½||J Δq + e||² + ½λ||Δq||²`` under the same barrier rows (``∇d · Δq ≥ −γ (d − margin)``),
the joint limits and a step bound, each solved by OSQP. An attempt that reaches the goal is
verified independently (joint limits, the goal's residual on fresh kinematics, whole-body
clearance >= margin) before it is returned. The polish aims at half the tolerances, so that
the verified answers do not sit on their edge.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from enum import StrEnum

import numpy as np
import osqp
import pinocchio as pin
import scipy.sparse as sp
from numpy.typing import ArrayLike, NDArray

from armplan.goals import Goal, GoalTolerance, Residual, residual
from planners import (
    CancelFlag,
    ClfCbfParams,
    ClfCbfPlanner,
    DescentParams,
    InvalidParameterError,
    Problem,
    Protect,
    World,
)
from robots import ConfigurationError, Robot

FloatArray = NDArray[np.float64]

START_IN_COLLISION = "start_in_collision"
"""The status of an attempt whose seed is closer than the margin to an obstacle or itself."""
NOT_RUN = "not_run"
"""The status of an attempt cut short by the time limit or a cancellation before it planned."""

_DAMPING = 1e-6
"""Damping ``λ`` of the polishing steps [1/rad²] (the weighted error is in [m])."""
_BARRIER_RATE = 0.5
"""Rate ``γ`` of the barrier rows of the polishing steps: ``∇d · Δq ≥ −γ (d − margin)``."""
_STEP_BOUND = 0.2
"""Largest joint change of one polishing step [rad] or [m]."""
_HALVINGS = 4
"""Step halvings a polishing step tries before it gives up."""
_MIN_PROGRESS = 0.1
"""Smallest share of the error a polishing step must remove for the polish to go on: near a
solution Gauss-Newton steps remove most of it; steps that creep (a goal out of reach, a
limit or a barrier in the way) end the polish, and the next seed is tried."""


def _check(field: str, ok: bool, allowed: str, value: object) -> None:
    if not ok:
        raise InvalidParameterError(field, value, allowed)


def _positive(value: object) -> bool:
    return isinstance(value, int | float) and not isinstance(value, bool) and 0.0 < value < math.inf


def _count(value: object, least: int) -> bool:
    return isinstance(value, int) and not isinstance(value, bool) and value >= least


@dataclass(frozen=True)
class IkParams:
    """How an inverse-kinematics solve searches.

    Attributes:
        attempts: Seeds tried, the initial guess first if given (>= 1).
        seed: Seed of the RNG drawing the random seeds, uniform inside the joint limits.
        time_limit: Compute budget of the whole solve [s] (> 0).
        epsilon: Step size ``ε`` of each attempt's descent (> 0).
        nb_steps: Largest number of points of each attempt's descent (>= 1).
        refine_steps: Largest number of polishing steps after each descent (>= 0; 0 for none).
        position: Position tolerance [m] (> 0).
        orientation: Orientation tolerance [rad] (> 0).
        joint: Joint tolerance of a configuration goal [rad] or [m] (> 0).
        c_v: CLF rate ``c_V`` of the descent's QP (> 0).
        c_h: CBF rate ``c_h`` of the descent's QP (> 0).

    Raises:
        InvalidParameterError: A field outside its range (the error names the field).
    """

    attempts: int = 8
    seed: int = 0
    time_limit: float = 1.0
    epsilon: float = 0.1
    nb_steps: int = 300
    refine_steps: int = 30
    position: float = 1e-3
    orientation: float = 1e-2
    joint: float = 1e-3
    c_v: float = 1.0
    c_h: float = 1.0

    def __post_init__(self) -> None:
        _check("attempts", _count(self.attempts, 1), "an integer >= 1", self.attempts)
        _check("seed", _count(self.seed, 0), "an integer >= 0", self.seed)
        _check("nb_steps", _count(self.nb_steps, 1), "an integer >= 1", self.nb_steps)
        _check("refine_steps", _count(self.refine_steps, 0), "an integer >= 0", self.refine_steps)
        for name in ("time_limit", "epsilon", "position", "orientation", "joint", "c_v", "c_h"):
            value = getattr(self, name)
            _check(name, _positive(value), "a finite number > 0", value)

    @property
    def tolerance(self) -> GoalTolerance:
        """The tolerances as a goal's."""
        return GoalTolerance(self.position, self.orientation, self.joint)


class IkStatus(StrEnum):
    """How a solve ended."""

    SOLVED = "solved"
    """An attempt reached the goal and passed verification."""
    NOT_REACHED = "not_reached"
    """No attempt reached the goal within the tolerances."""
    TIMED_OUT = "timed_out"
    """The time limit passed before an attempt reached the goal."""
    CANCELLED = "cancelled"
    """The cancel flag was set before an attempt reached the goal."""


@dataclass(frozen=True)
class IkAttempt:
    """One seed's attempt.

    Attributes:
        seed: The seed configuration, (nq,) (read-only).
        status: The descent's :class:`planners.Status` value, ``start_in_collision`` for a
            seed closer than the margin to an obstacle or to itself (skipped), ``not_run``
            for one cut short before it planned, or ``verified`` / ``unverified`` after a
            polish.
        steps: Descent steps plus polishing steps taken.
        position_error: Final position error [m]; NaN without a position part.
        orientation_error: Final orientation error [rad]; NaN without an orientation part.
        note: Why the attempt ended, one sentence.
    """

    seed: FloatArray
    status: str
    steps: int
    position_error: float
    orientation_error: float
    note: str = ""


@dataclass(frozen=True)
class IkResult:
    """The outcome of a solve.

    Attributes:
        status: How the solve ended.
        reason: One sentence with the numbers behind it.
        configuration: The answer, (nq,) (read-only), or ``None``.
        position_error: Position error at the answer (or the best attempt) [m]; NaN if none.
        orientation_error: Orientation error there [rad]; NaN if none.
        joint_error: Largest joint error there [rad] or [m]; NaN unless a configuration goal.
        min_clearance: True smallest distance at the answer over obstacles and self pairs
            [m]; NaN without an answer, ``inf`` with nothing protected.
        attempts: Every attempt, in order.
        elapsed: Wall-clock time of the solve [s].
    """

    status: IkStatus
    reason: str
    configuration: FloatArray | None
    position_error: float
    orientation_error: float
    joint_error: float
    min_clearance: float
    attempts: tuple[IkAttempt, ...]
    elapsed: float

    @property
    def found(self) -> bool:
        """Whether the solve returned a verified configuration."""
        return self.status is IkStatus.SOLVED


@dataclass(frozen=True)
class _Check:
    """A configuration's goal error and clearance."""

    q: FloatArray
    residual: Residual
    clearance: float
    h_min: float


def _readonly(q: FloatArray) -> FloatArray:
    out = np.array(q, dtype=float)
    out.setflags(write=False)
    return out


def _measure(problem: Problem, goal: Goal, q: FloatArray) -> _Check:
    """Goal error and whole-body clearance at ``q``, on fresh kinematics."""
    robot = problem.robot
    state = robot.kinematics(np.asarray(q, dtype=float))
    res = residual(goal, robot, state)
    barrier = problem.protection.barrier(state)
    return _Check(np.array(q, dtype=float), res, barrier.minimum, barrier.h_minimum)


def _verify(
    problem: Problem, goal: Goal, tolerance: GoalTolerance, q: FloatArray
) -> tuple[_Check | None, str]:
    """``q`` re-checked from scratch: limits, the goal's residual, clearance >= margin."""
    try:
        problem.robot.check_configuration(q, "answer")
    except ConfigurationError as err:
        return None, f"outside the joint limits ({err})"
    check = _measure(problem, goal, q)
    if not tolerance.reached(check.residual):
        return None, f"not within the tolerances: {tolerance.describe(check.residual)}"
    if check.clearance < problem.margin:
        return None, f"clearance {check.clearance:.4g} m < margin {problem.margin:g} m"
    return check, ""


def _polish_step(problem: Problem, check: _Check) -> FloatArray | None:
    """One damped Gauss-Newton step under the barrier rows and the limits, or ``None``."""
    robot = problem.robot
    q = check.q
    if not np.all((robot.lower_limits <= q) & (q <= robot.upper_limits)):
        return None  # no step within the limits from outside them
    state = robot.kinematics(q)
    res = residual(problem.goal_spec, robot, state)
    barrier = problem.protection.barrier(state)
    jac, e = res.jacobian, res.vector
    nv = q.size
    hessian = jac.T @ jac + _DAMPING * np.eye(nv)
    rows = barrier.active
    grad = barrier.gradient[rows]
    lower_q = np.maximum(robot.lower_limits - q, -_STEP_BOUND)
    upper_q = np.minimum(robot.upper_limits - q, _STEP_BOUND)
    a = sp.csc_matrix(np.vstack([grad, np.eye(nv)]))
    lower = np.concatenate([-_BARRIER_RATE * barrier.h[rows], lower_q])
    upper = np.concatenate([np.full(int(rows.sum()), np.inf), upper_q])
    solver = osqp.OSQP()
    solver.setup(
        sp.triu(sp.csc_matrix(hessian), format="csc"),
        jac.T @ e,
        a,
        lower,
        upper,
        verbose=False,
        eps_abs=1e-9,
        eps_rel=1e-9,
        polishing=False,
        max_iter=4000,
    )
    out = solver.solve(raise_error=False)
    dq = out.x
    if dq is None or not np.all(np.isfinite(dq)):
        return None
    return np.asarray(dq, dtype=float)


def _polish(
    problem: Problem,
    tolerance: GoalTolerance,
    check: _Check,
    steps: int,
    deadline: float,
    cancel: CancelFlag | None,
) -> tuple[_Check, int]:
    """Polishing steps from ``check`` until within ``tolerance``, no step helps, or time ends."""
    goal = problem.goal_spec
    robot = problem.robot
    taken = 0
    while taken < steps and not tolerance.reached(check.residual):
        if time.perf_counter() > deadline or (cancel is not None and cancel.is_set):
            break
        dq = _polish_step(problem, check)
        if dq is None:
            break
        better: _Check | None = None
        for _ in range(_HALVINGS):
            q_next = robot.clamp(check.q + dq)
            trial = _measure(problem, goal, q_next)
            if trial.h_min >= 0.0 and trial.residual.norm < check.residual.norm:
                better = trial
                break
            dq = 0.5 * dq
        if better is None:
            break
        progress = 1.0 - better.residual.norm / check.residual.norm
        check = better
        taken += 1
        if progress < _MIN_PROGRESS:
            break
    return check, taken


@dataclass(frozen=True)
class Reach:
    """How far a frame can get from the first joint of its chain.

    Attributes:
        joint: Name of the chain's first joint (fixed to the universe).
        origin: Its origin in the world, (3,) [m].
        radius: An upper bound on the frame's distance from it at any configuration [m]: the
            sum of the chain's link lengths (joint to joint, then to the frame).
    """

    joint: str
    origin: FloatArray
    radius: float


def reach(robot: Robot, frame_id: int) -> Reach | None:
    """The :class:`Reach` of a frame, or ``None`` when it has no fixed bound.

    A chain whose joints all rotate keeps its frame within the sum of its links of its first
    joint; a prismatic or free joint has no such bound.
    """
    model = robot.model
    frame = model.frames[frame_id]
    chain = []
    joint = int(frame.parentJoint)
    while joint > 0:
        chain.append(joint)
        joint = int(model.parents[joint])
    if not chain:
        return None
    for j in chain:  # revolute joints, bounded or not, aligned or not: JointModelR*
        if not str(model.joints[j].shortname()).startswith("JointModelR"):
            return None
    radius = float(np.linalg.norm(frame.placement.translation))
    radius += sum(float(np.linalg.norm(model.jointPlacements[j].translation)) for j in chain[:-1])
    first = chain[-1]
    data = model.createData()
    pin.forwardKinematics(model, data, pin.neutral(model))
    origin = np.array(data.oMi[first].translation, dtype=float)
    origin.setflags(write=False)
    return Reach(str(model.names[first]), origin, radius)


def _out_of_reach(robot: Robot, goal: Goal, tolerance: GoalTolerance) -> tuple[float, str] | None:
    """The least position error and why, for a goal beyond its frame's reach; else ``None``."""
    if goal.position is None or goal.configuration is not None:
        return None
    bound = reach(robot, goal.frame_id)
    if bound is None:
        return None
    distance = float(np.linalg.norm(np.asarray(goal.position) - bound.origin))
    if distance <= bound.radius + tolerance.position:
        return None
    least = distance - bound.radius
    return least, (
        f"the goal position is {distance:.4g} m from {bound.joint}, beyond the reach of "
        f"{goal.frame} ({bound.radius:.4g} m, the sum of its links): every configuration ends "
        f"at least {least * 1e3:.3g} mm from it; no seed was tried"
    )


def _seeds(robot: Robot, params: IkParams, initial: FloatArray | None) -> list[FloatArray]:
    rng = np.random.default_rng(params.seed)
    seeds = [] if initial is None else [initial]
    while len(seeds) < params.attempts:
        seeds.append(rng.uniform(robot.lower_limits, robot.upper_limits))
    return seeds


def solve_ik(
    robot: Robot,
    world: World,
    goal: Goal,
    *,
    params: IkParams | None = None,
    initial: ArrayLike | None = None,
    margin: float = 0.0,
    self_collision: bool | None = None,
    protect: Protect | str | None = None,
    cancel: CancelFlag | None = None,
) -> IkResult:
    """A configuration of ``robot`` that reaches ``goal`` clear of ``world`` and of itself.

    Args:
        robot: The robot.
        world: The obstacles.
        goal: What to reach (position, pose, orientation or configuration).
        params: Attempts, seed, time limit, descent and tolerances; the defaults if ``None``.
        initial: A first seed configuration, (nq,), inside the joint limits; ``None`` for
            random seeds only.
        margin: Clearance margin [m], >= 0: the answer keeps every distance >= ``margin``.
        self_collision: Keep the robot's own bodies apart; ``None`` as
            :meth:`planners.Problem.create` decides (yes for whole-body protection on spatial
            arms).
        protect: ``tool`` or ``body``; the robot's default if ``None``.
        cancel: Stops the solve ``cancelled`` at the next step it is read set.

    Returns:
        The answer with its status; ``solved`` only for a verified configuration.

    Raises:
        robots.ConfigurationError: ``initial`` has the wrong size, a non-finite value, or is
            outside the joint limits.
        planners.InvalidParameterError: ``margin`` is negative or not finite.
        planners.UnknownChoiceError: ``protect`` is not ``tool`` or ``body``.
        planners.NoCollisionBodiesError: ``protect`` is ``body`` on a robot without
            collision geometry.
    """
    t0 = time.perf_counter()
    params = params or IkParams()
    deadline = t0 + params.time_limit
    tolerance = params.tolerance
    target = GoalTolerance(0.5 * params.position, 0.5 * params.orientation, 0.5 * params.joint)
    q_init = None if initial is None else robot.check_configuration(initial, "initial")
    beyond = _out_of_reach(robot, goal, tolerance)
    if beyond is not None:
        return IkResult(
            IkStatus.NOT_REACHED,
            beyond[1],
            None,
            beyond[0],
            math.nan,
            math.nan,
            math.nan,
            (),
            time.perf_counter() - t0,
        )
    seeds = _seeds(robot, params, q_init)
    base = Problem.create(
        robot, world, seeds[0], goal, protect=protect, margin=margin, self_collision=self_collision
    )
    # The answer must be inside the joint limits: the descent keeps them on every robot.
    clfcbf = ClfCbfParams(c_v=params.c_v, c_h=params.c_h, joint_limits=True)
    attempts: list[IkAttempt] = []
    best: _Check | None = None
    stop: IkStatus | None = None
    for index, seed in enumerate(seeds):
        left = deadline - time.perf_counter()
        if cancel is not None and cancel.is_set:
            stop = IkStatus.CANCELLED
            break
        if left <= 0.0:
            stop = IkStatus.TIMED_OUT
            break
        start = _measure(base, goal, seed)
        if start.h_min < 0.0 or start.clearance < 0.0:
            attempts.append(
                IkAttempt(
                    _readonly(seed),
                    START_IN_COLLISION,
                    0,
                    start.residual.position_error,
                    start.residual.orientation_error,
                    f"seed {start.clearance:.4g} m from the nearest obstacle or body "
                    f"(margin {base.margin:g} m)",
                )
            )
            continue
        descent = DescentParams(
            epsilon=params.epsilon,
            nb_steps=params.nb_steps,
            goal_tolerance=params.position,
            orientation_tolerance=params.orientation,
            joint_tolerance=params.joint,
            time_limit=left,
            stop_at_goal=True,
        )
        plan = ClfCbfPlanner(descent, clfcbf).plan(base.with_start(seed), cancel)
        status, steps, note = plan.status.value, plan.steps, plan.reason
        last = plan.path[-1]
        if plan.status.value in ("collision", "diverged") and plan.steps > 0:
            last = plan.path[-2]
        end = _measure(base, goal, last)
        if plan.status.value != "cancelled" and end.h_min >= 0.0 and np.all(np.isfinite(last)):
            end, polished = _polish(base, target, end, params.refine_steps, deadline, cancel)
            steps += polished
        answer, why = _verify(base, goal, tolerance, end.q)
        if answer is not None:
            status = "verified"
        elif status == "converged":
            status, note = "unverified", f"{note}; rejected: {why}"
        attempts.append(
            IkAttempt(
                _readonly(seed),
                status,
                steps,
                end.residual.position_error,
                end.residual.orientation_error,
                note,
            )
        )
        if answer is not None:
            return _result(
                IkStatus.SOLVED,
                f"attempt {index + 1} of {len(seeds)} reached the goal: "
                f"{tolerance.describe(answer.residual)}; clearance {answer.clearance:.4g} m "
                f"(margin {base.margin:g} m)",
                answer,
                attempts,
                t0,
            )
        if end.h_min >= 0.0 and (best is None or end.residual.norm < best.residual.norm):
            best = end
    return _failure(stop, params, tolerance, best, attempts, cancel, t0)


def _failure(
    stop: IkStatus | None,
    params: IkParams,
    tolerance: GoalTolerance,
    best: _Check | None,
    attempts: list[IkAttempt],
    cancel: CancelFlag | None,
    t0: float,
) -> IkResult:
    """The result of a solve that found no verified answer."""
    ran = [a for a in attempts if a.status != START_IN_COLLISION]
    if stop is None and cancel is not None and cancel.is_set:
        stop = IkStatus.CANCELLED
    if stop is None and time.perf_counter() - t0 > params.time_limit:
        stop = IkStatus.TIMED_OUT
    if best is None:
        closest = (
            f"all {len(attempts)} seeds tried started closer than the margin to an obstacle or "
            "to the robot itself"
            if attempts and not ran
            else "no attempt ended clear of the obstacles"
        )
    else:
        closest = f"the best attempt ended {tolerance.describe(best.residual)}"
    if stop is IkStatus.CANCELLED:
        why = f"cancelled ({cancel.reason if cancel is not None else 'cancelled'})"
        lead = f"{why} after {len(attempts)} of {params.attempts} attempts"
    elif stop is IkStatus.TIMED_OUT:
        lead = (
            f"the time limit of {params.time_limit:g} s passed after {len(attempts)} of "
            f"{params.attempts} attempts"
        )
    else:
        stop = IkStatus.NOT_REACHED
        lead = f"none of {len(attempts)} attempts reached the goal ({len(ran)} planned)"
    nan = math.nan
    res = None if best is None else best.residual
    return IkResult(
        stop,
        f"{lead}: {closest}",
        None,
        nan if res is None else res.position_error,
        nan if res is None else res.orientation_error,
        nan if res is None else res.joint_error,
        nan,
        tuple(attempts),
        time.perf_counter() - t0,
    )


def _result(
    status: IkStatus, reason: str, answer: _Check, attempts: list[IkAttempt], t0: float
) -> IkResult:
    res = answer.residual
    return IkResult(
        status,
        reason,
        _readonly(answer.q),
        res.position_error,
        res.orientation_error,
        res.joint_error,
        answer.clearance,
        tuple(attempts),
        time.perf_counter() - t0,
    )
