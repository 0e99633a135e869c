"""pink and pyroboplan on the Panda problems P1–P4 of ``benchmarks/arm_problems.py``.

Run in the peers' environment (``benchmarks/peers/setup_env.sh`` makes it):
``benchmarks/peers/.venv/bin/python benchmarks/peers/run_peers.py [--quick] [--out FILE]``
(P1–P3; ``--peer pyroboplan --problem P1 … --problem P4 --out
benchmarks/peers/results_rrt.json`` for the RRT-Connect rows, P4 being the wall).
Every path is judged by ``benchmarks/clearance.py``, not by the peer: within 1 cm of the goal,
collision-free (every collision body against the spheres, the SRDF's enabled self pairs) and
inside the joint limits is a success.

- pink: ``FrameTask`` on the tool position (orientation cost 0) and ``PostureTask`` (cost
  1e-3), dt = 0.01 s, and a ``SelfCollisionBarrier`` over a collision model that holds the
  robot's self pairs and one pair per collision body and sphere (pink has no barrier for
  world obstacles). It steps until the tool is within :data:`PINK_STOP` of the goal or the
  step cap. pink is deterministic: the runs differ in time only.
- pyroboplan: its differential IK to the goal position with the start's tool orientation (it
  takes full SE(3) targets only), then RRT-Connect with collision padding and its path
  shortcutting, under a 10 s cap. With the start's orientation the hand and link 7, whose
  poses the tool pose fixes, touch the sphere on P1 and P2 and P3 is out of reach, so after
  :data:`IK_ATTEMPTS` tries the goal orientation is tilted about random axes (the note of the
  run says by how much) until a goal clear by the padding is found. Its shortcutting does not
  check the segments it creates, so the raw RRT path is judged too (``pyroboplan_raw`` of the
  JSON).
"""

from __future__ import annotations

import argparse
import contextlib
import importlib.metadata
import io
import json
import statistics
import sys
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import coal
import numpy as np
import pinocchio as pin

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

import arm_problems as ap
import clearance

PINK_DT = 0.01
"""pink's integration step [s]."""
PINK_POSTURE_COST = 1e-3
"""Cost of pink's posture task."""
PINK_D_MIN = 0.02
"""Distance pink's barrier keeps between every collision pair [m]."""
PINK_BARRIER_PAIRS = 16
"""Closest collision pairs pink's barrier holds at each step."""
PINK_BARRIER_GAIN = 1.0
"""Gain of pink's barrier."""
PINK_STOP = 1e-3
"""pink stops once the tool is this close to the goal [m]."""
PINK_STEPS = 3000
"""pink's step cap (``--quick``: :data:`PINK_STEPS_QUICK`)."""
PINK_STEPS_QUICK = 1500
"""pink's step cap with ``--quick``."""
RRT_TIME = 10.0
"""pyroboplan's RRT-Connect time cap [s] (``--quick``: :data:`RRT_TIME_QUICK`)."""
RRT_TIME_QUICK = 5.0
"""pyroboplan's RRT-Connect time cap with ``--quick`` [s]."""
RRT_STEP = 0.05
"""pyroboplan's collision-check step along edges [rad]."""
RRT_PADDING = 0.01
"""pyroboplan's collision distance padding [m]."""
SHORTCUT_ITERS = 100
"""pyroboplan's shortcutting iterations."""
IK_ITERS = 200
"""pyroboplan's IK iterations per initial state."""
IK_ATTEMPTS = 20
"""pyroboplan's IK tries with the start's tool orientation (from the start, then uniform)."""
IK_TILTED_ATTEMPTS = 200
"""pyroboplan's IK tries with the orientation tilted about random axes."""
IK_TILT_STEP = np.radians(10.0)
"""Growth of the tilt, every 4 tilted tries [rad]."""
IK_MAX_TILT = np.radians(120.0)
"""Largest tilt of the goal orientation [rad]."""
OUT = Path(__file__).resolve().parent / "results.json"
"""Default results file."""
VERSIONS = ("pin-pink", "pyroboplan", "pin", "coal", "proxsuite", "qpsolvers", "numpy")
"""Distributions whose versions the results record."""


@dataclass(frozen=True)
class PeerPath:
    """A peer's answer to one problem.

    Attributes:
        path: Joint path (N, nq) [rad], or None if none was found.
        time_s: Wall time of the plan [s].
        note: How it ended, in the peer's terms.
        raw: pyroboplan's path before shortcutting, or None.
    """

    path: np.ndarray | None
    time_s: float
    note: str = ""
    raw: np.ndarray | None = None


def collision_model(
    files: clearance.RobotFiles, spheres: Sequence[clearance.Sphere]
) -> tuple[pin.Model, pin.GeometryModel]:
    """The robot's model and a collision model with its self pairs and obstacle pairs."""
    model, geom = clearance.load(files)
    bodies = geom.ngeoms
    for k, sphere in enumerate(spheres):
        placement = pin.SE3(np.eye(3), np.asarray(sphere.center, dtype=float))
        obj = pin.GeometryObject(f"obstacle_{k}", 0, 0, placement, coal.Sphere(sphere.radius))
        index = geom.addGeometryObject(obj)
        for body in range(bodies):
            geom.addCollisionPair(pin.CollisionPair(body, index))
    return model, geom


