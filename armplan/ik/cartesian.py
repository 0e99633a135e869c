"""Cartesian paths: a frame moved along straight segments through poses, one IK step at a time.

From a start configuration, the frame ``link`` moves along the straight segment from its pose
at the start to the first waypoint, then from each waypoint to the next: positions on the
line, orientations by spherical linear interpolation (slerp, the shorter way round), as
MoveIt's ``computeCartesianPath`` does. Each segment is cut into ``n`` equal steps, ``n`` the
least number that keeps every step within ``max_step`` [m] of translation and
:attr:`CartesianParams.rotation_step` [rad] of rotation (at least :data:`MIN_STEPS_FOR_JUMP`
when relative jumps are detected, as MoveIt does). The rotation step defaults to
``max_step / ROTATION_RADIUS``: a point :data:`ROTATION_RADIUS` from the frame moves at most
``max_step`` by the rotation, and never more than :data:`MAX_ROTATION_STEP`.

Each step's configuration comes from the previous one by damped Newton iterations on the 6-D
pose error ``e = log6(T⁻¹ M(q))`` (``T`` the step's pose, ``M`` the frame's), with the
minimum-norm step ``Δq = −Jᵀ (J Jᵀ + λ I)⁻¹ e``, ``J = Jlog6 · J_local`` and
``λ = ½‖e‖² + 10⁻⁹`` (negligible near the solution, so convergence is quadratic). A step is
solved when the frame is within ``position_tolerance`` [m] and ``orientation_tolerance``
[rad] of its pose; the iterations aim at a tenth of both. A solution outside the joint limits
is solved again with every iterate clipped into them (a redundant arm may find one inside);
failing that, the path stops there (``joint_limit``). A step that does not converge stops the
path (``ik_failed``). With a checker, every configuration must be valid (inside the limits,
every body clear of the obstacles and of the robot itself by the margin) and every straight
motion between consecutive configurations certified clear, else the path stops
(``collision``). A step that moves no joint by more than :data:`STILL` adds no point.

``fraction`` is MoveIt's: with ``N`` waypoints, a path that completed segments ``0 … i − 1``
and ``k`` of the ``n`` steps of segment ``i`` has ``(i + k / n) / N``. Joint-space jumps are
then found on the whole path, as MoveIt's ``checkJointSpaceJump`` finds them: with
``jump_threshold`` > 0, a step whose joint-space distance (MoveIt's ``RobotState::distance``:
the sum of the joints' absolute changes) exceeds ``jump_threshold`` times the mean step
(:func:`relative_jump`); else, with an absolute threshold > 0, a revolute joint changing by
more than ``revolute_jump_threshold`` [rad] or a prismatic one by more than
``prismatic_jump_threshold`` [m] in one step (:func:`absolute_jump`). The path is cut before
the first jump, and ``fraction`` is multiplied by the share of points kept.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Final, Protocol

import numpy as np
import pinocchio as pin
from numpy.typing import ArrayLike, NDArray

from armplan.goals import DEFAULT_ORIENTATION_WEIGHT
from armplan.ik.cartesian_status import MAX_STEPS as MAX_STEPS
from armplan.ik.cartesian_status import CartesianStatus as CartesianStatus
from armplan.ik.exceptions import CartesianParameterError, PathTooLongError, UnknownLinkError
from planners import CancelFlag
from robots import Robot, frame_jacobian

FloatArray = NDArray[np.float64]

ROTATION_RADIUS: Final = DEFAULT_ORIENTATION_WEIGHT
"""Distance from the frame of the point whose motion bounds the rotation step [m/rad]."""
MAX_ROTATION_STEP: Final = 0.1
"""Largest default rotation step [rad]."""
MIN_STEPS_FOR_JUMP: Final = 10
"""Fewest steps per segment when relative jumps are detected (MoveIt's
``MIN_STEPS_FOR_JUMP_THRESH``: fewer steps make the mean step a poor yardstick)."""
POSITION_TOLERANCE: Final = 1e-5
"""A step is solved with the frame this close to its position [m]."""
ORIENTATION_TOLERANCE: Final = 1e-4
"""A step is solved with the frame's rotation this close to its orientation [rad]."""
ITERATIONS: Final = 20
"""Most Newton iterations per step."""
NEWTON_STEP_BOUND: Final = 0.5
"""Largest joint change of one Newton iteration [rad] or [m] (a longer step is scaled down)."""
STILL: Final = 1e-12
"""A step that moves no joint by more than this adds no point [rad] or [m]."""
_DAMPING_FLOOR: Final = 1e-9
"""Least damping ``λ`` of the Newton iterations."""
_AIM: Final = 0.1
"""The iterations go on until the errors are this share of the tolerances (or run out)."""


