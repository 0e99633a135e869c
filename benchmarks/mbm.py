"""MotionBenchMaker's Panda problems planned by armplan, every path checked independently.

Run ``python benchmarks/mbm.py`` in the project's environment (``make bench-mbm``; options
``--scenes``, ``--per-scene N``, ``--planner rrtconnect|default``, ``--collision-model
meshes|capsules``, ``--time-limit``, ``--json out.json``). The 400 problems of
``benchmarks/mbm/problems.tar.bz2`` (four scenes, see ``benchmarks/mbm/NOTICE.md``) are read
from the archive as they are; each is converted by :mod:`moveit` (the fingers fixed at the
request's opening, clipped into their limits). A problem is valid under the model when its
start and goal are clear (margin 0) and inside the joint limits by :mod:`clearance`, which
builds its own Pinocchio and coal models from example-robot-data's URDF of the collision
model. Each valid problem is planned in-process by ``service.planning.PlanExecutor``, untimed
(``trajectory`` false) with margin 0, by two requests: ``rrtconnect``, and the default
(``clfcbf`` with its RRT-Connect fallback). A plan is solved when it converged, starts at the
start, ends at the goal (within the request's joint tolerance) and :mod:`clearance` finds
every pair clear at every 0.005 rad of the path.
"""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
import json
import math
import re
import statistics
import sys
import tarfile
import time
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Final

import numpy as np
from numpy.typing import ArrayLike
from rich.console import Console
from rich.markup import escape
from rich.progress import track
from rich.table import Table

sys.path.insert(0, str(Path(__file__).resolve().parent))
sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

import clearance
import records

import robots
from armplan import moveit
from armplan.goals import Goal
from planners import Problem, World
from service.errors import error_detail
from service.planning import PlanExecutor
from service.protocol import PlanResponse, WorldSpec

ARCHIVE: Final = Path(__file__).resolve().parent / "mbm" / "problems.tar.bz2"
"""The shipped problems (``problems/<scene>_panda/{scene,request}NNNN.yaml``)."""
SCENES: Final = ("table_pick", "box", "bookshelf_small", "cage")
"""The scenes of the archive, in table order."""
REQUESTS: Final[Mapping[str, Mapping[str, Any]]] = {
    "rrtconnect": {"planner": "rrtconnect"},
    "default": {"planner": "clfcbf"},
}
"""The requests planned per problem, by label: their keys beside the converted problem's."""
COLLISION_MODELS: Final = ("meshes", "capsules")
"""armplan's Panda collision models (:data:`clearance.PANDA_URDFS`)."""
JOINT_TOLERANCE: Final = 1e-3
"""A path ending this close to the goal in every joint reaches it [rad] (the request's
default ``joint_tolerance``)."""
START_TOLERANCE: Final = 1e-9
"""A path starting this close to the start in every joint starts there [rad]."""
ROBOT: Final = "panda"
"""The robot of every problem."""
WIDTH: Final = 160
"""Width of the tables when the output is not a terminal [characters]."""
_MEMBER = re.compile(r"problems/(?P<scene>\w+)_panda/(?P<kind>scene|request)(?P<number>\d+)\.yaml")


@dataclass(frozen=True)
class MbmProblem:
    """One problem of the archive: a planning scene and its motion plan request.

    Attributes:
        scene: Scene name (e.g. ``table_pick``).
        number: Number of the problem in its scene (1 to 100).
        scene_yaml: The ``moveit_msgs/PlanningScene`` as YAML text.
        request_yaml: The ``moveit_msgs/MotionPlanRequest`` as YAML text.
    """

    scene: str
    number: int
    scene_yaml: str
    request_yaml: str


