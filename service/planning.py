"""Answering plan requests, without any transport: bytes in, a plan or an exception out."""

from __future__ import annotations

import dataclasses
import json
import logging
import re
import time
from collections import OrderedDict
from collections.abc import Mapping, Sequence
from typing import Final, TypeVar

import numpy as np
from numpy.typing import NDArray
from pydantic import BaseModel

import planners
import robots
from armplan import goals
from armplan.ik import IkParams, IkResult, IkStatus, solve_ik
from armplan.rrt import RrtConnectPlanner, RrtParams
from armplan.rrt.collision import CollisionChecker
from armplan.rrt.params import TIME_LIMIT as RRT_TIME_LIMIT
from armplan.selftest import run_selftest
from armplan.trajectories import JointLimits, Trajectory, TrajectoryError, time_path
from armplan.viewer.motion import TimedMotion
from planners.escape import Escape, EscapeStatus, leave_margin, prepend
from planners.protection import BodyProtection
from planners.sweep import sweep, sweep_pairs
from robots.distance_text import distance_text
from service.collisions import check_names, collision_rules, rules_key
from service.errors import (
    MalformedJsonError,
    NestingTooDeepError,
    PayloadTooLargeError,
    StartInCollisionError,
    StartInMarginError,
    SweepTooLargeError,
)
from service.progress import ProgressReporter, ProgressSink
from service.protocol import (
    MAX_JSON_DEPTH,
    MAX_REQUEST_BYTES,
    MAX_SWEEP_CELLS,
    AttachedObjectSpec,
    IkAttemptReply,
    IkRequest,
    IkResponse,
    LocalAttempt,
    PlanRequest,
    PlanResponse,
    RobotInfo,
    RobotRequest,
    RobotsReply,
    SelfTestReply,
    SweepRequest,
    SweepResponse,
    TraceReply,
    TrajectoryReply,
    UrdfRobotSpec,
    WorldSpec,
    WorldVersion,
)
from service.provenance import provenance
from service.urdf_robots import UrdfAccess, UrdfRobots
from service.worker_view import WorkerView
from service.worlds import SharedWorld, WorldStore

LOG = logging.getLogger(__name__)


M = TypeVar("M", bound=BaseModel)
"""A request model."""

_STRUCTURE = re.compile(rb'[\[\]{}"\\]')
"""The bytes of JSON text that open or close arrays, objects and strings, and escapes."""
_UNICODE_ESCAPE: Final = b"\\u"
"""The start of a ``\\uXXXX`` escape: the only way UTF-8 JSON text can hold a surrogate."""
_NAN: Final = b"NaN"
_INFINITY: Final = b"Infinity"
"""The non-standard number tokens :func:`json.loads` reads (``-Infinity`` included)."""
WORLD_CACHE_SIZE: Final = 8

WARM_UP_REQUESTS: Final = (
    {"robot": "point", "planner": "potential", "start": [-7.5, 1.5], "goal": [8.25, 0.0]},
    {"robot": "point", "planner": "clfcbf", "start": [-7.5, 1.5], "goal": [8.25, 0.0]},
    {"robot": "two_link", "planner": "potential", "start": [-2.951, 1.3], "goal": [8.25, 0.0]},
    {
        "robot": "panda",
        "planner": "clfcbf",
        "start": [0.0, 0.0, 0.0, -1.5, 0.0, 1.5, 0.8],
        "goal": [0.4, 0.0, 0.5],
        "nb_steps": 2,
    },
    {
        "robot": "ur5",
        "planner": "potential",
        "start": [0.0, -1.5, 1.5, 0.0, 1.5, 0.0],
        "goal": [0.4, 0.2, 0.4],
        "nb_steps": 2,
    },
)
"""Requests a worker plans once before it announces itself, so that the first client's request
finds parsing, planning and the reply's JSON warm."""
"""How many inline worlds a worker keeps built (with their coal objects), last used first."""


def _nests_deeper_than(payload: bytes, cap: int) -> bool:
    """Whether the arrays and objects of JSON text nest deeper than ``cap`` (strings skipped).

    Linear in the payload, and stops at the first level above ``cap``; text with at most
    ``cap`` opening brackets and braces (strings included) cannot nest deeper and is not scanned.
    """
    if payload.count(b"[") + payload.count(b"{") <= cap:
        return False
    depth, in_string, skip_to = 0, False, -1
    for match in _STRUCTURE.finditer(payload):
        at = match.start()
        if at < skip_to:
            continue
        char = payload[at : at + 1]
        if in_string:
            if char == b"\\":
                skip_to = at + 2
            elif char == b'"':
                in_string = False
        elif char == b'"':
            in_string = True
        elif char in (b"[", b"{"):
            depth += 1
            if depth > cap:
                return True
        elif char in (b"]", b"}"):
            depth -= 1
    return False


def _has_lone_surrogate(data: object) -> bool:
    """Whether a string of parsed JSON (key or value) holds a lone UTF-16 surrogate."""
    stack = [data]
    while stack:
        item = stack.pop()
        if isinstance(item, str):
            try:
                item.encode("utf-8")
            except UnicodeEncodeError:
                return True
        elif isinstance(item, dict):
            stack.extend([*item.keys(), *item.values()])
        elif isinstance(item, list):
            stack.extend(item)
    return False


