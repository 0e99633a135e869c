"""Every shipped MotionBenchMaker problem through MoveIt's messages: the key and the command.

Each problem's scene and request YAML go, as they are, through the ``moveit/plan`` key
(:meth:`clients.PlanClient.moveit_plan`) and through ``armplan plan --scene ... --request ...
--out ...`` (the command's own code, run in this process), to a real ``armplan serve`` on a
free loopback port. Each answer is checked:

- MoveIt's code: SUCCESS for a problem whose start and goal are valid (the independent check
  of :mod:`clearance`, every pair the scene's allowed-collision matrix does not allow);
  START_STATE_IN_COLLISION, GOAL_IN_COLLISION or INVALID_GOAL_CONSTRAINTS (a goal outside the
  joint limits) for the others;
- a SUCCESS's trajectory starts at the start state, ends at the goal within its tolerance,
  its ``time_from_start`` increases, and the independent check finds it clear at every
  0.005 rad between its points;
- the command's response file equals the key's answer, and the native request of the same
  problem (``plan`` key) gives the same trajectory.

Run ``python benchmarks/moveit_mbm.py`` (all 400; ``--per-scene N`` for the first N of each).
"""

from __future__ import annotations

import argparse
import contextlib
import io
import itertools
import json
import statistics
import sys
import tempfile
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Final

import numpy as np
import yaml
from rich.console import Console
from rich.progress import Progress
from rich.table import Table

sys.path.insert(0, str(Path(__file__).resolve().parent))
sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

import bench
import clearance
import mbm

import robots
from armplan import moveit
from armplan.cli.main import main as armplan
from clients import PlanClient
from service.moveit_protocol import MoveItPlanReply

JOINT_TOLERANCE: Final = 1e-3
"""armplan's default joint goal tolerance [rad] (MotionBenchMaker's goals give none)."""
START_TOLERANCE: Final = 1e-9
"""How far a trajectory's first point may be from the start state [rad]."""
SUCCESS: Final = int(moveit.MoveItErrorCode.SUCCESS)


@dataclass(frozen=True)
class Answer:
    """One problem's answers and what the checks found.

    Attributes:
        scene: The scene (e.g. ``cage``).
        number: The problem's number.
        code: MoveIt's code of the key's answer.
        expected: The code the independent check expects (SUCCESS for a valid problem).
        starts: Whether the trajectory starts at the start state.
        ends: Whether it ends at the goal within its tolerance.
        timed: Whether its ``time_from_start`` increases.
        clear: Whether the independent check finds it clear (``None`` without a trajectory).
        native_equal: Whether the native request's trajectory is the same.
        command_equal: Whether the command's response file is the key's answer (``None``
            when the command was not run).
        planning_time: The key's ``planning_time`` [s].
        reason: The native reason.
    """

    scene: str
    number: int
    code: int
    expected: int
    starts: bool
    ends: bool
    timed: bool
    clear: bool | None
    native_equal: bool
    command_equal: bool | None
    planning_time: float
    reason: str

    @property
    def ok(self) -> bool:
        """Whether every check passed."""
        if self.code != self.expected:
            return False
        if self.code != SUCCESS:
            return self.native_equal and self.command_equal is not False
        return bool(
            self.starts and self.ends and self.timed and self.clear and self.native_equal
            and self.command_equal is not False
        )  # fmt: skip


def allowed_checker(problem: moveit.MoveItProblem) -> clearance.ClearanceChecker:
    """The independent check of a converted problem, without the pairs its matrix allows."""
    files = mbm.robot_files("meshes", problem.request.get("fixed_joints", {}))
    obstacles = clearance.world_obstacles(problem.world.world, problem.world.ids)
    check = clearance.ClearanceChecker(files, obstacles=obstacles)
    allowed = {frozenset(p) for p in problem.allowed_collisions}
    if allowed:
        links = {
            index: str(check.model.frames[obj.parentFrame].name)
            for index, obj in enumerate(check.geom.geometryObjects)
        }
        names = {index: links[index] if index < check.n_bodies else check.names[index]
                 for index in links}  # fmt: skip
        check.leave_out(lambda a, b: frozenset((names[a], names[b])) in allowed)
    return check


