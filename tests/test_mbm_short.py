"""Short version of ``benchmarks/mbm.py``: MotionBenchMaker problems solved, checked independently.

The first two problems of each scene that are valid under the mesh model are planned with
RRT-Connect through the service's executor (fingers fixed open, margin 0); every path must be
converged and found clear at every 0.005 rad by the independent check of
``benchmarks/clearance.py`` (its own Pinocchio and coal models of example-robot-data's URDF).
The check itself is tested on a block placed around the Panda's hand.
"""

from __future__ import annotations

import dataclasses

import numpy as np
from benchmark_modules import load

MBM = load("mbm")
CL = load("clearance")
PER_SCENE = 2
HOME = (0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785)


def test_the_first_valid_problems_of_each_scene_are_solved_by_rrtconnect_and_clear() -> None:
    executor = MBM.PlanExecutor("bench-short")
    robot = executor.robot(MBM.ROBOT)
    picked = []
    for scene in MBM.SCENES:
        valid = []
        for problem in MBM.read_problems(scenes=[scene]):
            loaded = MBM.moveit.load_problem(problem.scene_yaml, problem.request_yaml, robot)
            if MBM.validity(MBM.checker(loaded, "meshes"), loaded).valid:
                valid.append(problem)
            if len(valid) == PER_SCENE:
                break
        assert len(valid) == PER_SCENE, scene
        picked += valid
    outcomes = MBM.run(picked, "meshes", ["rrtconnect"], None, executor)
    assert [(o.scene, o.request) for o in outcomes] == [(p.scene, "rrtconnect") for p in picked]
    for outcome in outcomes:
        assert outcome.status == "converged", outcome
        assert outcome.solved and outcome.min_distance > 0.0, outcome
        assert outcome.planner_used == "rrtconnect"
    rows = MBM.summaries(outcomes)
    assert [(r.scene, r.solved) for r in rows] == [
        *((scene, PER_SCENE) for scene in MBM.SCENES),
        ("all", PER_SCENE * len(MBM.SCENES)),
    ]


def test_the_check_finds_the_first_sample_inside_a_block_around_the_hand() -> None:
    files = CL.panda_files("meshes", 0.04)
    hand = CL.ClearanceChecker(files).frame_position(np.array(HOME), "panda_hand")
    world = {
        "spheres": [],
        "obstacles": [
            {"type": "box", "size": [0.1, 0.1, 0.1], "position": hand.tolist(), "influence": 0.05}
        ],
    }
    check = CL.ClearanceChecker(files, obstacles=CL.world_obstacles(world, ["Block"]))
    at_home = check.inspect([HOME])
    assert at_home.status is CL.CheckStatus.COLLISION and at_home.first_failing == 0
    assert at_home.worst_pair[1] == "Block"
    away = np.array(HOME) + np.array([1.2, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0])
    assert check.inspect([away]).clear
    path = np.array([away, HOME])
    result = check.inspect(path)
    assert result.status is CL.CheckStatus.COLLISION and result.first_failing == 0
    samples = CL.sample_path(path, CL.DENSE_JOINT_STEP)
    first = result.first_failing_sample
    assert 0 < first < len(samples) - 1 and result.samples == len(samples)
    assert check.distances(samples[first]).min() <= 0.0 < check.distances(samples[first - 1]).min()


def test_the_fingers_are_held_at_the_value_the_check_is_given() -> None:
    closed = CL.ClearanceChecker(CL.panda_files("meshes", 0.0))
    opened = CL.ClearanceChecker(
        dataclasses.replace(CL.panda_files("meshes"), locked_values=(0.04, 0.04))
    )
    q = np.array(HOME)
    gap = opened.frame_position(q, "panda_leftfinger") - closed.frame_position(
        q, "panda_leftfinger"
    )
    assert abs(float(np.linalg.norm(gap)) - 0.04) < 1e-12


def test_the_timing_rows_and_both_engines_run_on_a_shipped_problem() -> None:
    sampling = load("sampling")
    rows = sampling.check_rows("meshes", states=400, motions=40)
    assert [r.what for r in rows] == ["state check (meshes)", "motion check of 0.5 rad (meshes)"]
    assert rows[0].count == 400 and 0.0 < rows[0].share < 1.0  # the boxes block some states
    assert 0 < rows[1].count <= 40 and 0.0 < rows[1].share <= 1.0
    assert all(r.median_us > 0.0 and r.p95_us >= r.median_us for r in rows)
    robot = MBM.robots.load("panda", fixed_joints=sampling.OPEN)
    (problem,) = MBM.read_problems(scenes=["box"], per_scene=1)
    planned = MBM.armplan_problem(problem, robot, "meshes")
    assert planned is not None
    runs = sampling.engine_runs(planned, 0, 30.0)
    assert [r.engine for r in runs] == ["ompl", "compiled"]
    assert all(r.connected and r.states > 0 and r.motions > 0 for r in runs), runs
