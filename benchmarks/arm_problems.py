"""Three Panda problems, P1 to P3, planned by armplan and compared with pink and pyroboplan.

Run ``python benchmarks/arm_problems.py`` in the project's environment (``--runs``, ``--peers``
for the peers' results, written by ``benchmarks/peers/run_peers.py``). Every path, armplan's
and the peers', is judged by :mod:`clearance`: within 1 cm of the goal, collision-free and
inside the joint limits counts as a success.

The module top (problems, outcomes, summaries) imports numpy and :mod:`clearance` only, so the
peers' runner imports it from its own environment; the project is imported inside
:func:`run_armplan` and :func:`main` only.
"""

from __future__ import annotations

import argparse
import json
import math
import statistics
import sys
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from functools import cache
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

sys.path.insert(0, str(Path(__file__).resolve().parent))

import clearance
import records

TOOL_FRAME = "panda_hand_tcp"
"""Frame whose origin is the tool point."""
GOAL_TOLERANCE = 0.01
"""A final tool position this close to the goal counts as reached [m]."""
START = (0.0, -0.6, 0.0, -2.2, 0.0, 1.6, 0.8)
"""Start configuration of every problem [rad]."""
BALL = clearance.Sphere((0.5, 0.12, 0.5), 0.08)
"""The sphere of P1 and P3."""
P2_GOAL = (0.45, 0.40, 0.35)
"""Goal of P2 [m]."""
P2_RADIUS = 0.10
"""Radius of P2's sphere, centred on the straight start–goal tool segment [m]."""
PEERS_RESULTS = Path(__file__).resolve().parent / "peers" / "results.json"
"""Where ``benchmarks/peers/run_peers.py`` writes its results by default."""


@dataclass(frozen=True)
class ArmProblem:
    """A Panda problem: reach a tool position among sphere obstacles.

    Attributes:
        name: Short name (P1, P2, P3).
        start: Start configuration [rad].
        goal: Tool goal position [m].
        spheres: Sphere obstacles.
    """

    name: str
    start: tuple[float, ...]
    goal: tuple[float, float, float]
    spheres: tuple[clearance.Sphere, ...]


@dataclass(frozen=True)
class Outcome:
    """One run of one planner on one problem, judged by :mod:`clearance`.

    Attributes:
        planner: armplan, pink or pyroboplan.
        problem: Problem name.
        seed: Seed of the run.
        success: Within :data:`GOAL_TOLERANCE`, collision-free and inside the limits.
        final_error: Last tool position to the goal [m] (nan without a path).
        obstacle_clearance: Worst obstacle clearance [m] (nan without a path).
        self_clearance: Worst self clearance [m] (nan without a path).
        self_pair: Collision bodies of the worst self clearance.
        within_limits: Whether the path stays inside the joint limits.
        path_length: Sum of the joint steps' Euclidean norms [rad].
        time_s: Wall time of the plan [s].
        points: Points of the path.
        note: The planner's own word on how it ended.
    """

    planner: str
    problem: str
    seed: int
    success: bool
    final_error: float
    obstacle_clearance: float
    self_clearance: float
    self_pair: tuple[str, str]
    within_limits: bool
    path_length: float
    time_s: float
    points: int
    note: str = ""


@dataclass(frozen=True)
class Summary:
    """Runs of one planner on one problem.

    Attributes:
        planner: Planner name.
        problem: Problem name.
        runs: Number of runs.
        successes: Runs that succeeded.
        final_error: Median final tool error [m].
        obstacle_clearance: Worst obstacle clearance over the runs [m].
        self_clearance: Worst self clearance over the runs [m].
        path_length: Median joint path length [rad].
        time_s: Median wall time [s].
        notes: Distinct notes of the runs.
    """

    planner: str
    problem: str
    runs: int
    successes: int
    final_error: float
    obstacle_clearance: float
    self_clearance: float
    path_length: float
    time_s: float
    notes: tuple[str, ...] = field(default=())


COLLISION_MODEL = "capsules"
"""The collision model of every planner here: example-robot-data's capsules and spheres
(``panda_collision.urdf``), the one the peers load."""