def read_problems(
    archive: Path = ARCHIVE, scenes: Sequence[str] = SCENES, per_scene: int | None = None
) -> tuple[MbmProblem, ...]:
    """The problems of ``scenes`` in the archive, read with :mod:`tarfile` (nothing extracted).

    Args:
        archive: The archive.
        scenes: Scenes to read, in the order returned.
        per_scene: The first this many problems of each scene (by number); all if ``None``.

    Raises:
        ValueError: A scene is not in the archive, or a scene file has no request.
    """
    texts: dict[tuple[str, int, str], str] = {}
    with tarfile.open(archive, "r:bz2") as tar:
        for member in tar.getmembers():
            match = _MEMBER.fullmatch(member.name)
            if match is None or match["scene"] not in scenes or not member.isfile():
                continue
            handle = tar.extractfile(member)
            if handle is None:
                continue
            key = (match["scene"], int(match["number"]), match["kind"])
            texts[key] = handle.read().decode("utf-8")
    out = []
    for scene in scenes:
        numbers = sorted(n for (s, n, kind) in texts if s == scene and kind == "scene")
        if not numbers:
            raise ValueError(f"scene {scene!r} is not in {archive}; choose among: {SCENES}")
        for number in numbers[:per_scene]:
            request = texts.get((scene, number, "request"))
            if request is None:
                raise ValueError(f"{archive}: {scene} problem {number} has no request")
            out.append(MbmProblem(scene, number, texts[(scene, number, "scene")], request))
    return tuple(out)


def robot_files(collision_model: str, fixed_joints: Mapping[str, float]) -> clearance.RobotFiles:
    """The independent check's Panda of ``collision_model``, fingers at ``fixed_joints``.

    Args:
        collision_model: ``meshes`` or ``capsules``.
        fixed_joints: Finger values [m]; an omitted finger at 0.
    """
    files = clearance.panda_files(collision_model)
    values = tuple(float(fixed_joints.get(j, 0.0)) for j in files.locked_joints)
    return dataclasses.replace(files, locked_values=values)


def checker(problem: moveit.LoadedProblem, collision_model: str) -> clearance.ClearanceChecker:
    """The independent check of a converted problem's world, robot and fingers."""
    files = robot_files(collision_model, problem.request.get("fixed_joints", {}))
    obstacles = clearance.world_obstacles(problem.world.world, problem.world.ids)
    return clearance.ClearanceChecker(files, obstacles=obstacles)


def armplan_problem(
    problem: MbmProblem, robot: robots.Robot, collision_model: str
) -> Problem | None:
    """The armplan problem of a MotionBenchMaker problem, or ``None`` if it is not valid.

    Args:
        problem: The problem.
        robot: The robot of ``collision_model`` with the request's fingers fixed (open).
        collision_model: Its collision model, and the validity check's.
    """
    loaded = moveit.load_problem(problem.scene_yaml, problem.request_yaml, robot)
    if not validity(checker(loaded, collision_model), loaded).valid:
        return None
    world = World.from_dict(loaded.request["world"])
    goal = Goal.configuration_goal(robot, loaded.request["goal"]["configuration"])
    return Problem.create(robot, world, loaded.request["start"], goal, margin=0.0)


def path_length(path: ArrayLike) -> float:
    """Sum of the joint-space norms of the segments of ``path`` (N, nq) [rad]."""
    points = np.atleast_2d(np.asarray(path, dtype=float))
    return float(np.linalg.norm(np.diff(points, axis=0), axis=1).sum())


@dataclass(frozen=True)
class Validity:
    """Whether a problem's start and goal are clear and inside the limits under a model.

    Attributes:
        valid: Both clear (margin 0) and inside the joint limits.
        start: The start's check.
        goal: The goal's check.
    """

    valid: bool
    start: clearance.PathCheck
    goal: clearance.PathCheck


def validity(check: clearance.ClearanceChecker, problem: moveit.LoadedProblem) -> Validity:
    """The independent check of ``problem``'s start and goal, each alone."""
    start = check.inspect([problem.plan.start])
    goal = check.inspect([problem.plan.goal])
    return Validity(start.clear and goal.clear, start, goal)