def _plain_json(payload: bytes) -> bool:
    r"""Whether pydantic's JSON reader reads ``payload`` as :func:`json.loads` does.

    ASCII text without ``\u`` escapes (no lone surrogate, no invalid UTF-8) and without the
    ``NaN`` and ``Infinity`` tokens, which only :func:`json.loads` accepts.
    """
    return (
        payload.isascii()
        and _UNICODE_ESCAPE not in payload
        and _NAN not in payload
        and _INFINITY not in payload
    )


def parse_request(payload: bytes) -> PlanRequest:
    """A validated plan request from its JSON payload (see :func:`parse_message`)."""
    return parse_message(payload, PlanRequest)


def parse_message(payload: bytes, model: type[M]) -> M:
    """A validated request from its JSON payload.

    Args:
        payload: The request's JSON.
        model: The request's model: :class:`PlanRequest`, :class:`SweepRequest` or
            :class:`IkRequest`.

    ``NaN``, ``Infinity`` and numbers too large for a float (``1e400``) are read as
    non-finite numbers, so that they are reported as such by the validation.

    Raises:
        PayloadTooLargeError: The payload is above :data:`MAX_REQUEST_BYTES`.
        NestingTooDeepError: Arrays and objects nest deeper than :data:`MAX_JSON_DEPTH`.
        MalformedJsonError: The payload is empty, not UTF-8, not JSON, or holds a lone UTF-16
            surrogate escape, which is not text.
        pydantic.ValidationError: The JSON does not follow the request schema.
    """
    if len(payload) > MAX_REQUEST_BYTES:
        raise PayloadTooLargeError(
            f"the request is {len(payload)} bytes, above the cap of {MAX_REQUEST_BYTES} bytes"
        )
    if not payload.strip():
        raise MalformedJsonError("the request is empty; send a JSON object")
    if _nests_deeper_than(payload, MAX_JSON_DEPTH):
        raise NestingTooDeepError()
    if _plain_json(payload):
        try:
            return model.model_validate_json(payload)
        except Exception:  # the reading below gives the error
            pass
    try:
        data = json.loads(payload.decode("utf-8"))
    except UnicodeDecodeError as exc:
        raise MalformedJsonError(f"the request is not UTF-8 text: {exc}") from exc
    except (json.JSONDecodeError, ValueError) as exc:
        raise MalformedJsonError(f"the request is not valid JSON: {exc}") from exc
    if _UNICODE_ESCAPE in payload and _has_lone_surrogate(data):
        raise MalformedJsonError(
            "the request holds a lone UTF-16 surrogate escape (\\ud800 to \\udfff), which "
            "is not text"
        )
    return model.model_validate(data)


def build_world(
    spec: str | WorldSpec, shipped: Mapping[str, planners.World] | None = None
) -> planners.World:
    """The world of a request: a shipped one by name, or an inline one.

    Args:
        spec: The request's ``world``.
        shipped: Shipped worlds already loaded, by name; read from the package if omitted.

    Raises:
        planners.UnknownWorldError: No shipped world has that name.
        planners.WorldFormatError: An inline obstacle the core rejects (e.g. radius 0).
    """
    if isinstance(spec, str):
        if shipped is None:
            return planners.load_world(spec)
        world = shipped.get(spec)
        if world is None:
            raise planners.UnknownWorldError(spec, sorted(shipped))
        return world
    return planners.World.from_dict(spec.model_dump(exclude_none=True))


def start_distance(problem: planners.Problem) -> tuple[float, str]:
    """The start's smallest protected signed distance [m] and its row's name.

    Read through the problem's own barrier rows (the tool point, or every collision body and
    pair of its own bodies); ``inf`` and ``""`` without rows.
    """
    if isinstance(problem.protection, BodyProtection):  # the compiled branch and bound
        near = CollisionChecker.of(problem).nearest(problem.start)
        if near.row is None:
            return float("inf"), ""
        return float(near.distance), problem.protection.label(near.row)
    barrier = problem.protection.barrier(problem.robot.kinematics(problem.start))
    if barrier.distance.size == 0:
        return float("inf"), ""
    row = int(np.argmin(barrier.distance))
    return float(barrier.distance[row]), problem.protection.label(row)


def check_start(problem: planners.Problem) -> float:
    """Refuse a start that touches or is inside an obstacle.

    A start clear of contact but closer than the margin is not refused: the plan leaves the
    margin first (:func:`planners.escape.leave_margin`).

    Returns:
        The start's smallest protected signed distance [m] (> 0).

    Raises:
        StartInCollisionError: The smallest protected signed distance at the start is <= 0.
    """
    distance, label = start_distance(problem)
    if distance <= 0.0:
        raise StartInCollisionError(label, distance, problem.margin)
    return distance


ESCAPE_TIMING_SHARE: Final = 0.999
"""The trajectory of a start inside the margin is certified by this share of the start's
distance (instead of the margin): no point of the timed curve comes closer than the start."""


def way_out(problem: planners.Problem, distance: float) -> Escape | None:
    """The way out of the margin of a start ``distance`` [m] > 0 from everything, or ``None``.

    ``None`` when the start is outside the margin (``distance > margin``).

    Raises:
        StartInMarginError: No way out keeps every point as far from everything as the start.
    """
    if distance > problem.margin:
        return None
    escape = leave_margin(problem)
    if escape.status is EscapeStatus.CLEAR:  # the rows' own distances put it outside
        return None
    if escape.status is EscapeStatus.STUCK:
        raise StartInMarginError(escape.closest, escape.start_distance, escape.margin,
                                 escape.reason)  # fmt: skip
    return escape


