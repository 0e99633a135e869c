"""``armplan replay FILE``: plan a saved bundle's request again here and compare."""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import TextIO

from armplan.replay import BundleError, load_bundle

EXIT_SAME = 0
"""Identical, or equal within the tolerance."""
EXIT_DIFFERENT = 1
"""A different answer."""
EXIT_USAGE = 2
"""The bundle cannot be read, or its request is refused now."""


def add_replay_arguments(parser: argparse.ArgumentParser) -> None:
    """The options of ``armplan replay``."""
    parser.add_argument("bundle", type=Path, help="the bundle of armplan plan --save")
    parser.add_argument(
        "--tolerance",
        type=float,
        default=None,
        help="largest joint difference of paths equal within it [rad] (default: 1e-9)",
    )
    parser.add_argument("--json", action="store_true", help="print the report as JSON")


def run_replay_command(args: argparse.Namespace, stdout: TextIO, stderr: TextIO) -> int:
    """Run ``armplan replay``; the exit code."""
    from armplan.replay.compare import TOLERANCE, Verdict, replay
    from service.errors import error_detail

    try:
        bundle = load_bundle(args.bundle)
    except BundleError as exc:
        print(f"armplan replay: {exc}", file=stderr)
        return EXIT_USAGE
    try:
        tolerance = TOLERANCE if args.tolerance is None else args.tolerance
        report = replay(bundle, tolerance=tolerance)
    except Exception as exc:  # the request refused now: its error detail says why
        detail = error_detail(exc)
        print(f"armplan replay: the request is refused now: {detail.message}", file=stderr)
        return EXIT_USAGE
    if args.json:
        out = {
            "verdict": report.verdict.value,
            "reason": report.reason,
            "first_difference": report.first_difference,
            "largest_difference": report.largest_difference,
            "changed_versions": report.changed_versions,
            "changed_files": list(report.changed_files),
            "world_changed": report.world_changed,
        }
        print(json.dumps(out), file=stdout)
    else:
        print(f"replay of {args.bundle}: {report.reason}", file=stdout)
        for name, (before, now) in report.changed_versions.items():
            print(f"  version changed: {name} {before} → {now}", file=stdout)
        for line in report.changed_files:
            print(f"  hash changed: {line}", file=stdout)
        if not report.changed_versions and not report.changed_files:
            print("  versions and file hashes unchanged", file=stdout)
    return EXIT_DIFFERENT if report.verdict is Verdict.DIFFERENT else EXIT_SAME