@dataclass(frozen=True)
class Outcome:
    """One request on one problem.

    Attributes:
        scene: Scene name.
        number: Problem number.
        request: Request label (a key of :data:`REQUESTS`).
        valid: Whether the problem is valid under the model (else nothing is planned).
        status: The reply's status, the error code of a failed request, or ``invalid``.
        planner_used: The planner whose path the reply is ("" without a reply).
        solved: Converged, from the start to the goal, and clear by :mod:`clearance`.
        time_s: Wall time of ``PlanExecutor.plan`` [s] (nan if not planned).
        planning_time_s: The reply's ``planning_time_s`` [s] (nan without a reply).
        world_s: Time to build the problem's world in the executor, before timing [s].
        length: Joint-space length of the reply's path [rad] (nan without a reply).
        raw_length: The reply's ``raw_path_length``, before shortcuts [rad] (nan if absent).
        min_distance: Smallest signed distance along the path by :mod:`clearance` [m] (nan if
            not checked: only converged paths are).
        worst_pair: The two bodies of that distance.
        first_failing: Index of the path point at or before the first failing sample.
        note: Why a request failed or is not solved.
    """

    scene: str
    number: int
    request: str
    valid: bool
    status: str
    planner_used: str = ""
    solved: bool = False
    time_s: float = math.nan
    planning_time_s: float = math.nan
    world_s: float = math.nan
    length: float = math.nan
    raw_length: float = math.nan
    min_distance: float = math.nan
    worst_pair: tuple[str, str] = ("", "")
    first_failing: int | None = None
    note: str = ""


def judge(
    reply: PlanResponse,
    problem: moveit.LoadedProblem,
    check: clearance.ClearanceChecker,
) -> dict[str, Any]:
    """The fields of an :class:`Outcome` that a reply's path gives, checked by :mod:`clearance`."""
    path = np.atleast_2d(np.array(reply.path, dtype=float))
    raw = getattr(reply, "raw_path_length", None)
    out: dict[str, Any] = {
        "status": str(reply.status.value),
        "planner_used": str(reply.planner_used or reply.planner),
        "planning_time_s": reply.planning_time_s,
        "length": path_length(path),
        "raw_length": math.nan if raw is None else float(raw),
    }
    if not reply.succeeded:
        return {**out, "note": reply.reason}
    starts = float(np.abs(path[0] - np.asarray(problem.plan.start)).max()) <= START_TOLERANCE
    ends = float(np.abs(path[-1] - np.asarray(problem.plan.goal)).max()) <= JOINT_TOLERANCE
    result = check.inspect(path)
    notes = [
        *([] if starts else ["the path does not start at the start"]),
        *([] if ends else ["the path does not end at the goal"]),
        *([] if result.clear else [f"independent check: {result.status.value}"]),
    ]
    return {
        **out,
        "solved": starts and ends and result.clear,
        "min_distance": result.min_distance,
        "worst_pair": result.worst_pair,
        "first_failing": result.first_failing,
        "note": "; ".join(notes),
    }


def plan_problem(
    executor: PlanExecutor,
    problem: MbmProblem,
    robot: robots.Robot,
    collision_model: str,
    labels: Sequence[str],
    time_limit: float | None,
    warm_up: bool = False,
) -> list[Outcome]:
    """Convert ``problem``, check its validity and, if valid, plan each request of ``labels``.

    The problem's world is built in the executor before the requests are timed (as for a world
    sent before), so every request's time is parsing, set-up, the start check and planning.

    Args:
        executor: Plans the requests.
        problem: The problem.
        robot: The robot the problem is converted for (its joints and lockable joints).
        collision_model: The requests' ``collision_model``, and the independent check's.
        labels: Keys of :data:`REQUESTS`.
        time_limit: The requests' ``time_limit`` [s]; the service's default if ``None``.
        warm_up: If the problem is valid, first plan its first request once, untimed (so that
            the robot of its collision model and fixed joints is loaded and warm).
    """
    loaded = moveit.load_problem(
        problem.scene_yaml,
        problem.request_yaml,
        robot,
        collision_model=collision_model,
        time_limit=time_limit,
    )
    check = checker(loaded, collision_model)
    valid = validity(check, loaded)
    if not valid.valid:
        why = f"start {valid.start.status.value}, goal {valid.goal.status.value}"
        return [
            Outcome(problem.scene, problem.number, label, False, "invalid", note=why)
            for label in labels
        ]
    began = time.perf_counter()
    executor.world(WorldSpec.model_validate(loaded.world.world))
    world_s = time.perf_counter() - began
    if warm_up:
        warm = {**loaded.request, **REQUESTS[labels[0]], "id": "warm-up"}
        with contextlib.suppress(Exception):  # the timed requests record what it raises
            executor.plan(json.dumps(warm).encode())
    out = []
    for label in labels:
        payload = json.dumps({**loaded.request, **REQUESTS[label]}).encode()
        began = time.perf_counter()
        try:
            reply = executor.plan(payload)
        except Exception as exc:  # recorded as the service would answer it
            elapsed = time.perf_counter() - began
            detail = error_detail(exc)
            fields: dict[str, Any] = {"status": str(detail.code.value), "note": detail.message}
        else:
            elapsed = time.perf_counter() - began
            fields = judge(reply, loaded, check)
        blank = Outcome(problem.scene, problem.number, label, True, "", world_s=world_s)
        out.append(dataclasses.replace(blank, time_s=elapsed, **fields))
    return out