def plan_pink(problem: ap.ArmProblem, max_steps: int) -> PeerPath:
    """Plan with pink: differential IK stepped from the start to the goal position."""
    import pink
    from pink.barriers import SelfCollisionBarrier
    from pink.tasks import FrameTask, PostureTask

    model, geom = collision_model(ap.robot_files(), problem.spheres)
    began = time.perf_counter()
    data = model.createData()
    geom_data = pin.GeometryData(geom)
    q = np.asarray(problem.start, dtype=float)
    configuration = pink.Configuration(
        model, data, q, collision_model=geom, collision_data=geom_data
    )
    tool = FrameTask(ap.TOOL_FRAME, position_cost=1.0, orientation_cost=0.0)
    target = configuration.get_transform_frame_to_world(ap.TOOL_FRAME).copy()
    target.translation = np.asarray(problem.goal, dtype=float)
    tool.set_target(target)
    posture = PostureTask(cost=PINK_POSTURE_COST)
    posture.set_target(q)
    barrier = SelfCollisionBarrier(
        n_collision_pairs=min(PINK_BARRIER_PAIRS, len(geom.collisionPairs)),
        gain=PINK_BARRIER_GAIN,
        safe_displacement_gain=1.0,
        d_min=PINK_D_MIN,
    )
    path = [q]
    note = "step cap"
    goal = np.asarray(problem.goal, dtype=float)
    for _ in range(max_steps):
        tool_now = configuration.get_transform_frame_to_world(ap.TOOL_FRAME).translation
        if np.linalg.norm(tool_now - goal) < PINK_STOP:
            note = ""
            break
        try:
            velocity = pink.solve_ik(
                configuration,
                [tool, posture],
                PINK_DT,
                solver="proxqp",
                barriers=[barrier],
                safety_break=False,
            )
        except Exception as exc:  # NoSolutionFound and its kin end the run
            note = f"{type(exc).__name__}"
            break
        configuration.integrate_inplace(velocity, PINK_DT)
        path.append(configuration.q.copy())
    return PeerPath(np.array(path), time.perf_counter() - began, note)


