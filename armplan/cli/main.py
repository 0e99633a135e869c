"""The ``armplan`` command line."""

from __future__ import annotations

import argparse
import os
import signal
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Final

EXIT_INTERRUPTED: Final = 128 + signal.SIGINT
"""Exit code after Ctrl-C (SIGINT) at any moment of any subcommand: 130, what a shell reports
for a command ended by SIGINT; one line on standard error says so."""
EXIT_BROKEN_PIPE: Final = 128 + signal.SIGPIPE
"""Exit code when the reader of standard output closed it (``armplan plan | head -1``): 141,
what a shell reports for a command ended by SIGPIPE; nothing is printed about it."""


class HelpFormatter(argparse.ArgumentDefaultsHelpFormatter):
    """Shows every option's default as ``(default: X)``, unless its help already says it.

    Options whose default is ``None`` or ``False`` (unset, or a flag) state their default
    in their help where it matters.
    """

    def _get_help_string(self, action: argparse.Action) -> str | None:
        text = action.help or ""
        if action.default is None or action.default is False or "(default" in text:
            return text
        return super()._get_help_string(action)


def _subcommand(
    sub: argparse._SubParsersAction[argparse.ArgumentParser], name: str, summary: str
) -> argparse.ArgumentParser:
    """A subcommand whose help shows its options' defaults (:class:`HelpFormatter`)."""
    return sub.add_parser(name, help=summary, formatter_class=HelpFormatter)