@dataclass(frozen=True)
class Summary:
    """The outcomes of one request over a set of problems (a scene, or all).

    Attributes:
        scene: Scene name, or ``all``.
        request: Request label.
        problems: Number of problems.
        valid: Problems valid under the model.
        solved: Requests solved.
        median_ms: Median wall time of the planned requests [ms].
        mean_ms: Mean of those times [ms].
        p95_ms: Their 95th percentile [ms].
        max_ms: Their maximum [ms].
        raw_length: Median path length before shortcuts of the solved requests [rad] (nan
            when the replies do not give it).
        length: Median path length of the solved requests' replies [rad].
    """

    scene: str
    request: str
    problems: int
    valid: int
    solved: int
    median_ms: float
    mean_ms: float
    p95_ms: float
    max_ms: float
    raw_length: float
    length: float


def summarize(scene: str, request: str, outcomes: Sequence[Outcome]) -> Summary:
    """The :class:`Summary` of ``outcomes`` (one request's, over the problems of ``scene``)."""
    times = [o.time_s * 1e3 for o in outcomes if not math.isnan(o.time_s)]
    solved = [o for o in outcomes if o.solved]
    raw = [o.raw_length for o in solved if not math.isnan(o.raw_length)]

    def median(values: Sequence[float]) -> float:
        return float(statistics.median(values)) if values else math.nan

    return Summary(
        scene=scene,
        request=request,
        problems=len(outcomes),
        valid=sum(o.valid for o in outcomes),
        solved=len(solved),
        median_ms=median(times),
        mean_ms=float(statistics.fmean(times)) if times else math.nan,
        p95_ms=float(np.percentile(times, 95)) if times else math.nan,
        max_ms=max(times) if times else math.nan,
        raw_length=median(raw),
        length=median([o.length for o in solved]),
    )


def summaries(outcomes: Sequence[Outcome]) -> list[Summary]:
    """One summary per scene and request, in order, then one per request over all scenes."""
    scenes = list(dict.fromkeys(o.scene for o in outcomes))
    labels = list(dict.fromkeys(o.request for o in outcomes))
    out = [
        summarize(scene, label, [o for o in outcomes if o.scene == scene and o.request == label])
        for scene in scenes
        for label in labels
    ]
    out += [
        summarize("all", label, [o for o in outcomes if o.request == label]) for label in labels
    ]
    return out


def _number(value: float, digits: int = 2) -> str:
    return "–" if math.isnan(value) else f"{value:.{digits}f}"


def results_table(rows: Sequence[Summary], collision_model: str) -> Table:
    """The rich table of :func:`summaries`."""
    table = Table(title=f"MotionBenchMaker, Panda ({collision_model} collision model)")
    for name in ("scene", "request"):
        table.add_column(name)
    heads = (
        "problems", f"valid ({collision_model})", "solved", "median [ms]", "mean [ms]",
        "p95 [ms]", "max [ms]", "length before [rad]", "length after [rad]",
    )  # fmt: skip
    for name in heads:
        table.add_column(escape(name), justify="right")
    for i, row in enumerate(rows):
        table.add_row(
            row.scene,
            row.request,
            str(row.problems),
            str(row.valid),
            str(row.solved),
            _number(row.median_ms, 1),
            _number(row.mean_ms, 1),
            _number(row.p95_ms, 1),
            _number(row.max_ms, 1),
            _number(row.raw_length),
            _number(row.length),
            end_section=i + 1 < len(rows) and rows[i + 1].scene != row.scene,
        )
    return table