def _positive(value: object) -> bool:
    return isinstance(value, int | float) and not isinstance(value, bool) and 0.0 < value < math.inf


def _non_negative(value: object) -> bool:
    return (
        isinstance(value, int | float) and not isinstance(value, bool) and 0.0 <= value < math.inf
    )


def _count(value: object) -> bool:
    return isinstance(value, int) and not isinstance(value, bool) and value >= 1


@dataclass(frozen=True)
class CartesianParams:
    """How a Cartesian path is cut into steps, solved and checked for jumps.

    Attributes:
        max_step: Largest translation of the frame per step [m] (> 0).
        max_rotation_step: Largest rotation of the frame per step [rad] (> 0); ``None`` for
            ``min(max_step / ROTATION_RADIUS, MAX_ROTATION_STEP)``.
        jump_threshold: Relative jump factor (>= 0; 0 for none): a step longer in joint space
            than this times the mean step is a jump.
        revolute_jump_threshold: Largest change of a revolute joint per step [rad] (>= 0; 0
            for none); used only without ``jump_threshold``.
        prismatic_jump_threshold: Largest change of a prismatic joint per step [m] (>= 0; 0
            for none); used only without ``jump_threshold``.
        position_tolerance: A step is solved within this distance [m] (> 0).
        orientation_tolerance: A step is solved within this angle [rad] (> 0).
        iterations: Most Newton iterations per step (>= 1).
        max_steps: Most steps of the whole path (>= 1).

    Raises:
        CartesianParameterError: A field outside its range (the error names the field).
    """

    max_step: float
    max_rotation_step: float | None = None
    jump_threshold: float = 0.0
    revolute_jump_threshold: float = 0.0
    prismatic_jump_threshold: float = 0.0
    position_tolerance: float = POSITION_TOLERANCE
    orientation_tolerance: float = ORIENTATION_TOLERANCE
    iterations: int = ITERATIONS
    max_steps: int = MAX_STEPS

    def __post_init__(self) -> None:
        positive = ["max_step", "position_tolerance", "orientation_tolerance"]
        if self.max_rotation_step is not None:
            positive.append("max_rotation_step")
        for name in positive:
            value = getattr(self, name)
            if not _positive(value):
                raise CartesianParameterError(name, value, "a finite number > 0")
        for name in ("jump_threshold", "revolute_jump_threshold", "prismatic_jump_threshold"):
            value = getattr(self, name)
            if not _non_negative(value):
                raise CartesianParameterError(name, value, "a finite number >= 0 (0: off)")
        for name in ("iterations", "max_steps"):
            value = getattr(self, name)
            if not _count(value):
                raise CartesianParameterError(name, value, "an integer >= 1")

    @property
    def rotation_step(self) -> float:
        """The largest rotation of the frame per step in force [rad]."""
        if self.max_rotation_step is not None:
            return float(self.max_rotation_step)
        return min(self.max_step / ROTATION_RADIUS, MAX_ROTATION_STEP)