def expected_code(check: clearance.ClearanceChecker, problem: moveit.MoveItProblem) -> int:
    """The code a valid planner answers: SUCCESS, or why the start or the goal is invalid."""
    start = check.inspect([problem.plan.start])
    goal = check.inspect([problem.plan.goal])
    if not start.clear:
        return int(moveit.MoveItErrorCode.START_STATE_IN_COLLISION)
    if not goal.within_limits:
        return int(moveit.MoveItErrorCode.INVALID_GOAL_CONSTRAINTS)
    if not goal.clear:
        return int(moveit.MoveItErrorCode.GOAL_IN_COLLISION)
    return SUCCESS


def trajectory_points(response: Mapping[str, Any]) -> tuple[np.ndarray, list[float]]:
    """A MotionPlanResponse's positions (N, nq) and times [s]."""
    points = response["trajectory"]["joint_trajectory"]["points"]
    positions = np.array([p["positions"] for p in points], dtype=float)
    times = [p["time_from_start"]["sec"] + p["time_from_start"]["nanosec"] * 1e-9 for p in points]
    return positions, times


def judge(
    reply: MoveItPlanReply,
    problem: moveit.MoveItProblem,
    check: clearance.ClearanceChecker,
    native_positions: np.ndarray | None,
    command: Mapping[str, Any] | None,
    scene: str,
    number: int,
) -> Answer:
    """Check one answer (see the module's description)."""
    response = reply.motion_plan_response.model_dump(mode="json")
    positions, times = trajectory_points(response)
    code = response["error_code"]["val"]
    starts = ends = timed = False
    clear = None
    if len(positions):
        starts = float(np.abs(positions[0] - problem.plan.start).max()) <= START_TOLERANCE
        ends = float(np.abs(positions[-1] - problem.plan.goal).max()) <= JOINT_TOLERANCE
        timed = all(b > a for a, b in itertools.pairwise(times)) and times[0] == 0.0
        clear = check.inspect(positions).clear
    native_equal = (
        (native_positions is None and not len(positions))
        or (native_positions is not None and np.array_equal(native_positions, positions))
    )  # fmt: skip
    return Answer(
        scene, number, code, expected_code(check, problem), starts, ends, timed, clear,
        native_equal, None if command is None else command == response,
        response["planning_time"], reply.armplan.reason,
    )  # fmt: skip


def run_command(endpoint: str, scene_file: Path, request_file: Path, out: Path) -> dict[str, Any]:
    """``armplan plan --scene --request --out`` (this process); the response file's content.

    Raises:
        RuntimeError: The command failed.
    """
    printed = io.StringIO()
    with contextlib.redirect_stdout(printed):
        code = armplan(
            ["plan", "--connect", endpoint, "--scene", str(scene_file), "--request",
             str(request_file), "--out", str(out)]
        )  # fmt: skip
    if code != 0:
        raise RuntimeError(f"armplan plan exited {code}: {printed.getvalue()}")
    loaded: dict[str, Any] = yaml.safe_load(out.read_text())
    return loaded


def native_trajectory(
    client: PlanClient, problem: moveit.MoveItProblem, reply: MoveItPlanReply
) -> np.ndarray | None:
    """The trajectory of the native request the key planned (the one that answered)."""
    index = reply.armplan.goal_index
    if index is None:
        return None
    request = {**problem.requests[index], "seed": reply.armplan.seed}
    request.pop("time_limit", None)
    native = client.plan(request)
    if native.trajectory is None:
        return None
    return np.array([p.positions for p in native.trajectory.points], dtype=float)


