"""``armplan demo``: the classic sphere-world scenarios, as a table."""

from __future__ import annotations

import io
import shutil
import sys
from collections.abc import Sequence
from typing import Protocol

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
    Status.TIMED_OUT: "red",
    Status.CANCELLED: "yellow",
    Status.UNREACHABLE: "red",
}


class DemoRow(Protocol):
    """What a table row shows of a plan: a :class:`PlanResult` or a service reply."""

    @property
    def status(self) -> Status:
        """Why the plan stopped."""

    @property
    def steps(self) -> int:
        """Steps taken."""

    @property
    def final_distance(self) -> float | None:
        """Last tool position to goal [m]."""

    @property
    def min_clearance(self) -> float | None:
        """Smallest clearance along the path [m]."""

    @property
    def reason(self) -> str:
        """Why, in one sentence."""


def _number(value: float | None, digits: int) -> str:
    return "n/a" if value is None else f"{value:.{digits}f}"


def print_table(rows: Sequence[tuple[Scenario, DemoRow]], console: Console | None = None) -> None:
    """Print one table row per scenario and its plan (to standard output by default).

    Without ``console`` the table is rendered to text first and written in one plain write, so
    that a closed pipe (``armplan demo | head -1``) raises ``BrokenPipeError``, which the
    command line ends quietly, where rich would exit 1 of its own.
    """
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
    for sc, res in rows:
        table.add_row(
            sc.robot,
            sc.planner,
            str(sc.start + 1),
            f"g{sc.goal + 1}",
            f"[{STATUS_STYLE[res.status]}]{res.status.value}[/]",
            str(res.steps),
            _number(res.final_distance, 4),
            _number(res.min_clearance, 3),
            res.reason,
        )
    if console is not None:
        console.print(table)
        return
    tty = sys.stdout.isatty()
    buffer = io.StringIO()
    Console(
        file=buffer,
        width=shutil.get_terminal_size().columns if tty else 160,
        force_terminal=tty,
        no_color=not tty,
    ).print(table)
    sys.stdout.write(buffer.getvalue())
    sys.stdout.flush()


def run_demo(console: Console | None = None) -> list[tuple[Scenario, PlanResult]]:
    """Run every demo scenario in-process and print one table row per plan.

    Returns:
        Each scenario with its result.
    """
    world = load_world("sphereworld")
    loaded = {name: robots.load(name) for name in ("point", "two_link")}
    rows = [(sc, sc.run(world, loaded[sc.robot])) for sc in demo_scenarios(world)]
    print_table(rows, console)
    return rows
