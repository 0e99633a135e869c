"""``armplan demo``: the classic sphere-world scenarios, as a table."""

from __future__ import annotations

import sys

from rich.console import Console
from rich.table import Table

import robots
from planners.classic import Scenario, demo_scenarios
from planners.result import PlanResult, Status
from planners.world import load_world

STATUS_STYLE = {
    Status.CONVERGED: "green",
    Status.STALLED: "yellow",
    Status.MAX_STEPS: "yellow",
    Status.COLLISION: "red",
    Status.DIVERGED: "red",
    Status.INFEASIBLE: "red",
}


def run_demo(console: Console | None = None) -> list[tuple[Scenario, PlanResult]]:
    """Run every demo scenario in-process and print one table row per plan.

    Returns:
        Each scenario with its result.
    """
    console = console or Console(width=None if sys.stdout.isatty() else 160)
    world = load_world("sphereworld")
    loaded = {name: robots.load(name) for name in ("point", "two_link")}
    table = Table(title="armplan demo: classic sphere world")
    for col in (
        "robot",
        "planner",
        "start",
        "goal",
        "status",
        "steps",
        "final dist [m]",
        "min clearance [m]",
        "reason",
    ):
        table.add_column(col, justify="right" if "[" in col or col == "steps" else "left")
    rows = []
    for sc in demo_scenarios(world):
        res = sc.run(world, loaded[sc.robot])
        rows.append((sc, res))
        table.add_row(
            sc.robot,
            sc.planner,
            str(sc.start + 1),
            f"g{sc.goal + 1}",
            f"[{STATUS_STYLE[res.status]}]{res.status.value}[/]",
            str(res.steps),
            f"{res.final_distance:.4f}",
            f"{res.min_clearance:.3f}",
            res.reason,
        )
    console.print(table)
    return rows