class MotionOutcome(Protocol):
    """What a certified motion check says (:class:`rrt.collision.MotionCheck`)."""

    @property
    def clear(self) -> bool:
        """Whether the whole motion is certified clear by the margin."""

    @property
    def capped(self) -> bool:
        """Whether it gave up before certifying it."""

    @property
    def row(self) -> int | None:
        """The row found within the margin, if any."""

    @property
    def distance(self) -> float:
        """That row's distance [m]."""


class NearestRow(Protocol):
    """The nearest row at a configuration (:class:`rrt.collision.Nearest`)."""

    @property
    def distance(self) -> float:
        """Its signed distance [m]."""

    @property
    def row(self) -> int | None:
        """Its row, if any."""


class PathChecker(Protocol):
    """State and motion checks with whole-body protection (:class:`rrt.collision.CollisionChecker`).

    Attributes:
        margin: The clearance margin [m].
    """

    margin: float

    def valid(self, q: ArrayLike) -> bool:
        """Whether ``q`` is inside the joint limits with every row above the margin."""

    def motion(self, qa: ArrayLike, qb: ArrayLike) -> MotionOutcome:
        """The certified check of the straight motion ``qa → qb``."""

    def nearest(self, q: ArrayLike) -> NearestRow:
        """The smallest signed distance at ``q`` and its row."""

    def label(self, row: int) -> str:
        """A row's name (``body / obstacle`` or ``body / body``)."""


@dataclass(frozen=True)
class CartesianPath:
    """A Cartesian path as far as it could be followed.

    Attributes:
        status: How it ended.
        reason: One sentence with the numbers behind it.
        link: The frame that follows the waypoints.
        path: Configurations, the start first, (n, nq) [rad] or [m] (read-only).
        positions: The frame's position at each configuration, (n, 3) [m] (read-only).
        orientations: Its orientation there, quaternions ``[x, y, z, w]``, (n, 4) (read-only).
        fraction: MoveIt's share of the path achieved, in [0, 1] (see the module).
        steps: Steps of the whole path as planned.
        segment_steps: Steps of each segment, one per waypoint.
        length: Length of the whole path [m] (sum of the segments' translations).
        position_error: Largest distance of the frame from its step's pose over the points
            after the start [m] (0 with no such point).
        orientation_error: Largest angle of the frame from its step's orientation there [rad].
        stopped_at: The step (1 = the first of the path) where the path stopped, or the first
            point cut by a jump; ``None`` when complete.
    """

    status: CartesianStatus
    reason: str
    link: str
    path: FloatArray
    positions: FloatArray
    orientations: FloatArray
    fraction: float
    steps: int
    segment_steps: tuple[int, ...]
    length: float
    position_error: float
    orientation_error: float
    stopped_at: int | None

    @property
    def complete(self) -> bool:
        """Whether every waypoint was reached."""
        return self.status is CartesianStatus.COMPLETE


def links(robot: Robot) -> list[str]:
    """The names of the robot's links (its model's body frames), in model order."""
    return [str(f.name) for f in robot.model.frames if f.type == pin.FrameType.BODY]


def link_frame(robot: Robot, name: str | None) -> tuple[str, int]:
    """The name and frame id of a link of ``robot`` (its tool frame if ``None`` or empty).

    Raises:
        UnknownLinkError: The model has no link of that name.
    """
    if not name:
        return robot.tool_frame, int(robot.tool_frame_id)
    known = links(robot)
    if name not in known:
        raise UnknownLinkError(name, known)
    return name, int(robot.model.getFrameId(name, pin.FrameType.BODY))


def interpolate(a: pin.SE3, b: pin.SE3, s: float) -> pin.SE3:
    """The pose a share ``s`` ∈ [0, 1] of the way from ``a`` to ``b``.

    The position is on the straight line, the orientation by slerp (the shorter way round).
    """
    qa, qb = pin.Quaternion(a.rotation), pin.Quaternion(b.rotation)
    rotation = qa.slerp(s, qb).matrix()
    position = (1.0 - s) * a.translation + s * b.translation
    return pin.SE3(np.asarray(rotation), np.asarray(position))