def build_parser() -> argparse.ArgumentParser:
    """The ``armplan`` parser with its subcommands (every option's help shows its default)."""
    # Imported here, inside main()'s handling of Ctrl-C; none of them loads the planning stack.
    import robots
    from armplan.cli.plan import add_client_arguments, add_plan_arguments
    from armplan.cli.replay import add_replay_arguments
    from armplan.cli.selftest import add_selftest_arguments
    from armplan.cli.serve import add_serve_arguments

    parser = argparse.ArgumentParser(
        prog="armplan", description="Robot-arm planning service.", formatter_class=HelpFormatter
    )
    sub = parser.add_subparsers(dest="command", required=True)
    _subcommand(sub, "demo", "run the classic scenarios through the zenoh service, as a table")
    add_serve_arguments(_subcommand(sub, "serve", "run the zenoh planning service"))
    add_plan_arguments(_subcommand(sub, "plan", "send a plan request to the service"))
    add_client_arguments(
        _subcommand(sub, "sweep", "send a parameter sweep request to the service"),
        json_help="print the reply JSON instead of the table",
    )
    add_client_arguments(
        _subcommand(sub, "ik", "send an inverse-kinematics request to the service"),
        json_help="print the reply JSON instead of the summary",
    )
    add_selftest_arguments(
        _subcommand(sub, "selftest", "run the checks that prove the math, here or on every worker")
    )
    add_replay_arguments(
        _subcommand(sub, "replay", "plan a saved bundle (armplan plan --save) again and compare")
    )
    figures = _subcommand(sub, "figures", "regenerate the report's figures 1-19")
    figures.add_argument("--out", type=Path, default=Path("docs/figures"), help="output folder")
    figures.add_argument(
        "--only",
        type=int,
        nargs="+",
        choices=range(1, 20),
        metavar="N",
        help="regenerate only these figures, numbered 1-19 (default: all 19)",
    )
    figures.add_argument("--grid", type=int, default=201, help="points per axis of the fields")
    figures.add_argument(
        "--control-grid", type=int, default=21, help="points per axis of the CLF-CBF field"
    )
    view = sub.add_parser(
        "view",
        formatter_class=HelpFormatter,
        help="plan in-process and show the plan in meshcat",
        description="Plan in-process, print the plan's summary and show it: --view serves it "
        "in meshcat on 127.0.0.1 until Ctrl-C, --html FILE writes a standalone page; with "
        "neither, the summary is printed and the command ends. A start that touches or is "
        "inside an obstacle is refused as the service refuses it (start_in_collision, exit 1).",
    )
    view.add_argument("--robot", default="two_link", choices=robots.names(), help="robot")
    view.add_argument(
        "--planner", default="potential", choices=["potential", "clfcbf"], help="planner"
    )
    view.add_argument("--start", type=float, nargs="+", required=True, help="configuration")
    view.add_argument("--goal", type=float, nargs="+", required=True, help="tool goal [m]")
    view.add_argument("--world", default="sphereworld", help="shipped world name")
    view.add_argument(
        "--shape",
        choices=["conic", "quadratic"],
        help="attractive shape (default: the robot and planner's, quadratic)",
    )
    view.add_argument(
        "--alpha",
        type=float,
        help="repulsive weight (default: the robot and planner's, e.g. 0.005 for the "
        "two-link arm's gradient plans, 1 otherwise)",
    )
    view.add_argument("--epsilon", type=float, help="step size (default: the robot and planner's)")
    view.add_argument(
        "--steps", type=int, help="largest number of path points (default: the planner's)"
    )
    view.add_argument(
        "--html", type=Path, metavar="FILE", help="write a standalone animated HTML page here"
    )
    view.add_argument(
        "--view",
        action="store_true",
        help="serve it in meshcat until Ctrl-C (without --view or --html: summary only)",
    )
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``armplan`` console script.

    A closed standard output (the reader of a pipe is gone) ends the command quietly with
    :data:`EXIT_BROKEN_PIPE`; Ctrl-C, while it starts or at any later moment, ends it with one
    line and :data:`EXIT_INTERRUPTED`.

    Returns:
        The process exit code.
    """
    seen: list[int] = []

    def on_sigint(signum: int, _frame: object) -> None:
        seen.append(signum)
        raise KeyboardInterrupt

    # An interrupt that lands inside an extension's import (pydantic-core's, for one) comes out
    # as that library's own exception: the flag says it was Ctrl-C all the same.
    try:
        previous = signal.signal(signal.SIGINT, on_sigint)
    except ValueError:  # not the main thread (an embedding program's): its handling stays
        previous = None
    try:
        code = _run(build_parser(), argv)
        sys.stdout.flush()
    except KeyboardInterrupt:
        return _interrupted()
    except BrokenPipeError:
        # Later writes, and the interpreter's own flush at exit, must not fail again.
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        os.close(devnull)
        return EXIT_BROKEN_PIPE
    except BaseException:
        if not seen:
            raise
        return _interrupted()
    finally:
        if previous is not None:
            signal.signal(signal.SIGINT, previous)
    return code


def _interrupted() -> int:
    """Say, in one line, that Ctrl-C ended the command; :data:`EXIT_INTERRUPTED`."""
    print("armplan: interrupted", file=sys.stderr)
    return EXIT_INTERRUPTED


def _run(parser: argparse.ArgumentParser, argv: Sequence[str] | None) -> int:
    """Parse ``argv`` and run its subcommand; the exit code."""
    args = parser.parse_args(argv)
    if args.command == "demo":
        from armplan.cli.demo_service import run_service_demo

        run_service_demo()
        return 0
    if args.command == "serve":
        from armplan.cli.serve import run_serve

        return run_serve(args)
    if args.command in ("plan", "sweep", "ik"):
        from armplan.cli.plan import run_ik, run_plan, run_sweep

        run = {"plan": run_plan, "sweep": run_sweep, "ik": run_ik}[args.command]
        return run(args)
    if args.command == "replay":
        from armplan.cli.replay import run_replay_command

        return run_replay_command(args, sys.stdout, sys.stderr)
    if args.command == "selftest":
        from armplan.cli.selftest import run_selftest_command

        return run_selftest_command(args, sys.stdout, sys.stderr)
    if args.command == "figures":
        from armplan.figures.drawing import Resolution, write_figures

        write_figures(args.out, Resolution(args.grid, args.control_grid), args.only)
        return 0
    if args.command == "view":
        from armplan.cli.view import run_view_command

        return run_view_command(args, sys.stdout)
    parser.error(f"unknown command {args.command!r}")
    return 2


if __name__ == "__main__":
    sys.exit(main())
