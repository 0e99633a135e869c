"""The compiled checks built for sampling, and the RRT-Connect engines over them, timed.

Two tables (``python benchmarks/sampling.py``, or ``make bench-mbm``, which prints them after
the MotionBenchMaker tables):

- **checks**: the median time of one state check and of one certified motion check of the
  Panda (fingers open, fixed at 0.04 m) among 20 boxes (4–20 cm, placed at random with a fixed
  seed 0.35–0.85 m from its base), each check timed on its own in compiled code
  (:meth:`rrt.collision.CollisionChecker.time_states` and ``time_motions``): uniform states of
  the joint-limit box, and motions of 0.5 rad (the compiled search's step) in random
  directions between valid states;
- **engines**: the same MotionBenchMaker problems searched by OMPL's RRT-Connect (the ``ompl``
  wheel's Python bindings, every state and motion asking the same compiled checks through
  Python) and by the compiled RRT-Connect (``include/armplan/connect.hpp``, no Python per state
  or motion), both with a step of 0.5 rad, without shortcuts: wall time of the search alone,
  and what it checked.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Final

import numpy as np
from numpy.typing import NDArray
from rich.console import Console
from rich.table import Table

sys.path.insert(0, str(Path(__file__).resolve().parent))
sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

import robots
from armplan.goals import Goal
from armplan.rrt.collision import CollisionChecker
from armplan.rrt.search import SearchStatus, connect, connect_compiled
from planners import Problem, World

FloatArray = NDArray[np.float64]

OPEN: Final = {"panda_finger_joint1": 0.04, "panda_finger_joint2": 0.04}
"""The fingers' values [m]: open, as MotionBenchMaker's grasps need them."""
BOXES: Final = 20
"""Obstacles of the checks' scene."""
SEED: Final = 7
"""Seed of the checks' scene, states and motions."""
STEP: Final = 0.5
"""Length of the timed motions and the engines' step [rad]."""


def clutter(count: int = BOXES, seed: int = SEED) -> World:
    """``count`` boxes of 4–20 cm, at random 0.35–0.85 m from the base, up to 1 m high."""
    rng = np.random.default_rng(seed)
    obstacles = []
    for _ in range(count):
        radius, angle, height = rng.uniform(0.35, 0.85), rng.uniform(-np.pi, np.pi), rng.random()
        quaternion = rng.normal(size=4)
        quaternion /= np.linalg.norm(quaternion)
        obstacles.append(
            {
                "type": "box",
                "size": rng.uniform(0.04, 0.2, 3).tolist(),
                "position": [radius * np.cos(angle), radius * np.sin(angle), height],
                "orientation": quaternion.tolist(),
                "influence": 0.05,
            }
        )
    return World.from_dict({"spheres": [], "obstacles": obstacles})


@dataclass(frozen=True)
class CheckRow:
    """One kind of check, timed.

    Attributes:
        what: What was checked.
        count: Checks timed.
        share: Share answered valid (states) or certified clear (motions).
        median_us: Median time of one check [µs].
        p95_us: 95th percentile [µs].
    """

    what: str
    count: int
    share: float
    median_us: float
    p95_us: float


def _row(what: str, seconds: FloatArray, answers: NDArray[np.bool_]) -> CheckRow:
    micro = seconds * 1e6
    return CheckRow(
        what,
        len(micro),
        float(answers.mean()),
        float(np.median(micro)),
        float(np.percentile(micro, 95)),
    )


def check_rows(
    collision_model: str, states: int = 20000, motions: int = 3000, seed: int = SEED
) -> list[CheckRow]:
    """The state and motion check rows of the Panda of ``collision_model`` among the boxes."""
    robot = robots.load("panda", collision_model=collision_model, fixed_joints=OPEN)
    lower, upper = robot.lower_limits, robot.upper_limits
    middle = (lower + upper) / 2
    problem = Problem.create(robot, clutter(), middle, Goal.configuration_goal(robot, middle))
    checker = CollisionChecker(problem)
    rng = np.random.default_rng(seed)
    qs = lower + rng.random((states, robot.nq)) * (upper - lower)
    seconds, valid = checker.time_states(qs)
    rows = [_row(f"state check ({collision_model})", seconds, valid)]
    good = qs[valid]
    direction = rng.normal(size=good.shape)
    direction /= np.linalg.norm(direction, axis=1)[:, None]
    ends = np.clip(good + STEP * direction, lower, upper)
    keep = np.array([checker.valid(q) for q in ends])
    starts, ends = good[keep][:motions], ends[keep][:motions]
    seconds, clear = checker.time_motions(starts, ends)
    rows.append(_row(f"motion check of {STEP:g} rad ({collision_model})", seconds, clear))
    return rows