def plan_pyroboplan(problem: ap.ArmProblem, seed: int, rrt_time: float) -> PeerPath:
    """Plan with pyroboplan: its IK to the goal, RRT-Connect and shortcutting."""
    from pyroboplan.core.utils import check_collisions_at_state
    from pyroboplan.ik.differential_ik import DifferentialIk, DifferentialIkOptions
    from pyroboplan.planning.path_shortcutting import shortcut_path
    from pyroboplan.planning.rrt import RRTPlanner, RRTPlannerOptions

    model, geom = collision_model(ap.robot_files(), problem.spheres)
    began = time.perf_counter()
    data = model.createData()
    q_start = np.asarray(problem.start, dtype=float)
    pin.framesForwardKinematics(model, data, q_start)
    target = data.oMf[model.getFrameId(ap.TOOL_FRAME)].copy()
    target.translation = np.asarray(problem.goal, dtype=float)
    ik = DifferentialIk(
        model,
        collision_model=geom,
        options=DifferentialIkOptions(max_iters=IK_ITERS, max_retries=0, rng_seed=seed),
    )
    # One solve per initial state: pyroboplan's own retries keep the first try's error norm
    # (its step size can turn negative), so every retry is a fresh solve here. With the
    # start's orientation the hand and link 7 (fixed by the tool pose) may touch the sphere
    # or the goal may be out of reach: after IK_ATTEMPTS tries, the orientation is tilted.
    low, high = model.lowerPositionLimit, model.upperPositionLimit
    rng = np.random.default_rng(seed)
    rotation = target.rotation.copy()
    q_goal, note = None, ""
    for attempt in range(IK_ATTEMPTS + IK_TILTED_ATTEMPTS):
        init = q_start.copy() if attempt % 2 == 0 else rng.uniform(low, high)
        if attempt >= IK_ATTEMPTS:
            k = attempt - IK_ATTEMPTS
            angle = min(IK_MAX_TILT, IK_TILT_STEP * (1 + k // 4))
            axis = rng.normal(size=3)
            axis /= np.linalg.norm(axis)
            target.rotation = pin.exp3(angle * axis) @ rotation
            note = f"goal orientation tilted {np.degrees(angle):.0f}° from the start's"
        q_goal = ik.solve(ap.TOOL_FRAME, target, init_state=init)
        if q_goal is not None and not check_collisions_at_state(
            model, geom, q_goal, distance_padding=RRT_PADDING
        ):
            break
        q_goal = None
    if q_goal is None:
        return PeerPath(None, time.perf_counter() - began, "IK failed")
    planner = RRTPlanner(
        model,
        geom,
        options=RRTPlannerOptions(
            max_step_size=RRT_STEP,
            rrt_connect=True,
            bidirectional_rrt=True,
            max_planning_time=rrt_time,
            rng_seed=seed,
            collision_distance_padding=RRT_PADDING,
        ),
    )
    said = io.StringIO()
    with contextlib.redirect_stdout(said):
        raw = planner.plan(q_start, q_goal)
    if raw is None:
        told = said.getvalue().strip().splitlines()
        why = told[-1] if told else "no path"
        return PeerPath(None, time.perf_counter() - began, f"RRT-Connect: {why}")
    raw_path = np.array(raw)
    short = shortcut_path(
        model, geom, [np.array(p) for p in raw], max_iters=SHORTCUT_ITERS, max_step_size=RRT_STEP
    )
    return PeerPath(np.array(short), time.perf_counter() - began, note, raw_path)


def versions() -> dict[str, str]:
    """Installed versions of :data:`VERSIONS`."""
    out = {}
    for name in VERSIONS:
        try:
            out[name] = importlib.metadata.version(name)
        except importlib.metadata.PackageNotFoundError:
            out[name] = "absent"
    return out


def main(argv: Sequence[str] | None = None) -> None:
    """Run both peers on P1–P3, write the JSON results and print a table."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="1 run each, smaller caps")
    parser.add_argument("--runs", type=int, default=None, help="runs per peer and problem")
    parser.add_argument("--out", type=Path, default=OUT, help="results JSON file")
    parser.add_argument("--peer", choices=("pink", "pyroboplan"), action="append")
    parser.add_argument(
        "--problem",
        choices=("P1", "P2", "P3", "P4"),
        action="append",
        help="problems to run (default P1–P3; P4 is the wall of arm_problems.wall_problem)",
    )
    args = parser.parse_args(argv)
    chosen = args.problem or ["P1", "P2", "P3"]
    every = {p.name: p for p in (*ap.problems(), ap.wall_problem())}
    selected = [every[name] for name in chosen]
    runs = args.runs if args.runs is not None else (1 if args.quick else 5)
    pink_steps = PINK_STEPS_QUICK if args.quick else PINK_STEPS
    rrt_time = RRT_TIME_QUICK if args.quick else RRT_TIME
    peers = args.peer or ["pink", "pyroboplan"]
    outcomes: list[ap.Outcome] = []
    raw: list[dict[str, Any]] = []
    for problem in selected:
        for peer in peers:
            for seed in range(runs):
                if peer == "pink":
                    answer = plan_pink(problem, pink_steps)
                else:
                    answer = plan_pyroboplan(problem, seed, rrt_time)
                outcome = ap.judge(peer, problem, seed, answer.path, answer.time_s, answer.note)
                outcomes.append(outcome)
                if answer.raw is not None:
                    r = ap.judge(f"{peer}-raw", problem, seed, answer.raw, answer.time_s)
                    raw.append(
                        {
                            "problem": problem.name,
                            "seed": seed,
                            "raw_success": r.success,
                            "raw_obstacle_clearance": r.obstacle_clearance,
                            "raw_self_clearance": r.self_clearance,
                            "raw_path_length": r.path_length,
                        }
                    )
                print(
                    f"{problem.name} {peer:10s} seed {seed}: ok={outcome.success} "
                    f"error={outcome.final_error * 1e3:.1f} mm "
                    f"obstacle={outcome.obstacle_clearance:+.4f} m "
                    f"self={outcome.self_clearance:+.4f} m time={outcome.time_s:.3f} s "
                    f"{outcome.note}",
                    flush=True,
                )
    found = versions()
    settings = {
        "quick": args.quick,
        "runs": runs,
        "pink": {
            "dt": PINK_DT,
            "posture_cost": PINK_POSTURE_COST,
            "d_min": PINK_D_MIN,
            "barrier_pairs": PINK_BARRIER_PAIRS,
            "barrier_gain": PINK_BARRIER_GAIN,
            "stop": PINK_STOP,
            "max_steps": pink_steps,
        },
        "pyroboplan": {
            "rrt_connect": True,
            "time_cap_s": rrt_time,
            "max_step_size": RRT_STEP,
            "collision_distance_padding": RRT_PADDING,
            "shortcut_iters": SHORTCUT_ITERS,
        },
    }
    data = ap.to_json(outcomes, versions=found, settings=settings, pyroboplan_raw=raw)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(data, indent=1) + "\n")
    print(f"wrote {args.out} ({', '.join(f'{k} {v}' for k, v in found.items())})")
    print(ap.table(ap.summarize(outcomes)))
    if raw:
        ok = sum(r["raw_success"] for r in raw)
        worst = statistics.median(r["raw_obstacle_clearance"] for r in raw)
        print(
            f"pyroboplan before shortcutting: {ok}/{len(raw)} ok, "
            f"median worst obstacle clearance {worst:+.4f} m"
        )


if __name__ == "__main__":
    main()