def rotation_angle(a: pin.SE3, b: pin.SE3) -> float:
    """The angle of the rotation from ``a``'s orientation to ``b``'s [rad]."""
    return float(np.linalg.norm(pin.log3(a.rotation.T @ b.rotation)))


def segment_steps(a: pin.SE3, b: pin.SE3, params: CartesianParams) -> int:
    """The steps that cut the segment ``a → b`` within the step bounds of ``params``."""
    translation = float(np.linalg.norm(b.translation - a.translation))
    rotation = rotation_angle(a, b)
    # A hair of slack, so that a segment of exactly k steps is cut into k, not k + 1.
    n = max(
        1,
        math.ceil(translation / params.max_step - 1e-9),
        math.ceil(rotation / params.rotation_step - 1e-9),
    )
    if params.jump_threshold > 0.0:
        n = max(n, MIN_STEPS_FOR_JUMP)
    return n


def step_distances(deltas: ArrayLike) -> FloatArray:
    """Joint-space distance of each step, MoveIt's: the sum of the joints' absolute changes.

    Args:
        deltas: Joint changes of each step, (n − 1, nv) [rad] or [m].
    """
    d = np.atleast_2d(np.asarray(deltas, dtype=float))
    return np.asarray(np.abs(d).sum(axis=1), dtype=float)


def relative_jump(deltas: ArrayLike, factor: float) -> int | None:
    """Where MoveIt's relative jump detection cuts a path, or ``None`` if it does not.

    A step whose distance (:func:`step_distances`) exceeds ``factor`` times the mean step is a
    jump; the path keeps the points before the first one.

    Args:
        deltas: Joint changes of each step, (n − 1, nv) [rad] or [m]; ``n`` points.
        factor: The jump threshold (> 0).

    Returns:
        The number of points kept (the first jump's step ``i`` goes from point ``i`` to
        ``i + 1``: ``i + 1`` points are kept), or ``None`` without a jump.
    """
    d = step_distances(deltas) if np.size(deltas) else np.zeros(0)
    if d.size == 0:
        return None
    threshold = factor * float(d.mean())
    above = np.flatnonzero(d > threshold)
    return int(above[0]) + 1 if above.size else None


def absolute_jump(
    deltas: ArrayLike, revolute: float, prismatic: float, kinds: Sequence[str]
) -> int | None:
    """Where MoveIt's absolute jump detection cuts a path, or ``None`` if it does not.

    Args:
        deltas: Joint changes of each step, (n − 1, nv) [rad] or [m].
        revolute: Largest change of a revolute joint per step [rad]; 0 for no check.
        prismatic: Largest change of a prismatic joint per step [m]; 0 for no check.
        kinds: ``revolute``, ``prismatic`` or another kind (not checked), per velocity index.

    Returns:
        The number of points kept (the points before the first jump), or ``None``.
    """
    d = np.abs(np.atleast_2d(np.asarray(deltas, dtype=float)))
    if not np.size(deltas):
        return None
    limit = np.array(
        [
            revolute if k == "revolute" and revolute > 0.0 else
            prismatic if k == "prismatic" and prismatic > 0.0 else np.inf
            for k in kinds
        ]
    )  # fmt: skip
    rows = np.flatnonzero(np.any(d > limit, axis=1))
    return int(rows[0]) + 1 if rows.size else None


def joint_kinds(robot: Robot) -> list[str]:
    """``revolute``, ``prismatic`` or ``other`` for each velocity index of the robot's model."""
    model = robot.model
    kinds = ["other"] * int(model.nv)
    for j in range(1, int(model.njoints)):
        joint = model.joints[j]
        name = str(joint.shortname())
        kind = (
            "revolute"
            if name.startswith("JointModelR")
            else "prismatic"
            if name.startswith("JointModelP")
            else "other"
        )
        for k in range(int(joint.idx_v), int(joint.idx_v) + int(joint.nv)):
            kinds[k] = kind
    return kinds