@cache
def robot_files() -> clearance.RobotFiles:
    """example-robot-data's Panda of :data:`COLLISION_MODEL`, fingers locked at 0."""
    return clearance.panda_files(COLLISION_MODEL)


@cache
def checker(problem: ArmProblem) -> clearance.ClearanceChecker:
    """A clearance checker of ``problem``'s spheres."""
    return clearance.ClearanceChecker(robot_files(), problem.spheres)


def tool_position(q: ArrayLike) -> np.ndarray:
    """Position of :data:`TOOL_FRAME` at ``q`` [m]."""
    check = checker(ArmProblem("", START, (0.0, 0.0, 0.0), ()))
    return check.frame_position(np.asarray(q, dtype=float), TOOL_FRAME)


@cache
def problems() -> tuple[ArmProblem, ...]:
    """P1, P2 and P3."""
    start_tool = tool_position(START)
    x, y, z = (float(v) for v in (start_tool + np.asarray(P2_GOAL)) / 2)
    return (
        ArmProblem("P1", START, (0.45, 0.25, 0.35), (BALL,)),
        ArmProblem("P2", START, P2_GOAL, (clearance.Sphere((x, y, z), P2_RADIUS),)),
        ArmProblem("P3", START, (0.88, -0.15, 0.05), (BALL,)),
    )


WALL_GOAL = (0.62, 0.0, 0.3)
"""Goal of P4, behind the wall [m]."""
WALL_RADIUS = 0.05
"""Radius of each of P4's 16 spheres [m]."""
PEERS_RRT_RESULTS = Path(__file__).resolve().parent / "peers" / "results_rrt.json"
"""Where ``make bench-peers`` writes pyroboplan's runs on P1–P4 for ``--rrt``."""


@cache
def wall_problem() -> ArmProblem:
    """P4: the goal behind a wall of 4 × 4 spheres between it and the tool.

    The CLF-CBF planner stalls in front of the wall (a local minimum ~0.19 m from the goal);
    a sampling-based planner goes around it.
    """
    wall = tuple(
        clearance.Sphere((0.5, y, z), WALL_RADIUS)
        for y in (-0.15, -0.05, 0.05, 0.15)
        for z in (0.15, 0.25, 0.35, 0.45)
    )
    return ArmProblem("P4", START, WALL_GOAL, wall)


def path_length(path: ArrayLike) -> float:
    """Sum of the Euclidean norms of the steps of ``path`` (N, nq) [rad]."""
    points = np.atleast_2d(np.asarray(path, dtype=float))
    return float(np.linalg.norm(np.diff(points, axis=0), axis=1).sum())


def judge(
    planner: str,
    problem: ArmProblem,
    seed: int,
    path: ArrayLike | None,
    time_s: float,
    note: str = "",
) -> Outcome:
    """The outcome of ``path`` (N, nq) [rad] on ``problem``, checked by :mod:`clearance`."""
    points = None if path is None else np.atleast_2d(np.asarray(path, dtype=float))
    if points is None or points.size == 0:
        nan = float("nan")
        return Outcome(
            planner, problem.name, seed, False, nan, nan, nan, ("", ""), False, nan, time_s, 0,
            note or "no path",
        )  # fmt: skip
    check = checker(problem)
    error = float(np.linalg.norm(tool_position(points[-1]) - np.asarray(problem.goal)))
    c = check.check(points)
    success = error <= GOAL_TOLERANCE and c.collision_free() and c.within_limits
    return Outcome(
        planner, problem.name, seed, bool(success), error, c.obstacle, c.self_clearance,
        c.self_pair, c.within_limits, path_length(points), time_s, len(points), note,
    )  # fmt: skip


def summarize(outcomes: Sequence[Outcome]) -> list[Summary]:
    """One :class:`Summary` per (planner, problem), in order of first appearance."""
    groups: dict[tuple[str, str], list[Outcome]] = {}
    for o in outcomes:
        groups.setdefault((o.planner, o.problem), []).append(o)
    out = []
    for (planner, name), runs in groups.items():
        with_path = [r for r in runs if r.points > 0]

        def median(values: list[float]) -> float:
            return float(statistics.median(values)) if values else float("nan")

        def worst(values: list[float]) -> float:
            return float(min(values)) if values else float("nan")

        out.append(
            Summary(
                planner,
                name,
                len(runs),
                sum(r.success for r in runs),
                median([r.final_error for r in with_path]),
                worst([r.obstacle_clearance for r in with_path]),
                worst([r.self_clearance for r in with_path]),
                median([r.path_length for r in with_path]),
                median([r.time_s for r in runs]),
                tuple(dict.fromkeys(r.note for r in runs if r.note)),
            )
        )
    return out