def escape_warning(escape: Escape) -> str:
    """The reply's warning about a start inside the margin and its way out."""
    return (
        f"the start is inside the margin {escape.margin:g} m ({escape.closest} at "
        f"d = {escape.start_distance:.4g} m): the path first leaves the margin, in "
        f"{escape.steps} steps that keep every point at least as far from everything as the "
        f"start, to d = {escape.end_distance:.4g} m"
    )


def _point_text(values: NDArray[np.float64]) -> str:
    """A point as a request writes it, e.g. ``[3.75, 0]``."""
    return "[" + ", ".join(f"{float(v) + 0.0:.6g}" for v in values) + "]"


def _configuration_warnings(
    problem: planners.Problem, configuration: NDArray[np.float64]
) -> list[str]:
    """Why a goal configuration cannot be reached: barrier rows at or below the margin there.

    One sentence naming the closest row (obstacle or self-collision pair) and how many more.
    """
    if isinstance(problem.protection, BodyProtection):  # clear: no row needs computing
        near = CollisionChecker.of(problem).nearest(configuration)
        if near.row is None or near.distance - problem.margin > 0.0:
            return []
    barrier = problem.protection.barrier(problem.robot.kinematics(configuration))
    rows = np.flatnonzero(barrier.h <= 0.0)
    if rows.size == 0:
        return []
    row = int(rows[np.argmin(barrier.h[rows])])
    kind = "self-collision pair " if problem.protection.is_self(row) else ""
    more = f" and {rows.size - 1} more" if rows.size > 1 else ""
    return [
        f"goal configuration is in collision: {kind}{problem.protection.label(row)} at "
        f"{distance_text(float(barrier.distance[row]))}{more} (margin {problem.margin:g} m): no "
        "plan can reach it"
    ]


def goal_warnings(problem: planners.Problem) -> list[str]:
    """Why the goal cannot be reached, from the world's own distances at the goal point.

    A goal inside a filled obstacle, outside a hollow (enclosing) sphere, or on an obstacle's
    surface (where the repulsive potential is infinite) gets one sentence per obstacle.

    A configuration goal gets one sentence per barrier row (obstacle or self pair) at or
    below the margin there; an orientation goal none. With whole-body protection, an obstacle
    that the robot's collision rules allow a body on the goal frame's joint to touch (e.g. the
    hand, or an object it holds) gets none.

    Args:
        problem: The validated problem.

    Returns:
        The sentences, in the world's obstacle order; empty for a goal in free space.
    """
    goal_spec = problem.goal_spec
    if goal_spec.configuration is not None:
        return _configuration_warnings(problem, goal_spec.configuration)
    if goal_spec.position is None:
        return []
    world = problem.world
    distance = world.clearance(problem.goal).distance
    goal = _point_text(problem.goal[: problem.robot.task_dim])
    touching = _touching(problem) if problem.robot.allowed_obstacles else frozenset()
    found = []
    for index in (int(i) for i in np.flatnonzero(distance <= 0.0)):
        d = float(distance[index]) + 0.0
        label = world.label(index)
        if label in touching:
            continue
        hollow = index < len(world.spheres) and world.spheres[index].hollow
        if d == 0.0:
            where = f"on the surface of {'the enclosing ' if hollow else ''}{label}"
        elif hollow:
            where = f"outside the enclosing {label}"
        else:
            where = f"inside {label}"
        found.append(f"goal {goal} is {where} (d = {d:.4g} m): no plan can reach it")
    return found


def _touching(problem: planners.Problem) -> frozenset[str]:
    """The obstacles a body on the goal frame's joint may touch (whole-body protection)."""
    if not isinstance(problem.protection, BodyProtection):
        return frozenset()
    robot = problem.robot
    joint = robot.model.frames[problem.goal_spec.frame_id].parentJoint
    near = {
        i for i, g in enumerate(robot.collision_model.geometryObjects) if g.parentJoint == joint
    }
    return frozenset(name for name, bodies in robot.allowed_obstacles.items() if bodies & near)


def _finite(value: float) -> float | None:
    """``value``, or ``None`` when it is not finite (NaN: not applicable)."""
    return float(value) if np.isfinite(value) else None


def _goal_tolerance(request: PlanRequest, robot: robots.Robot) -> float:
    """The request's goal tolerance, else the robot's default [m]."""
    if request.goal_tolerance is not None:
        return request.goal_tolerance
    return planners.SPATIAL_GOAL_TOLERANCE if robot.spatial else 0.01


def _plan_ik(
    request: PlanRequest, problem: planners.Problem, cancel: planners.CancelFlag | None
) -> IkResult:
    """The inverse kinematics of a plan request's goal, its start the first seed."""
    tolerance = _goal_tolerance(request, problem.robot)
    budget = IkParams().time_limit
    if request.time_limit is not None:
        budget = min(budget, request.time_limit)
    params = IkParams(
        time_limit=budget,
        position=tolerance,
        orientation=request.orientation_tolerance,
        joint=request.joint_tolerance,
    )
    return solve_ik(
        problem.robot,
        problem.world,
        problem.goal_spec,
        params=params,
        initial=problem.start,
        margin=problem.margin,
        self_collision=problem.self_collision,
        protect=problem.protect,
        cancel=cancel,
    )


FALLBACK_STATUSES: Final = frozenset(
    {
        planners.Status.STALLED,
        planners.Status.COLLISION,
        planners.Status.INFEASIBLE,
        planners.Status.DIVERGED,
        planners.Status.MAX_STEPS,
    }
)
"""How a local plan ends when the fallback plans again (``max_steps`` only short of the goal)."""


