"""``armplan selftest``: the checks that prove the math, here or on every worker of a service."""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import TextIO

from clients.errors import ClientError, ConfigFileError, ServiceUnavailableError
from clients.plan_client import SELFTEST_TIMEOUT_S, PlanClient
from service.keys import DEFAULT_PREFIX
from service.protocol import SelfTestReply

EXIT_PASSED = 0
"""Every check passed (on every worker asked)."""
EXIT_FAILED = 1
"""A check failed (the output names it)."""
EXIT_UNAVAILABLE = 3
"""No worker answered."""


def add_selftest_arguments(parser: argparse.ArgumentParser) -> None:
    """The options of ``armplan selftest``."""
    parser.add_argument(
        "--connect",
        action="append",
        metavar="ENDPOINT",
        help="ask every worker of the service at this router or service endpoint, repeatable "
        "(default: run the checks here, in this process)",
    )
    parser.add_argument(
        "--config", metavar="FILE.json5", help="zenoh config file of the client (default: none)"
    )
    parser.add_argument("--prefix", default=DEFAULT_PREFIX, help="key prefix of the service")
    parser.add_argument(
        "--timeout", type=float, default=SELFTEST_TIMEOUT_S, help="wait for the workers [s]"
    )
    parser.add_argument(
        "--two-link-urdf",
        type=Path,
        metavar="FILE",
        help="the two-link arm's URDF for its Jacobian check, here only (default: the shipped one)",
    )
    parser.add_argument("--json", action="store_true", help="print the report JSON")


def format_report(reply: SelfTestReply, where: str) -> str:
    """The report of one installation: a verdict line, then one line per check."""
    verdict = "passed" if reply.passed else f"FAILED ({', '.join(reply.failed)})"
    lines = [f"selftest of {where}: {verdict} in {reply.seconds:.3f} s"]
    width = max(len(c.name) for c in reply.checks)
    for check in reply.checks:
        mark = "ok  " if check.passed else "FAIL"
        lines.append(f"  {mark}  {check.name:<{width}}  {check.detail}")
    lines.append("  " + ", ".join(f"{k} {v}" for k, v in reply.versions.items()))
    return "\n".join(lines)


def run_selftest_command(args: argparse.Namespace, stdout: TextIO, stderr: TextIO) -> int:
    """Run ``armplan selftest``; the exit code."""
    if args.connect is None:
        from armplan.selftest import run_selftest

        replies = [SelfTestReply.from_report(run_selftest(args.two_link_urdf), "this process")]
    else:
        if args.two_link_urdf is not None:
            print("armplan selftest: --two-link-urdf is for a run here, without --connect",
                  file=stderr)  # fmt: skip
            return 2
        try:
            with PlanClient(tuple(args.connect), config_file=args.config, prefix=args.prefix) as c:
                replies = c.selftest(args.timeout)
        except (ConfigFileError, ServiceUnavailableError, ClientError) as exc:
            print(f"armplan selftest: {exc}", file=stderr)
            return EXIT_UNAVAILABLE
        if not replies:
            print(f"armplan selftest: no worker answered within {args.timeout:g} s", file=stderr)
            return EXIT_UNAVAILABLE
    if args.json:
        print(json.dumps([r.model_dump() for r in replies]), file=stdout)
    else:
        for reply in replies:
            where = "this installation" if args.connect is None else f"worker {reply.worker}"
            print(format_report(reply, where), file=stdout)
    return EXIT_PASSED if all(r.passed for r in replies) else EXIT_FAILED