def validity_table(problems: Sequence[MbmProblem], robot: robots.Robot) -> Table:
    """Per scene, how many problems are valid under each collision model (nothing planned)."""
    table = Table(title="Problems valid under each collision model (start and goal clear)")
    table.add_column("scene")
    table.add_column("problems", justify="right")
    for model in COLLISION_MODELS:
        table.add_column(f"valid ({model})", justify="right")
    counts: dict[str, list[int]] = {}
    for problem in problems:
        loaded = moveit.load_problem(problem.scene_yaml, problem.request_yaml, robot)
        row = counts.setdefault(problem.scene, [0] * (1 + len(COLLISION_MODELS)))
        row[0] += 1
        for i, model in enumerate(COLLISION_MODELS):
            row[1 + i] += validity(checker(loaded, model), loaded).valid
    total = [sum(column) for column in zip(*counts.values(), strict=True)]
    for scene, row in [*counts.items(), ("all", total)]:
        table.add_row(scene, *(str(v) for v in row))
    return table


def to_json(outcomes: Sequence[Outcome], **extra: Any) -> dict[str, Any]:
    """Outcomes and their summaries as JSON-ready data (nan as null)."""
    return records.results(outcomes, summaries(outcomes), **extra)


def run(
    problems: Iterable[MbmProblem],
    collision_model: str,
    labels: Sequence[str],
    time_limit: float | None,
    executor: PlanExecutor | None = None,
) -> list[Outcome]:
    """Every problem's outcomes, in order (a new, warmed-up executor if none is given).

    The first valid problem's first request is planned once, untimed, before its timed ones.
    """
    if executor is None:
        executor = PlanExecutor("bench")
        executor.warm_up()
    robot = executor.robot(ROBOT)
    out: list[Outcome] = []
    for problem in problems:
        warm = not any(o.valid for o in out)
        out += plan_problem(executor, problem, robot, collision_model, labels, time_limit, warm)
    return out


def main(argv: Sequence[str] | None = None) -> None:
    """Plan the problems and print the tables."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenes", nargs="+", choices=SCENES, default=list(SCENES))
    parser.add_argument("--per-scene", type=int, default=None, help="first N problems a scene")
    parser.add_argument(
        "--planner", choices=tuple(REQUESTS), default=None, help="one request (default: both)"
    )
    parser.add_argument("--collision-model", choices=COLLISION_MODELS, default="meshes")
    parser.add_argument(
        "--time-limit",
        type=float,
        default=None,
        help="time_limit of each request [s] (default: the service's)",
    )
    parser.add_argument("--json", type=Path, default=None, help="also write the rows here")
    args = parser.parse_args(argv)
    console = Console()
    if not console.is_terminal:
        console = Console(width=WIDTH)
    problems = read_problems(ARCHIVE, args.scenes, args.per_scene)
    labels = [args.planner] if args.planner else list(REQUESTS)
    executor = PlanExecutor("bench")
    executor.warm_up()
    console.print(validity_table(problems, executor.robot(ROBOT)))
    began = time.perf_counter()
    shown = track(problems, "planning", total=len(problems), console=console, transient=True)
    outcomes = run(shown, args.collision_model, labels, args.time_limit, executor)
    console.print(results_table(summaries(outcomes), args.collision_model))
    worlds = [o.world_s * 1e3 for o in outcomes if not math.isnan(o.world_s)]
    if worlds:
        console.print(
            f"worlds built before timing: median {statistics.median(worlds):.1f} ms; "
            f"benchmark wall time {time.perf_counter() - began:.0f} s"
        )
    for o in outcomes:
        if o.valid and not o.solved:
            console.print(f"{o.scene}/{o.number:04d} {o.request}: {o.status} {o.note}")
    if args.json is not None:
        extra = {"collision_model": args.collision_model, "time_limit": args.time_limit}
        args.json.write_text(json.dumps(to_json(outcomes, **extra), indent=1) + "\n")


if __name__ == "__main__":
    main()