def _falls_back(result: planners.PlanResult) -> bool:
    """Whether a local plan failed in a way a sampling-based plan may fix."""
    return result.status in FALLBACK_STATUSES and not result.goal_reached


def _certified(problem: planners.Problem, result: planners.PlanResult) -> planners.PlanResult:
    """A local plan that reached its goal, checked between its points.

    The descent planners keep each point clear by the margin; with whole-body protection the
    straight motion between each two points is then certified by the compiled checks
    (:meth:`rrt.collision.CollisionChecker.motion`). A plan with a segment that is not
    certified comes back ``collision`` at that segment's first point, its reason saying why
    (so that the fallback plans again); any other plan as it is.
    """
    if not isinstance(problem.protection, BodyProtection) or len(result.path) < 2:
        return result
    checker = CollisionChecker.of(problem)
    check = checker.path(result.path)
    k, motion = check.failed, check.motion
    if k is None:
        return result
    if motion.row is None:
        why = "could not be certified within its evaluation limit"
    else:
        why = (
            f"passes {checker.label(motion.row)} at {distance_text(motion.distance)} "
            f"(margin {problem.margin:g} m)"
        )
    return dataclasses.replace(
        result,
        status=planners.Status.COLLISION,
        reason=f"{result.reason}; but its motion from point {k} to point {k + 1} {why}",
        goal_reached=False,
        failed_step=k,
    )


def _plan_rrt(
    request: PlanRequest,
    problem: planners.Problem,
    cancel: planners.CancelFlag | None,
    began: float,
) -> planners.PlanResult:
    """RRT-Connect on ``problem``, within what is left of the request's time limit.

    The budget is the request's ``time_limit`` (or :data:`rrt.params.TIME_LIMIT`) less the
    time since ``began``; the goal tolerances are the request's (the robot's defaults).
    """
    tolerance = _goal_tolerance(request, problem.robot)
    budget = request.time_limit if request.time_limit is not None else RRT_TIME_LIMIT
    left = budget - (time.perf_counter() - began)
    planner = RrtConnectPlanner(
        RrtParams(seed=request.seed, time_limit=max(left, 1e-3)),
        goals.GoalTolerance(tolerance, request.orientation_tolerance, request.joint_tolerance),
    )
    return planner.plan(problem, cancel)


def _unreachable(problem: planners.Problem, answer: IkResult) -> planners.PlanResult:
    """The plan of a goal the inverse kinematics found no configuration for: the start alone.

    ``unreachable`` when every attempt ran and none reached the goal; ``timed_out`` or
    ``cancelled`` when the solve was cut short.
    """
    robot = problem.robot
    status, why = planners.Status.UNREACHABLE, "no configuration reaches the goal"
    if answer.status is IkStatus.TIMED_OUT:
        status, why = planners.Status.TIMED_OUT, "no configuration found in time"
    elif answer.status is IkStatus.CANCELLED:
        status, why = planners.Status.CANCELLED, "cancelled before a configuration was found"
    state = robot.kinematics(problem.start)
    clearance = problem.protection.barrier(state).minimum
    dim = robot.task_dim
    e = state.position - problem.goal
    return planners.PlanResult(
        status=status,
        reason=f"{why}: inverse kinematics: {answer.reason}",
        path=problem.start.reshape(1, -1).copy(),
        tool_path=state.position[:dim].reshape(1, -1).copy(),
        potential=np.full(1, np.nan),
        clearance=np.full(1, clearance),
        steps=0,
        min_clearance=clearance,
        final_distance=float(np.sqrt(e @ e)),
        goal_reached=False,
        failed_step=None if status is planners.Status.UNREACHABLE else 0,
    )


PREPARED_CACHE_SIZE: Final = 32
"""How many plan payloads a worker keeps prepared (the validated request, its problem and the
checks of its start and goal), last used first."""
VARIANT_CACHE_SIZE: Final = 4
"""How many variants of registered robots (another collision model, other fixed joint values)
a worker keeps loaded, last used first."""


class _Prepared:
    """A plan request validated once, with its problem and what was found about it.

    The problem's distances are functions of its configuration alone (no solver state is
    carried from one query to the next), so the start check and the goal's warnings found
    once hold for every plan of the same problem.

    Attributes:
        request: The validated request.
        problem: Its problem, on the robot and world the request named when it was built.
        start_distance: The start's distance :func:`check_start` found [m], once checked.
        warnings: :func:`goal_warnings` of ``problem``, once computed.
    """

    __slots__ = ("problem", "request", "start_distance", "warnings")

    def __init__(self, request: PlanRequest, problem: planners.Problem) -> None:
        self.request = request
        self.problem = problem
        self.start_distance: float | None = None
        self.warnings: tuple[str, ...] | None = None