@dataclass(frozen=True)
class _Solve:
    """One step's Newton iterations."""

    q: FloatArray
    position_error: float
    orientation_error: float
    iterations: int
    converged: bool
    pose: pin.SE3


def _solve(
    robot: Robot,
    frame: int,
    q: FloatArray,
    target: pin.SE3,
    params: CartesianParams,
    clip: bool,
) -> _Solve:
    """Damped Newton iterations from ``q`` toward ``target`` (iterates clipped if ``clip``)."""
    model = robot.model
    qk = np.array(q, dtype=float)
    aim_p = _AIM * params.position_tolerance
    aim_r = _AIM * params.orientation_tolerance
    it = 0
    while True:
        robot.kinematics(qk)
        pose = robot.data.oMf[frame]
        p_err = float(np.linalg.norm(pose.translation - target.translation))
        r_err = float(np.linalg.norm(pin.log3(target.rotation.T @ pose.rotation)))
        if (p_err <= aim_p and r_err <= aim_r) or it == params.iterations:
            break
        err = target.actInv(pose)
        e = np.asarray(pin.log6(err).vector, dtype=float)
        jac = np.asarray(pin.Jlog6(err)) @ frame_jacobian(model, robot.data, frame, pin.LOCAL)
        damping = 0.5 * float(e @ e) + _DAMPING_FLOOR
        dq = -jac.T @ np.linalg.solve(jac @ jac.T + damping * np.eye(6), e)
        biggest = float(np.abs(dq).max())
        if biggest > NEWTON_STEP_BOUND:
            dq *= NEWTON_STEP_BOUND / biggest
        qk = np.asarray(pin.integrate(model, qk, dq), dtype=float)
        if clip:
            qk = robot.clamp(qk)
        it += 1
    converged = p_err <= params.position_tolerance and r_err <= params.orientation_tolerance
    return _Solve(qk, p_err, r_err, it, converged, pin.SE3(pose))


def _outside(robot: Robot, q: FloatArray) -> int | None:
    """The first joint of ``q`` outside its limits, or ``None``."""
    bad = np.flatnonzero((q < robot.lower_limits) | (q > robot.upper_limits))
    return int(bad[0]) if bad.size else None


@dataclass(frozen=True)
class _Stop:
    """Why and where a path stopped."""

    status: CartesianStatus
    why: str


def _step(
    robot: Robot, frame: int, q: FloatArray, target: pin.SE3, params: CartesianParams
) -> _Solve | _Stop:
    """The configuration of one step from ``q``, or why there is none."""
    solve = _solve(robot, frame, q, target, params, clip=False)
    if not solve.converged:
        return _Stop(
            CartesianStatus.IK_FAILED,
            f"the inverse kinematics did not converge: the frame stayed "
            f"{solve.position_error:.3g} m and {solve.orientation_error:.3g} rad from the step's "
            f"pose after {solve.iterations} iterations (tolerances "
            f"{params.position_tolerance:g} m, {params.orientation_tolerance:g} rad)",
        )
    bad = _outside(robot, solve.q)
    if bad is None:
        return solve
    clipped = _solve(robot, frame, q, target, params, clip=True)
    if clipped.converged and _outside(robot, clipped.q) is None:
        return clipped
    name = robot.joint_names[bad]
    return _Stop(
        CartesianStatus.JOINT_LIMIT,
        f"it needs {name} = {solve.q[bad]:.4g}, outside its limits "
        f"[{robot.lower_limits[bad]:.4g}, {robot.upper_limits[bad]:.4g}], and no solution "
        "inside them was found",
    )