def to_json(outcomes: Sequence[Outcome], **extra: Any) -> dict[str, Any]:
    """Outcomes and their summaries as JSON-ready data (non-finite numbers as null)."""
    return records.results(outcomes, summarize(outcomes), **extra)


def summaries_from_json(data: dict[str, Any]) -> list[Summary]:
    """The summaries of a results file written by :func:`to_json`."""
    out = []
    for row in data.get("summary", []):

        def number(key: str, row: dict[str, Any] = row) -> float:
            value = row.get(key)
            return float("nan") if value is None else float(value)

        out.append(
            Summary(
                str(row["planner"]),
                str(row["problem"]),
                int(row["runs"]),
                int(row["successes"]),
                number("final_error"),
                number("obstacle_clearance"),
                number("self_clearance"),
                number("path_length"),
                number("time_s"),
                tuple(row.get("notes") or ()),
            )
        )
    return out


def _fmt(value: float, scale: float = 1.0, digits: int = 3) -> str:
    return "—" if not np.isfinite(value) else f"{value * scale:.{digits}f}"


def _clear(value: float) -> str:
    if not np.isfinite(value):
        return "—"
    return f"{value:+.4f}" if abs(value) >= 1e-3 or value == 0 else f"{value:+.1e}"


def table(summaries: Sequence[Summary], reference: str = "armplan") -> str:
    """A text table: one row per planner and problem, with each time's ratio to armplan."""
    times = {s.problem: s.time_s for s in summaries if s.planner == reference}
    head = (
        f"{'problem':7s} {'planner':11s} {'ok':>5s} {'error [mm]':>10s} {'obstacle [m]':>12s} "
        f"{'self [m]':>9s} {'path [rad]':>10s} {'time [ms]':>10s} {'× armplan':>9s}"
    )
    lines = [head, "-" * len(head)]
    order = {p.name: i for i, p in enumerate(problems())}
    rank = {"armplan": 0, "pink": 1, "pyroboplan": 2}
    for s in sorted(summaries, key=lambda s: (order.get(s.problem, 9), rank.get(s.planner, 9))):
        ref = times.get(s.problem, float("nan"))
        ratio = s.time_s / ref if s.planner != reference and ref > 0 else float("nan")
        lines.append(
            f"{s.problem:7s} {s.planner:11s} {f'{s.successes}/{s.runs}':>5s} "
            f"{_fmt(s.final_error, 1e3, 1):>10s} {_clear(s.obstacle_clearance):>12s} "
            f"{_clear(s.self_clearance):>9s} {_fmt(s.path_length, 1, 2):>10s} "
            f"{_fmt(s.time_s, 1e3, 1):>10s} {_fmt(ratio, 1, 1):>9s}"
        )
    return "\n".join(lines)


def request(problem: ArmProblem, influence: float = 0.1, **options: Any) -> dict[str, Any]:
    """The plan request of ``problem`` for the project's service.

    Args:
        problem: The problem.
        influence: Distance below which each sphere repels [m].
        options: Other request keys (``planner``, ``nb_steps``, ``margin``, ...), passed as
            they are; ``planner`` defaults to clfcbf and ``trajectory`` to false (the peers'
            plans are compared untimed).
    """
    world = {
        "spheres": [],
        "obstacles": [
            {
                "type": "sphere",
                "position": list(s.center),
                "radius": s.radius,
                "influence": influence,
            }
            for s in problem.spheres
        ],
    }
    return {
        "robot": "panda",
        "collision_model": COLLISION_MODEL,
        "planner": "clfcbf",
        "trajectory": False,
        "start": list(problem.start),
        "goal": list(problem.goal),
        "world": world,
        **options,
    }


_EXECUTOR: list[Any] = []


