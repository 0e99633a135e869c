"""The ``armplan`` command line."""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from pathlib import Path

from cli.plan import add_client_arguments, add_plan_arguments, run_plan, run_sweep
from cli.serve import add_serve_arguments, run_serve


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``armplan`` console script.

    Returns:
        The process exit code.
    """
    parser = argparse.ArgumentParser(prog="armplan", description="Robot-arm planning service.")
    sub = parser.add_subparsers(dest="command", required=True)
    sub.add_parser("demo", help="run the classic scenarios through the zenoh service, as a table")
    add_serve_arguments(sub.add_parser("serve", help="run the zenoh planning service"))
    add_plan_arguments(sub.add_parser("plan", help="send a plan request to the service"))
    add_client_arguments(
        sub.add_parser("sweep", help="send a parameter sweep request to the service")
    )
    figures = sub.add_parser("figures", help="regenerate the report's figures 1-18")
    figures.add_argument("--out", type=Path, default=Path("docs/figures"), help="output folder")
    figures.add_argument("--only", type=int, nargs="+", choices=range(1, 19), metavar="N")
    figures.add_argument("--grid", type=int, default=201, help="points per axis of the fields")
    figures.add_argument("--control-grid", type=int, default=21, help="same, CLF-CBF field")
    view = sub.add_parser("view", help="plan in-process and show the plan in meshcat")
    view.add_argument("--robot", default="two_link", choices=["point", "two_link"])
    view.add_argument("--planner", default="potential", choices=["potential", "clfcbf"])
    view.add_argument("--start", type=float, nargs="+", required=True, help="configuration")
    view.add_argument("--goal", type=float, nargs="+", required=True, help="tool goal [m]")
    view.add_argument("--world", default="sphereworld", help="shipped world name")
    view.add_argument("--shape", choices=["conic", "quadratic"], help="attractive shape")
    view.add_argument("--alpha", type=float, help="repulsive weight")
    view.add_argument("--epsilon", type=float, help="step size")
    view.add_argument("--steps", type=int, help="largest number of path points")
    view.add_argument("--html", type=Path, help="write a standalone animated HTML page here")
    view.add_argument("--view", action="store_true", help="serve it in meshcat until Ctrl-C")
    args = parser.parse_args(argv)
    if args.command == "demo":
        from cli.demo_service import run_service_demo

        run_service_demo()
        return 0
    if args.command == "serve":
        return run_serve(args)
    if args.command == "plan":
        return run_plan(args)
    if args.command == "sweep":
        return run_sweep(args)
    if args.command == "figures":
        from figures.drawing import Resolution, write_figures

        write_figures(args.out, Resolution(args.grid, args.control_grid), args.only)
        return 0
    if args.command == "view":
        from cli.view import run_view_command

        return run_view_command(args, sys.stdout)
    parser.error(f"unknown command {args.command!r}")
    return 2


if __name__ == "__main__":
    sys.exit(main())