class PlanExecutor:
    """Plans requests for one worker; owns the worker's robots and shipped worlds.

    Every registered robot is loaded once; one whose files are missing is left out (and
    reported as unknown). A request's other variants of it (``collision_model``,
    ``fixed_joints``) are loaded on first use and the last :data:`VARIANT_CACHE_SIZE` are kept
    loaded. Not thread-safe: a robot's Pinocchio data is updated in place, so
    one thread plans. Requests with ``visualize`` are drawn by ``view``, each on a page of its
    own; :meth:`close` stops its meshcat server and its pages. URDF robots of requests are
    loaded from the folders of ``urdf`` only, and the last
    :data:`service.urdf_robots.URDF_CACHE_SIZE` of them are kept loaded; the last
    :data:`WORLD_CACHE_SIZE` inline worlds are kept built, by content, so that a world sent
    again reuses its coal objects; the last :data:`PREPARED_CACHE_SIZE` plan payloads are kept
    validated with their problems, so that a payload sent again is planned at once.

    Args:
        worker_id: Id written in every reply.
        view: The worker's pages of plans; a new one (started on first use) if omitted.
        urdf: The folders whose URDF files requests may use; none if omitted.
    """

    def __init__(
        self,
        worker_id: str,
        view: WorkerView | None = None,
        urdf: UrdfAccess | None = None,
        worlds: WorldStore | None = None,
    ) -> None:
        self.worker_id = worker_id
        self.view = view if view is not None else WorkerView()
        self.urdf_robots = UrdfRobots(urdf if urdf is not None else UrdfAccess())
        self._robots: dict[str, robots.Robot] = {}
        self._variants: OrderedDict[tuple[str, robots.RobotVariant], robots.Robot] = OrderedDict()
        # Robots with collision rules, by their robot's id (kept with it) and the rules' key.
        self._held: OrderedDict[tuple[int, str], tuple[robots.Robot, robots.Robot]] = OrderedDict()
        for name in robots.names():
            try:
                self._robots[name] = robots.load(name)
            except robots.RobotError as exc:
                LOG.warning("robot %s is not available on this worker: %s", name, exc)
        self._worlds = {name: planners.load_world(name) for name in planners.shipped_worlds()}
        self._inline_worlds: OrderedDict[str, planners.World] = OrderedDict()
        # Each executor builds its own world of a shared version: the coal objects of a world
        # are used by one thread at a time (the planning thread, or the filters').
        self._shared_built: dict[str, tuple[SharedWorld, planners.World]] = {}
        self._prepared: OrderedDict[bytes, _Prepared] = OrderedDict()
        self.shared_worlds = worlds if worlds is not None else WorldStore.create()
        self.robots_reply = RobotsReply(
            robots=[RobotInfo.of(r) for r in self._robots.values()],
            worlds=sorted(self._worlds),
        )

    def robot(
        self,
        spec: str | UrdfRobotSpec,
        collision_model: str | None = None,
        fixed_joints: Mapping[str, float] | None = None,
        attached_objects: Sequence[AttachedObjectSpec] | None = None,
        allowed_collisions: Sequence[Sequence[str]] | None = None,
    ) -> robots.Robot:
        """The robot of a request: a registered one by name, or a URDF robot.

        A registered robot asked for as it was loaded at start (no option, or options that
        name its default variant) is that robot; another variant is loaded on first use and
        kept among the last :data:`VARIANT_CACHE_SIZE` used. A robot that holds objects or
        allows collisions is the robot of the other options with those rules
        (:meth:`robots.Robot.with_collisions`), built on first use and kept among the last
        :data:`VARIANT_CACHE_SIZE` used, by that robot and the rules' canonical JSON.

        Args:
            spec: The request's ``robot``.
            collision_model: The request's ``collision_model``; the robot's default if ``None``.
            fixed_joints: The request's ``fixed_joints`` [rad] or [m]; neutral if ``None``.
            attached_objects: The request's ``attached_objects``; none if ``None``.
            allowed_collisions: The request's ``allowed_collisions``; none if ``None``.

        Raises:
            robots.UnknownRobotError: No robot has that name.
            robots.UnknownCollisionModelError: The robot has no such collision model.
            robots.FixedJointError: A joint that is not locked, or a value out of its limits.
            service.errors.ForbiddenError: URDF robots are not allowed, or not from there.
            service.errors.InvalidUrdfError: The URDF file or a package folder is missing.
            robots.RobotDataError: The URDF cannot be loaded.
            robots.UnknownFrameError: The tool frame or a locked joint is not in the URDF.
            robots.AttachmentError: An attached object's link or touch link that the robot
                lacks, or an id given twice or that is a link's name.
            service.errors.InvalidAttachedShapeError: A shape that is not a solid of the world
                format.
        """
        base = self._variant(spec, collision_model, fixed_joints)
        key = rules_key(attached_objects, allowed_collisions)
        if not key:
            return base
        kept = self._held.get((id(base), key))
        if kept is not None and kept[0] is base:
            self._held.move_to_end((id(base), key))
            return kept[1]
        rules = collision_rules(attached_objects, allowed_collisions, key)
        robot = base.with_collisions(rules)
        self._held[(id(base), key)] = (base, robot)
        while len(self._held) > VARIANT_CACHE_SIZE:
            self._held.popitem(last=False)
        return robot

    def _variant(
        self,
        spec: str | UrdfRobotSpec,
        collision_model: str | None,
        fixed_joints: Mapping[str, float] | None,
    ) -> robots.Robot:
        """The robot of a request without its collision rules (see :meth:`robot`)."""
        if not isinstance(spec, str):
            return self.urdf_robots.get(spec, collision_model, fixed_joints)
        robot = self._robots.get(spec)
        if robot is None:
            raise robots.UnknownRobotError(spec, sorted(self._robots))
        if collision_model is None and not fixed_joints:
            return robot
        variant = robot.variant_for(collision_model, fixed_joints)
        if variant == robot.variant:
            return robot
        key = (spec, variant)
        kept = self._variants.get(key)
        if kept is not None:
            self._variants.move_to_end(key)
            return kept
        kept = self._variants[key] = robots.load(
            spec,
            collision_model=variant.collision_model,
            fixed_joints=dict(variant.fixed_joints),
        )
        while len(self._variants) > VARIANT_CACHE_SIZE:
            self._variants.popitem(last=False)
        return kept

    def robot_of(self, request: RobotRequest) -> robots.Robot:
        """The robot of ``request``, with its variant and collision rules (:meth:`robot`).

        Its collision model, fixed joints, attached objects and allowed collisions.
        """
        return self.robot(
            request.robot,
            request.collision_model,
            request.fixed_joints,
            request.attached_objects,
            request.allowed_collisions,
        )

    def world(self, spec: str | WorldSpec) -> planners.World:
        """The world of a request: a shipped or shared one by name, or an inline one.

        Raises:
            planners.UnknownWorldError: No shipped or shared world has that name.
            planners.WorldFormatError: An inline sphere the core rejects (e.g. radius 0).
        """
        return self.world_entry(spec)[0]

    def world_entry(self, spec: str | WorldSpec) -> tuple[planners.World, SharedWorld | None]:
        """The world of a request, and the shared world's version it is (``None`` if not one).

        A name is a shipped world's, else a shared world's (its current version, built by this
        executor once per version). An inline
        world is built once per content (its JSON) and kept among the last
        :data:`WORLD_CACHE_SIZE` used; one the core rejects is not kept.

        Raises:
            planners.UnknownWorldError: No shipped or shared world has that name.
            planners.WorldFormatError: An inline sphere the core rejects (e.g. radius 0).
        """
        if isinstance(spec, str):
            if spec in self._worlds:
                return self._worlds[spec], None
            try:
                shared = self.shared_worlds.lookup(spec)
            except planners.UnknownWorldError:
                self._shared_built.pop(spec, None)
                raise
            kept = self._shared_built.get(spec)
            if kept is None or kept[0] is not shared:
                kept = self._shared_built[spec] = (shared, build_world(shared.spec, self._worlds))
            return kept[1], shared
        return self.build_world(spec), None

    def build_world(self, spec: WorldSpec) -> planners.World:
        """An inline world, built once per content and kept among the last few.

        Raises:
            planners.WorldFormatError: A sphere the core rejects (e.g. radius 0).
        """
        key = spec.model_dump_json(exclude_none=True)
        world = self._inline_worlds.get(key)
        if world is None:
            world = build_world(spec, self._worlds)
            self._inline_worlds[key] = world
            if len(self._inline_worlds) > WORLD_CACHE_SIZE:
                self._inline_worlds.popitem(last=False)
        else:
            self._inline_worlds.move_to_end(key)
        return world

    def warm_up(self) -> None:
        """Plan each of :data:`WARM_UP_REQUESTS` once and discard the replies.

        The requests go through this class's own :meth:`plan`, whatever a subclass makes of
        it (a test's executor may hold its plans until released). Best effort: a request
        that fails is logged and the worker starts anyway (its clients then get the error
        reply the failure maps to).
        """
        for request in WARM_UP_REQUESTS:
            try:
                PlanExecutor.plan(self, json.dumps(request).encode()).model_dump_json()
            except Exception:
                LOG.warning("warm-up request %s failed", request, exc_info=True)

    def problem(self, request: PlanRequest, target: goals.Goal | None = None) -> planners.Problem:
        """The validated problem of ``request`` (its start is checked by :func:`check_start`).

        Args:
            request: The plan request.
            target: The goal to plan to; the request's own if omitted.

        Raises:
            robots.RobotError: Unknown robot, or a start or goal the robot cannot take.
            goals.GoalError: A goal the robot cannot take (unknown frame, ...).
            planners.PlannerError: Unknown world or invalid parameter.
        """
        robot = self.robot_of(request)
        world = self.world(request.world)
        check_names(robot, world)
        problem = planners.Problem.create(
            robot,
            world,
            request.start,
            target if target is not None else request.target(robot),
            request.potential.params(),
            request.protect,
            margin=request.margin_for(robot),
            self_collision=request.self_collision,
        )
        return problem

    def _prepare(self, payload: bytes) -> _Prepared:
        """The validated request of ``payload`` and its problem, built once per payload.

        The last :data:`PREPARED_CACHE_SIZE` payloads that gave a problem are kept; one sent
        again reuses its request and problem while the robot and world it names resolve to
        the same objects as then (an inline world rebuilt, a shared world replaced or a URDF
        robot loaded again give a new problem). A payload that fails is not kept, so it fails
        the same way every time.

        Raises:
            Exception: What :func:`parse_request` and :meth:`problem` raise.
        """
        kept = self._prepared.get(payload)
        if kept is not None:
            request, problem = kept.request, kept.problem
            if (
                self.robot_of(request) is problem.robot
                and self.world(request.world) is problem.world
            ):
                self._prepared.move_to_end(payload)
                return kept
        request = parse_request(payload)
        prepared = _Prepared(request, self.problem(request))
        self._prepared[payload] = prepared
        if len(self._prepared) > PREPARED_CACHE_SIZE:
            self._prepared.popitem(last=False)
        return prepared

    def prepared(self, payload: bytes) -> tuple[PlanRequest, planners.Problem]:
        """The validated request of ``payload`` and its problem, as :meth:`plan` plans them.

        Built once per payload and kept (a later :meth:`plan` of the same payload reuses them).

        Raises:
            Exception: What :func:`parse_request` and :meth:`problem` raise.
        """
        kept = self._prepare(payload)
        return kept.request, kept.problem

    def plan(
        self,
        payload: bytes,
        cancel: planners.CancelFlag | None = None,
        progress: ProgressSink | None = None,
    ) -> PlanResponse:
        """Validate and plan one request.

        Args:
            payload: The request's JSON.
            cancel: Set (from another thread) to end the plan ``cancelled`` at its next step.
            progress: Receives the intermediate replies of a request with ``progress`` (a
                potential or clfcbf plan); they never change the plan.

        Returns:
            The plan, whatever its status, with :func:`goal_warnings` in its ``warnings``.

        Raises:
            StartInCollisionError: The start touches or is inside an obstacle (its smallest
                protected signed distance is <= 0); nothing is planned.
            Exception: Any failure; :func:`service.errors.error_detail` gives its code.
        """
        prepared = self._prepare(payload)
        request, problem = prepared.request, prepared.problem
        limits = (
            self.limits(request, problem.robot) if request.trajectory_for(problem.robot) else None
        )
        if prepared.start_distance is None:
            prepared.start_distance = check_start(problem)
        began = time.perf_counter()
        escape = way_out(problem, prepared.start_distance)
        solved: NDArray[np.float64] | None = None
        if request.ik and problem.goal_spec.configuration is None:
            answer = _plan_ik(request, problem, cancel)
            if not answer.found or answer.configuration is None:
                result = _unreachable(problem, answer)
                elapsed = time.perf_counter() - began
                unreached = PlanResponse.from_result(
                    result, request, self.worker_id, elapsed, problem=problem
                )
                stamp = self.world_stamp(request.world, problem.world)
                return unreached.model_copy(update={"world_version": stamp}) if stamp else unreached
            solved, asked = answer.configuration, problem.goal_spec
            target = goals.Goal.configuration_goal(problem.robot, solved)
            problem = self.problem(request, target)
            warnings = goal_warnings(problem)
        else:
            if prepared.warnings is None:
                prepared.warnings = tuple(goal_warnings(problem))
            warnings = list(prepared.warnings)
        origin = problem
        if escape is not None:  # plan from the way out's end; the reply's path starts here
            warnings.append(escape_warning(escape))
            problem = problem.with_start(escape.end)
        local: LocalAttempt | None = None
        traced: TraceReply | None = None
        tracer: planners.GradientPlanner | planners.ClfCbfPlanner | None = None
        name = request.planner
        if name == "rrtconnect":
            result = _plan_rrt(request, problem, cancel, began)
        else:
            kind = planners.PLANNERS[name]
            descent = request.descent_params(kind.default_descent(problem.robot))
            planner = kind.configured(descent, request.clfcbf_params())
            if request.progress and progress is not None:
                probe = planners.ProgressProbe()
                with ProgressReporter(probe, progress, request.id):
                    result = planner.plan(problem, cancel, probe)
            else:
                result = planner.plan(problem, cancel)
            if request.trace:
                tracer = planner
            fallback = request.fallback_for(problem.robot)
            if fallback and not _falls_back(result):
                result = _certified(problem, result)
            if fallback and _falls_back(result):
                local = LocalAttempt.of(name, result, time.perf_counter() - began)
                result = _plan_rrt(request, problem, cancel, began)
                tracer = None  # a trace would be of the local plan, not of the one answered
        timing = problem
        if escape is not None:
            result = prepend(escape, result, origin)
            # The way out is inside the margin: the timed curve (shortcuts and spline) is
            # certified by the start's own distance, so that nothing of it comes closer.
            timing = dataclasses.replace(
                origin, margin=min(origin.margin, ESCAPE_TIMING_SHARE * escape.start_distance)
            )
            problem = origin
        if tracer is not None:  # one row per point of the answered path, the way out included
            traced = TraceReply.from_trace(tracer.trace(problem, result))
        elapsed = time.perf_counter() - began
        timed, untimed = None, None
        if limits is not None:
            try:
                timed = time_path(timing, result.path, limits, rate=request.trajectory_rate)
            except TrajectoryError as exc:  # the plan is answered all the same
                untimed = f"the path could not be timed: {exc}"
        response = self._respond(request, problem, result, elapsed, warnings, timed)
        update: dict[str, object] = {}
        if untimed is not None:
            update["trajectory_error"] = untimed
        if local is not None:
            update.update(planner_used=RrtConnectPlanner.name, local_attempt=local)
        if traced is not None:
            update["trace"] = traced
        if request.provenance:
            named = request.world if isinstance(request.world, str) else None
            update["provenance"] = provenance(problem.robot, problem.world, named)
        if solved is not None:
            update.update(ik_configuration=solved.tolist(), tool_frame=asked.frame)
        stamp = self.world_stamp(request.world, problem.world)
        if stamp is not None:
            update["world_version"] = stamp
        return response.model_copy(update=update) if update else response

    @staticmethod
    def limits(request: PlanRequest, robot: robots.Robot) -> JointLimits:
        """The joint limits a request's trajectory keeps.

        Raises:
            trajectories.InvalidLimitError: A limit <= 0 or of the wrong size.
        """
        return JointLimits.for_robot(
            robot,
            velocity_scale=request.velocity_scale,
            acceleration_scale=request.acceleration_scale,
            velocity=request.velocity_limits,
            acceleration=request.acceleration_limits,
        )

    def _respond(
        self,
        request: PlanRequest,
        problem: planners.Problem,
        result: planners.PlanResult,
        elapsed: float,
        warnings: list[str],
        timed: Trajectory | None = None,
    ) -> PlanResponse:
        """The reply of a plan, with its trajectory if it was timed.

        A request with ``visualize`` is drawn on a page of its own (:attr:`view`), at the
        trajectory's own time if there is one.
        """
        trajectory = None if timed is None else TrajectoryReply.from_trajectory(timed)
        if not request.visualize:
            response = PlanResponse.from_result(
                result, request, self.worker_id, elapsed, warnings=warnings, problem=problem
            )
        else:
            motion = None if timed is None else TimedMotion(timed.times, timed.positions)
            shown = self.view.draw(problem, result, motion)
            response = PlanResponse.from_result(
                result,
                request,
                self.worker_id,
                elapsed,
                viewer_url=shown.url,
                viewer_error=shown.error,
                viewer_ttl_s=shown.ttl_s,
                warnings=warnings,
                problem=problem,
            )
        if trajectory is None:
            return response
        return response.model_copy(update={"trajectory": trajectory})

    def selftest(
        self, payload: bytes = b"", cancel: planners.CancelFlag | None = None
    ) -> SelfTestReply:
        """Run the self-test on this installation (the query's payload is not read).

        Args:
            payload: Ignored: the self-test takes no parameters.
            cancel: Ignored: the self-test takes well under a second.
        """
        del payload, cancel
        return SelfTestReply.from_report(run_selftest(load=self.robot), self.worker_id)

    def ik(self, payload: bytes, cancel: planners.CancelFlag | None = None) -> IkResponse:
        """Validate and answer one inverse-kinematics request.

        Args:
            payload: The request's JSON.
            cancel: Set (from another thread) to end the solve ``cancelled``.

        Returns:
            A verified configuration, or why none was found, whatever the status.

        Raises:
            Exception: Any failure; :func:`service.errors.error_detail` gives its code.
        """
        request = parse_message(payload, IkRequest)
        robot = self.robot_of(request)
        world = self.world(request.world)
        check_names(robot, world)
        target = request.target(robot)
        initial = (
            None
            if request.initial is None
            else robot.check_configuration(request.initial, "initial")
        )
        protect = planners.Protect.parse(request.protect or robot.default_protect)
        self_collision = request.self_collision
        if self_collision is None:
            self_collision = robot.spatial and protect is planners.Protect.BODY
        margin = request.margin_for(robot)
        params = IkParams(
            attempts=request.attempts,
            seed=request.seed,
            time_limit=request.time_limit,
            position=request.goal_tolerance_for(robot),
            orientation=request.orientation_tolerance,
            joint=request.joint_tolerance,
        )
        began = time.perf_counter()
        answer = solve_ik(
            robot,
            world,
            target,
            params=params,
            initial=initial,
            margin=margin,
            self_collision=self_collision,
            protect=protect,
            cancel=cancel,
        )
        elapsed = time.perf_counter() - began
        q = answer.configuration
        position = None
        if q is not None:
            robot.kinematics(q)
            position = [float(v) for v in robot.data.oMf[target.frame_id].translation]
        return IkResponse.model_construct(
            id=request.id,
            robot=request.robot_name,
            status=answer.status.value,
            reason=answer.reason,
            found=answer.found,
            configuration=None if q is None else [float(v) for v in q],
            tool_position=position,
            position_error=_finite(answer.position_error),
            orientation_error=_finite(answer.orientation_error),
            joint_error=_finite(answer.joint_error),
            min_clearance=_finite(answer.min_clearance),
            margin=float(margin),
            self_collision=bool(self_collision),
            attempts=[
                IkAttemptReply.model_construct(
                    status=a.status,
                    steps=int(a.steps),
                    position_error=_finite(a.position_error),
                    orientation_error=_finite(a.orientation_error),
                    note=a.note,
                )
                for a in answer.attempts
            ],
            planning_time_s=float(elapsed),
            worker=self.worker_id,
            world_version=self.world_stamp(request.world, world),
        )

    def world_stamp(self, spec: str | WorldSpec, world: planners.World) -> WorldVersion | None:
        """Which shared world version ``world`` is, for a reply (``None``: not a shared one).

        Args:
            spec: The request's world.
            world: The world it was planned in (built by :meth:`world_entry`).
        """
        kept = self._shared_built.get(spec) if isinstance(spec, str) else None
        return kept[0].stamp if kept is not None and kept[1] is world else None

    def sweep(self, payload: bytes, cancel: planners.CancelFlag | None = None) -> SweepResponse:
        """Validate and plan one sweep request, every cell of its grid.

        Args:
            payload: The request's JSON.
            cancel: Set (from another thread) to end the cells still planning ``cancelled``.

        Returns:
            One row per cell, whatever its status.

        Raises:
            SweepTooLargeError: The sweep has more plans than :data:`MAX_SWEEP_CELLS`.
            Exception: Any other failure; :func:`service.errors.error_detail` gives its code.
        """
        request = parse_message(payload, SweepRequest)
        robot = self.robot_of(request)
        world = self.world(request.world)
        grid = request.grid()
        starts, goals = sweep_pairs(robot, world, request.starts, request.goals)
        sizes = {
            "planner": len(grid.planners),
            "shape": len(grid.shapes),
            "repulsive_weight": len(grid.repulsive_weights),
            "epsilon": len(grid.epsilons),
            "starts": len(starts),
            "goals": len(goals),
        }
        cells = grid.n_parameter_cells * len(starts) * len(goals)
        if cells > MAX_SWEEP_CELLS:
            raise SweepTooLargeError(cells, sizes)
        began = time.perf_counter()
        result = sweep(robot, world, grid, starts, goals, cancel)
        elapsed = time.perf_counter() - began
        return SweepResponse.from_result(result, request, self.worker_id, elapsed)

    def close(self) -> None:
        """Stop the meshcat server and the pages of :attr:`view`, if they were started."""
        self.view.close()