def run_armplan(problem: ArmProblem, run: int = 0, **request_options: Any) -> Outcome:
    """Plan ``problem`` with armplan in-process and judge the path with :mod:`clearance`.

    Args:
        problem: The problem.
        run: Number of the run, kept for the outcome (the local planners are deterministic;
            a ``seed`` request key varies RRT-Connect).
        request_options: Extra request keys passed through (``nb_steps``, ``planner``,
            ``margin``, ``self_collision``, ``influence`` of the spheres, ``seed``, ...).

    Returns:
        The outcome; its time is the wall time of the executor's plan call [s].
    """
    root = Path(__file__).resolve().parent.parent
    if str(root) not in sys.path:
        sys.path.insert(0, str(root))
    from service.planning import PlanExecutor

    if not _EXECUTOR:
        _EXECUTOR.append(PlanExecutor("arm-problems"))
    executor = _EXECUTOR[0]
    payload = json.dumps(request(problem, **request_options)).encode()
    began = time.perf_counter()
    reply = executor.plan(payload)
    elapsed = time.perf_counter() - began
    path = np.array(reply.path, dtype=float)
    note = f"{reply.status}" if not reply.succeeded else ""
    return judge("armplan", problem, run, path, elapsed, note)


def trajectory_rows(runs: int) -> str:
    """Time P1–P3's armplan plans into trajectories: cost against planning, duration vs length.

    Every row is the median of ``runs`` warm requests with ``"trajectory": true``: the plan's
    own time, the time to simplify and parameterize it (the reply's ``trajectory.timing_s``),
    their ratio, the trajectory's duration and joint-space length against the path's.
    """
    root = Path(__file__).resolve().parent.parent
    if str(root) not in sys.path:
        sys.path.insert(0, str(root))
    from service.planning import PlanExecutor

    executor = PlanExecutor("arm-trajectories")
    lines = [
        "problem  plan [ms]  timing [ms]  timing/plan  duration [s]  path [rad]  timed [rad]  "
        "waypoints"
    ]
    for problem in problems():
        payload = json.dumps(request(problem, trajectory=True)).encode()
        executor.plan(payload)  # warm-up
        replies = [executor.plan(payload) for _ in range(runs)]
        plan_ms = statistics.median(r.planning_time_s for r in replies) * 1e3
        traj = [r.trajectory for r in replies if r.trajectory is not None]
        timing_ms = statistics.median(t.timing_s for t in traj) * 1e3
        last = traj[-1]
        length = path_length(np.array(replies[-1].path, dtype=float))
        lines.append(
            f"{problem.name:8} {plan_ms:9.1f}  {timing_ms:11.1f}  {timing_ms / plan_ms:10.2f}×  "
            f"{last.duration:12.3f}  {length:10.2f}  {last.path_length:11.2f}  {last.waypoints:9d}"
        )
    return "\n".join(lines)


@dataclass(frozen=True)
class RrtRow:
    """One row of :func:`rrt_rows`.

    Attributes:
        problem: Problem name.
        label: Planner and options (``armplan rrtconnect``, ``pyroboplan RRT-Connect``, ...).
        summary: Its runs.
        ratio: Its median time over armplan RRT-Connect's on the same problem.
    """

    problem: str
    label: str
    summary: Summary
    ratio: float


RRT_TIME_LIMIT = 10.0
"""The ``time_limit`` of armplan's sampling-based requests here: pyroboplan's cap in
``peers/run_peers.py`` [s]."""