def _collision(checker: PathChecker, q_prev: FloatArray, q: FloatArray) -> str | None:
    """Why ``q`` or the motion to it is not clear, or ``None`` if both are."""
    if not checker.valid(q):
        near = checker.nearest(q)
        where = "" if near.row is None else f"{checker.label(near.row)} "
        return (
            f"its configuration has {where}at d = {near.distance:.4g} m (margin "
            f"{checker.margin:g} m)"
        )
    motion = checker.motion(q_prev, q)
    if motion.clear:
        return None
    if motion.row is None:
        return "the motion to it could not be certified clear within its evaluation limit"
    return (
        f"the motion to it passes {checker.label(motion.row)} at d = {motion.distance:.4g} m "
        f"(margin {checker.margin:g} m)"
    )


def _readonly(rows: list[FloatArray], width: int) -> FloatArray:
    out = np.array(rows, dtype=float).reshape(-1, width)
    out.setflags(write=False)
    return out


def _quaternion(pose: pin.SE3) -> FloatArray:
    """``[x, y, z, w]`` of a pose's orientation."""
    return np.asarray(pin.Quaternion(pose.rotation).coeffs(), dtype=float)


def cartesian_path(
    robot: Robot,
    start: ArrayLike,
    waypoints: Sequence[pin.SE3],
    params: CartesianParams,
    *,
    link: str | None = None,
    checker: PathChecker | None = None,
    cancel: CancelFlag | None = None,
) -> CartesianPath:
    """Move ``link`` from its pose at ``start`` along straight segments through ``waypoints``.

    Args:
        robot: The robot (its data is updated in place).
        start: Start configuration, (nq,), inside the joint limits.
        waypoints: Poses of ``link`` in the world frame, at least one.
        params: Step sizes, jump detection and the Newton iterations' tolerances.
        link: A link of the robot (:func:`links`); the robot's tool frame if ``None`` or empty.
        checker: State and motion checks (e.g. :meth:`rrt.collision.CollisionChecker.of` of a
            problem with whole-body protection); ``None`` to check nothing but the limits.
        cancel: Set (from another thread) to stop the path ``cancelled`` at its next step.

    Returns:
        The path as far as it was followed, whatever its status.

    Raises:
        UnknownLinkError: ``link`` is not a link of the robot.
        CartesianParameterError: No waypoint.
        PathTooLongError: The path takes more than ``params.max_steps`` steps.
        robots.ConfigurationError: ``start`` has the wrong size, a non-finite value, or is
            outside the joint limits.
    """
    name, frame = link_frame(robot, link)
    q0 = robot.check_configuration(start, "start_state")
    if not waypoints:
        raise CartesianParameterError("waypoints", [], "a list of at least one pose")
    robot.kinematics(q0)
    first = pin.SE3(robot.data.oMf[frame])
    ends = [first, *(pin.SE3(w) for w in waypoints)]
    counts = tuple(segment_steps(a, b, params) for a, b in itertools.pairwise(ends))
    total = sum(counts)
    if total > params.max_steps:
        raise PathTooLongError(total, params.max_steps)
    length = sum(
        float(np.linalg.norm(b.translation - a.translation)) for a, b in itertools.pairwise(ends)
    )
    points, positions, orientations = [q0], [first.translation.copy()], [_quaternion(first)]
    p_worst, r_worst = 0.0, 0.0

    def result(
        status: CartesianStatus, reason: str, fraction: float, at: int | None
    ) -> CartesianPath:
        return CartesianPath(
            status=status,
            reason=reason,
            link=name,
            path=_readonly(points, robot.nq),
            positions=_readonly(positions, 3),
            orientations=_readonly(orientations, 4),
            fraction=float(fraction),
            steps=total,
            segment_steps=counts,
            length=length,
            position_error=p_worst,
            orientation_error=r_worst,
            stopped_at=at,
        )

    if checker is not None and not checker.valid(q0):
        unclear = _collision(checker, q0, q0) or "it is not valid"
        return result(
            CartesianStatus.START_IN_COLLISION,
            f"the start is not clear: {unclear.removeprefix('its configuration has ')}; nothing "
            "was followed",
            0.0,
            0,
        )
    q_prev = q0
    step = 0
    stop: _Stop | None = None
    done, share = 0, 0.0
    for (a, b), n in zip(itertools.pairwise(ends), counts, strict=True):
        for j in range(1, n + 1):
            step += 1
            if cancel is not None and cancel.is_set:
                stop = _Stop(CartesianStatus.CANCELLED, f"it was cancelled ({cancel.reason})")
                break
            target = b if j == n else interpolate(a, b, j / n)
            outcome = _step(robot, frame, q_prev, target, params)
            if isinstance(outcome, _Stop):
                stop = outcome
                break
            q = outcome.q
            if checker is not None:
                why = _collision(checker, q_prev, q)
                if why is not None:
                    stop = _Stop(CartesianStatus.COLLISION, why)
                    break
            if float(np.abs(q - q_prev).max()) > STILL:
                points.append(q)
                positions.append(outcome.pose.translation.copy())
                orientations.append(_quaternion(outcome.pose))
                p_worst = max(p_worst, outcome.position_error)
                r_worst = max(r_worst, outcome.orientation_error)
            q_prev = q
            share = j / n
        if stop is not None:
            break
        done, share = done + 1, 0.0
    steps_text = (
        f"{total} steps of at most {params.max_step:g} m and {params.rotation_step:.3g} rad"
    )
    if stop is None:
        status, fraction, at = CartesianStatus.COMPLETE, 1.0, None
        reason = (
            f"followed all {len(waypoints)} waypoint(s), {length:.4g} m, in {steps_text}; the "
            f"frame kept within {p_worst:.2g} m and {r_worst:.2g} rad of every step's pose"
        )
    else:
        status, at = stop.status, step
        fraction = (done + share) / len(waypoints)
        reason = (
            f"stopped at step {step} of {total} (on the way to waypoint {done}, fraction "
            f"{fraction:.4g}): "
            f"{stop.why}"
        )
    cut = _jumps(robot, points, params)
    if cut is not None:
        keep, why = cut
        fraction *= keep / len(points)
        earlier = reason if stop is not None else ""
        del points[keep:], positions[keep:], orientations[keep:]
        status, at = CartesianStatus.JUMP, keep
        reason = f"{why}; the path is cut before it (fraction {fraction:.4g})"
        if earlier:
            reason += f"; it had {earlier}"
    return result(status, reason, fraction, at)


