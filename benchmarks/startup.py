"""How fast a client starts: ``import clients``, ``import armplan``, ``armplan --help``.

Each row runs its command in a fresh interpreter ``--runs`` times (after one unmeasured run that
warms the file cache and writes the bytecode) and prints the median and the fastest wall time
beside its target, and whether the run loaded any of the planning stack (Pinocchio, coal, OMPL,
TOPP-RA, matplotlib, meshcat): a client loads none of them. Bytecode is written and read as on
any installation, whatever ``PYTHONDONTWRITEBYTECODE`` says here. A baseline row, the bare
interpreter (``python -c pass``), says what of each time is Python's own start-up::

    python benchmarks/startup.py [--runs 15]
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import time
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Final

from rich.console import Console
from rich.table import Table

HEAVY: Final = ("pinocchio", "coal", "ompl", "toppra", "matplotlib", "meshcat")
"""The planning stack's libraries."""
LOADED: Final = "LOADED "
"""What starts the report line of :data:`REPORT`."""
REPORT: Final = (
    "import atexit, json, sys\n"
    f"atexit.register(lambda: print('{LOADED}' + json.dumps(sorted(m for m in {HEAVY!r} "
    "if m in sys.modules)), file=sys.stderr))\n"
)
"""Prefix of every measured program: at exit, it writes :data:`LOADED` and the heavy modules it
loaded (a JSON list) on standard error."""


@dataclass(frozen=True)
class Case:
    """One measured start-up.

    Attributes:
        name: The row's label.
        code: The program (after :data:`REPORT`).
        args: Its command-line arguments.
        target: The wanted median [s]; ``None`` for the baseline.
    """

    name: str
    code: str
    args: tuple[str, ...] = ()
    target: float | None = None


CLI: Final = "from armplan.cli.main import main\nsys.exit(main(sys.argv[1:]))\n"
CASES: Final = (
    Case("python -c pass (baseline)", "pass"),
    Case("import clients", "import clients", target=0.3),
    Case("import armplan", "import armplan", target=0.3),
    Case("from clients import PlanClient", "from clients import PlanClient", target=0.3),
    Case("armplan --help", CLI, ("--help",), target=0.5),
    Case("armplan plan --help", CLI, ("plan", "--help"), target=0.5),
)


@dataclass(frozen=True)
class Row:
    """A case's measured times.

    Attributes:
        case: The case.
        median: Median wall time [s].
        fastest: Fastest wall time [s].
        heavy: The planning libraries the program loaded.
    """

    case: Case
    median: float
    fastest: float
    heavy: tuple[str, ...]


def run_once(case: Case) -> tuple[float, tuple[str, ...]]:
    """One fresh interpreter running ``case``: its wall time [s] and the heavy modules loaded.

    Raises:
        RuntimeError: The program failed.
    """
    env = {k: v for k, v in os.environ.items() if k != "PYTHONDONTWRITEBYTECODE"}
    began = time.perf_counter()
    done = subprocess.run(
        [sys.executable, "-c", REPORT + case.code, *case.args],
        capture_output=True,
        text=True,
        timeout=120,
        check=False,
        env=env,
    )
    took = time.perf_counter() - began
    if done.returncode != 0:
        raise RuntimeError(f"{case.name} failed ({done.returncode}): {done.stderr}")
    return took, tuple(loaded(done.stderr))


def loaded(stderr: str) -> list[str]:
    """The heavy modules a program run under :data:`REPORT` wrote, from its standard error.

    Raises:
        RuntimeError: The error output holds no report line, or several.
    """
    lines = [line for line in stderr.splitlines() if line.startswith(LOADED)]
    if len(lines) != 1:
        raise RuntimeError(f"expected one report line, got {len(lines)}: {stderr}")
    heavy: list[str] = json.loads(lines[0][len(LOADED) :])
    return heavy


def measure(case: Case, runs: int) -> Row:
    """``case`` run ``runs`` times after one warm-up run."""
    run_once(case)
    times, heavy = [], ()
    for _ in range(runs):
        took, heavy = run_once(case)
        times.append(took)
    return Row(case, statistics.median(times), min(times), heavy)


def table(rows: Sequence[Row], runs: int) -> Table:
    """The rows as a table."""
    out = Table(title=f"client start-up, {runs} fresh interpreters per row")
    for column in ("command", "median [s]", "fastest [s]", "target [s]", "planning stack"):
        out.add_column(column)
    for row in rows:
        target = "" if row.case.target is None else f"≤ {row.case.target:g}"
        out.add_row(
            row.case.name,
            f"{row.median:.3f}",
            f"{row.fastest:.3f}",
            target,
            ", ".join(row.heavy) or "none",
        )
    return out


def main(argv: Sequence[str] | None = None) -> None:
    """Measure every case and print the table."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=15, help="measured runs per row")
    args = parser.parse_args(argv)
    rows = [measure(case, args.runs) for case in CASES]
    Console().print(table(rows, args.runs))


if __name__ == "__main__":
    main()