def rrt_summaries(
    runs: int, peers: Sequence[Path], time_limit: float = RRT_TIME_LIMIT
) -> list[RrtRow]:
    """RRT-Connect on P1–P4: armplan's ``rrtconnect`` beside pyroboplan's RRT-Connect.

    armplan: ``runs`` warm requests per problem (seeds 0 … runs − 1), the wall time of the
    executor's plan call (IK of the goal included, the trajectory left out), judged by
    :mod:`clearance`; on P4 also CLF-CBF alone and CLF-CBF with its fallback; every request
    with ``time_limit`` [s] (pyroboplan's time cap :data:`RRT_TIME_LIMIT` unless told).
    pyroboplan: its runs in ``peers`` (``run_peers.py``), its IK included.
    """
    found: dict[tuple[str, str], Summary] = {}
    for path in peers:
        if path.is_file():
            for summary in summaries_from_json(json.loads(path.read_text())):
                found[(summary.problem, summary.planner)] = summary
    rows = []
    for problem in (*problems(), wall_problem()):
        capped = {"time_limit": time_limit}
        kinds: list[tuple[str, dict[str, Any]]] = [
            ("armplan rrtconnect", {"planner": "rrtconnect", **capped})
        ]
        if problem.name == "P4":
            kinds += [
                ("armplan clfcbf", {"fallback": "none", **capped}),
                ("armplan clfcbf + fallback", {"fallback": "rrtconnect", **capped}),
            ]
        reference = math.nan
        for label, options in kinds:
            run_armplan(problem, 0, **options)  # warm-up
            outcomes = [run_armplan(problem, s, **options, seed=s) for s in range(runs)]
            summary = summarize(outcomes)[0]
            if math.isnan(reference):
                reference = summary.time_s
            rows.append(RrtRow(problem.name, label, summary, summary.time_s / reference))
        peer = found.get((problem.name, "pyroboplan"))
        if peer is not None:
            rows.append(
                RrtRow(problem.name, "pyroboplan RRT-Connect", peer, peer.time_s / reference)
            )
    return rows


def rrt_rows(runs: int, peers: Sequence[Path]) -> str:
    """The table of :func:`rrt_summaries`."""
    return rrt_table(rrt_summaries(runs, peers))


def rrt_table(rows: Sequence[RrtRow]) -> str:
    """The table of RRT rows, a line each."""
    lines = [
        "problem  planner                     ok   median [ms]   ratio   worst obstacle [m]  "
        "worst self [m]"
    ]
    for row in rows:
        s = row.summary
        lines.append(
            f"{row.problem:8} {row.label:27} {s.successes}/{s.runs}  {s.time_s * 1e3:11.1f}  "
            f"{row.ratio:6.1f}×  {s.obstacle_clearance:+18.4f}  {s.self_clearance:+14.4f}"
        )
    return "\n".join(lines)


def main(argv: Sequence[str] | None = None) -> None:
    """Run armplan on P1–P3 and print one table with the peers' results."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=5, help="runs per problem")
    parser.add_argument(
        "--peers",
        type=Path,
        default=None,
        help="peers' results (default: peers/results.json, with --rrt peers/results_rrt.json)",
    )
    parser.add_argument("--nb-steps", type=int, default=None, help="armplan's nb_steps")
    parser.add_argument("--out", type=Path, default=None, help="also write armplan's JSON here")
    parser.add_argument(
        "--trajectories", action="store_true", help="only time the plans into trajectories"
    )
    parser.add_argument(
        "--rrt", action="store_true", help="only RRT-Connect on P1–P4, beside pyroboplan's"
    )
    args = parser.parse_args(argv)
    if args.peers is None:
        args.peers = PEERS_RRT_RESULTS if args.rrt else PEERS_RESULTS
    if args.trajectories:
        print(trajectory_rows(args.runs))
        return
    if args.rrt:
        print(rrt_rows(args.runs, (args.peers,)))
        return
    options: dict[str, Any] = {} if args.nb_steps is None else {"nb_steps": args.nb_steps}
    outcomes = []
    for problem in problems():
        run_armplan(problem, **options)  # warm-up: first plan builds the world
        outcomes += [run_armplan(problem, seed, **options) for seed in range(args.runs)]
    summaries = summarize(outcomes)
    if args.out is not None:
        args.out.write_text(json.dumps(to_json(outcomes), indent=1) + "\n")
    if args.peers.is_file():
        peers = json.loads(args.peers.read_text())
        summaries += summaries_from_json(peers)
        versions = ", ".join(f"{k} {v}" for k, v in peers.get("versions", {}).items())
        print(f"peers: {args.peers} ({versions})")
    else:
        print(f"no peers' results at {args.peers}: run benchmarks/peers/run_peers.py")
    print(table(summaries))
    for s in summaries:
        if s.notes:
            print(f"{s.problem} {s.planner}: {'; '.join(s.notes)}")


if __name__ == "__main__":
    main()