def _jumps(
    robot: Robot, points: list[FloatArray], params: CartesianParams
) -> tuple[int, str] | None:
    """Where the jump detection of ``params`` cuts ``points``, and why; ``None`` if it does not."""
    if len(points) < 2:
        return None
    model = robot.model
    deltas = np.array([pin.difference(model, a, b) for a, b in itertools.pairwise(points)])
    if params.jump_threshold > 0.0:
        keep = relative_jump(deltas, params.jump_threshold)
        if keep is None:
            return None
        d = step_distances(deltas)
        return keep, (
            f"a joint-space jump from point {keep - 1} to point {keep}: a step of "
            f"{d[keep - 1]:.4g} (sum of the joints' changes) > jump_threshold "
            f"{params.jump_threshold:g} × the mean step {d.mean():.4g}"
        )
    revolute, prismatic = params.revolute_jump_threshold, params.prismatic_jump_threshold
    if revolute <= 0.0 and prismatic <= 0.0:
        return None
    kinds = joint_kinds(robot)
    keep = absolute_jump(deltas, revolute, prismatic, kinds)
    if keep is None:
        return None
    row = np.abs(deltas[keep - 1])
    limit = np.array(
        [revolute if k == "revolute" else prismatic if k == "prismatic" else 0.0 for k in kinds]
    )
    j = int(np.flatnonzero((limit > 0.0) & (row > limit))[0])
    joint = robot.joint_names[j] if len(robot.joint_names) == model.nv else f"velocity {j}"
    return keep, (
        f"a joint-space jump from point {keep - 1} to point {keep}: {joint} changes by "
        f"{row[j]:.4g}, above its {kinds[j]} jump threshold {limit[j]:g}"
    )
