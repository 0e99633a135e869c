"""The ``armplan`` command line."""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``armplan`` console script.

    Returns:
        The process exit code.
    """
    parser = argparse.ArgumentParser(prog="armplan", description="Robot-arm planning service.")
    sub = parser.add_subparsers(dest="command", required=True)
    sub.add_parser("demo", help="run the classic sphere-world scenarios and print a table")
    args = parser.parse_args(argv)
    if args.command == "demo":
        from service.demo import run_demo

        run_demo()
        return 0
    parser.error(f"unknown command {args.command!r}")
    return 2


if __name__ == "__main__":
    sys.exit(main())
