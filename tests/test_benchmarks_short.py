"""Short versions of the benchmarks' scripts: their tables come out, every armplan row succeeds.

The figures themselves (times, ratios) are the scripts' business; here only what could fail:
the rows are there, and every plan they time is judged a success by the independent
clearance check of ``benchmarks/clearance.py``.
"""

from __future__ import annotations

from benchmark_modules import load

from service.protocol import MAX_TIME_LIMIT_S

AP = load("arm_problems")


def test_rrt_rows_cover_p1_to_p4_and_every_armplan_plan_succeeds() -> None:
    # The service's largest time limit: a slow machine must not turn a search into a failure.
    rows = AP.rrt_summaries(1, (), time_limit=MAX_TIME_LIMIT_S)
    assert [(r.problem, r.label) for r in rows] == [
        ("P1", "armplan rrtconnect"),
        ("P2", "armplan rrtconnect"),
        ("P3", "armplan rrtconnect"),
        ("P4", "armplan rrtconnect"),
        ("P4", "armplan clfcbf"),
        ("P4", "armplan clfcbf + fallback"),
    ]
    for row in rows:
        stalls = row.label == "armplan clfcbf"  # P4's wall: CLF-CBF alone stops in front of it
        assert row.summary.successes == (0 if stalls else 1), row
    assert "P4       armplan clfcbf + fallback" in AP.rrt_table(rows)


def test_the_wall_stalls_clfcbf_and_its_fallback_goes_around() -> None:
    problem = AP.wall_problem()
    alone = AP.run_armplan(problem, 0, fallback="none")
    assert not alone.success and alone.note == "stalled"
    helped = AP.run_armplan(problem, 0, fallback="rrtconnect", time_limit=AP.RRT_TIME_LIMIT)
    assert helped.success, helped
    assert helped.obstacle_clearance >= 0.01 - 1e-6 and helped.self_clearance >= 0.01 - 1e-6


def test_trajectory_rows_time_p1_to_p3() -> None:
    rows = AP.trajectory_rows(1).splitlines()[1:]
    assert [r.split()[0] for r in rows] == ["P1", "P2", "P3"]
    for row in rows:
        duration = float(row.split()[4])
        assert 0.1 < duration < 10.0, row