@dataclass(frozen=True)
class EngineRun:
    """One search of one problem by one engine.

    Attributes:
        engine: ``ompl`` or ``compiled``.
        connected: Whether it found a path within its budget.
        seconds: Wall time of the search [s].
        states: State checks.
        motions: Motion checks.
    """

    engine: str
    connected: bool
    seconds: float
    states: int
    motions: int


def engine_runs(problem: Problem, seed: int, time_limit: float) -> list[EngineRun]:
    """``problem`` searched by both engines (same checks, step, seed and budget)."""
    checker = CollisionChecker(problem)
    start = np.asarray(problem.start, dtype=float)
    goal = np.asarray(problem.goal_spec.configuration, dtype=float)
    robot = problem.robot
    began = time.perf_counter()
    ompl = connect(
        robot.lower_limits, robot.upper_limits, start, [goal], checker.valid,
        lambda a, b: checker.motion(a, b).clear, seed=seed + 1, time_limit=time_limit,
        step=STEP, shorten=False,
    )  # fmt: skip
    ompl_s = time.perf_counter() - began
    compiled = connect_compiled(
        checker, start, [goal], seed=seed + 1, time_limit=time_limit, step=STEP, shorten=False
    )
    return [
        EngineRun("ompl", ompl.status is SearchStatus.CONNECTED, ompl_s,
                  ompl.states_checked, ompl.motions_checked),
        EngineRun("compiled", compiled.status is SearchStatus.CONNECTED, compiled.seconds,
                  compiled.states_checked, compiled.motions_checked),
    ]  # fmt: skip


def checks_table(rows: Sequence[CheckRow]) -> Table:
    """The checks' rows."""
    table = Table(title=f"Compiled checks, Panda among {BOXES} boxes (each check timed alone)")
    for column in ("check", "count", "valid / clear", "median [µs]", "p95 [µs]"):
        table.add_column(column, justify="left" if column == "check" else "right")
    for r in rows:
        table.add_row(
            r.what, str(r.count), f"{r.share:.2f}", f"{r.median_us:.2f}", f"{r.p95_us:.1f}"
        )
    return table


def engines_table(runs: Sequence[EngineRun]) -> Table:
    """Per engine: problems connected, search times and checks per millisecond."""
    table = Table(title=f"RRT-Connect engines on the same checks (step {STEP:g} rad, no shortcuts)")
    for column in ("engine", "connected", "median [ms]", "mean [ms]", "p95 [ms]", "checks / ms"):
        table.add_column(column, justify="left" if column == "engine" else "right")
    for engine in ("ompl", "compiled"):
        mine = [r for r in runs if r.engine == engine]
        ms = [r.seconds * 1e3 for r in mine]
        checks = sum(r.states + r.motions for r in mine) / max(sum(ms), 1e-12)
        table.add_row(
            engine,
            f"{sum(r.connected for r in mine)}/{len(mine)}",
            f"{statistics.median(ms):.2f}",
            f"{statistics.fmean(ms):.2f}",
            f"{float(np.percentile(ms, 95)):.1f}",
            f"{checks:.1f}",
        )
    return table


def main(argv: Sequence[str] | None = None) -> None:
    """Print the checks' table and the engines' table."""
    import mbm

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--collision-model", choices=mbm.COLLISION_MODELS, default="meshes")
    parser.add_argument("--per-scene", type=int, default=10, help="problems a scene (engines)")
    parser.add_argument("--time-limit", type=float, default=10.0, help="search budget [s]")
    args = parser.parse_args(argv)
    console = Console(width=mbm.WIDTH)
    console.print(checks_table(check_rows(args.collision_model)))
    robot = robots.load("panda", collision_model=args.collision_model, fixed_joints=OPEN)
    runs: list[EngineRun] = []
    for problem in mbm.read_problems(per_scene=args.per_scene):
        planned = mbm.armplan_problem(problem, robot, args.collision_model)
        if planned is not None:
            runs += engine_runs(planned, 0, args.time_limit)
    console.print(engines_table(runs))


if __name__ == "__main__":
    main()