def run(
    problems: Sequence[mbm.MbmProblem], endpoint: str, command: bool, console: Console
) -> list[Answer]:
    """Plan every problem through the key (and the command) and check each answer."""
    panda = robots.load("panda")
    answers = []
    with PlanClient(endpoint, timeout=60.0) as client, tempfile.TemporaryDirectory() as folder:
        client.workers(1, timeout=60.0)
        with Progress(console=console, transient=True) as bar:
            task = bar.add_task("MoveIt problems", total=len(problems))
            for item in problems:
                scene = moveit.parse_yaml(item.scene_yaml, "planning scene")
                request = moveit.parse_yaml(item.request_yaml, "motion plan request")
                problem = moveit.convert(scene, request, panda)
                reply = client.moveit_plan(scene, request)
                native = native_trajectory(client, problem, reply)
                written = None
                if command:
                    scene_file, request_file = (
                        Path(folder, "scene.yaml"),
                        Path(folder, "request.yaml"),
                    )
                    scene_file.write_text(item.scene_yaml)
                    request_file.write_text(item.request_yaml)
                    written = run_command(
                        endpoint, scene_file, request_file, Path(folder, "out.yaml")
                    )
                    written["planning_time"] = reply.motion_plan_response.planning_time
                check = allowed_checker(problem)
                answers.append(
                    judge(reply, problem, check, native, written, item.scene, item.number)
                )
                bar.advance(task)
    return answers


def table(answers: Sequence[Answer]) -> Table:
    """One row per scene and one for all."""
    out = Table(title="MotionBenchMaker through moveit/plan (mesh model, margin 0, timed)")
    for name in ("scene", "problems", "SUCCESS", "refused as expected", "clear",
                 "= native", "= command", "all checks", "median planning_time"):  # fmt: skip
        out.add_column(name, justify="right")
    scenes = sorted({a.scene for a in answers})
    for scene in [*scenes, "all"]:
        rows = [a for a in answers if scene in ("all", a.scene)]
        successes = [a for a in rows if a.code == SUCCESS]
        refused = [a for a in rows if a.expected != SUCCESS and a.code == a.expected]
        commands = [a for a in rows if a.command_equal is not None]
        out.add_row(
            scene, str(len(rows)), str(len(successes)), str(len(refused)),
            str(sum(bool(a.clear) for a in successes)),
            str(sum(a.native_equal for a in rows)),
            f"{sum(bool(a.command_equal) for a in commands)}/{len(commands)}",
            str(sum(a.ok for a in rows)),
            f"{statistics.median(a.planning_time for a in rows) * 1e3:.1f} ms",
        )  # fmt: skip
    return out


def main(argv: Sequence[str] | None = None) -> int:
    """Run the problems; exit 1 if any check failed."""
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n", 1)[0])
    parser.add_argument("--per-scene", type=int, help="the first N problems of each scene")
    parser.add_argument("--skip-command", action="store_true", help="the key only")
    parser.add_argument(
        "--only", nargs="+", metavar="SCENE/N", help="these problems only, e.g. cage/6"
    )
    parser.add_argument("--json", type=Path, help="write every answer's checks as JSON")
    args = parser.parse_args(argv)
    console = Console(width=150)
    problems = mbm.read_problems(per_scene=args.per_scene)
    if args.only:
        problems = tuple(p for p in problems if f"{p.scene}/{p.number}" in args.only)
    began = time.monotonic()
    service = bench.Service(1)
    try:
        answers = run(problems, service.endpoint, not args.skip_command, console)
    finally:
        service.stop()
    console.print(table(answers))
    failed = [a for a in answers if not a.ok]
    for answer in failed[:20]:
        console.print(f"[red]failed[/red] {answer}")
    console.print(
        f"{len(answers)} problems in {time.monotonic() - began:.0f} s; {len(failed)} failed"
    )
    if args.json is not None:
        args.json.write_text(json.dumps([a.__dict__ for a in answers], indent=1))
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
