"""``armplan plan`` and ``armplan sweep``: send one request to the service, print the reply."""

from __future__ import annotations

import argparse
import io
import json
import math
import sys
from collections import Counter
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Final, TextIO, TypeVar

from armplan.cli.main import EXIT_INTERRUPTED
from clients.errors import ClientError, ConfigFileError, PlanError, ServiceUnavailableError
from clients.plan_client import (
    DEFAULT_ATTEMPTS,
    DEFAULT_TIMEOUT_S,
    DISCOVERY_TIMEOUT_S,
    PlanClient,
)
from service.keys import DEFAULT_PREFIX
from service.moveit_protocol import MoveItPlanReply
from service.protocol import ErrorReply, IkResponse, PlanResponse, ProgressReply, SweepResponse
from service.session import DEFAULT_ENDPOINT

EXIT_OK: Final = 0
"""The service answered with a plan (whatever its status)."""
EXIT_ERROR_REPLY: Final = 1
"""The service answered with an error reply."""
EXIT_USAGE: Final = 2
"""Bad command line, or the request file or the ``--config`` file cannot be read."""
EXIT_UNAVAILABLE: Final = 3
"""No worker answered, or the client could not reach the service."""
EXIT_VIEW_FAILED: Final = 4
"""The plan was received (and printed) but could not be shown or written as a page."""


def add_client_arguments(
    parser: argparse.ArgumentParser,
    json_help: str = "print the reply JSON (messages of --view and --html then go to standard "
    "error)",
) -> None:
    """The options of ``armplan sweep``, which ``armplan plan`` shares.

    Args:
        parser: The subcommand's parser.
        json_help: The help of ``--json``.
    """
    parser.add_argument(
        "--connect",
        action="append",
        metavar="ENDPOINT",
        help=f"router or service endpoint, repeatable (default: {DEFAULT_ENDPOINT}, or the "
        "config file's)",
    )
    parser.add_argument(
        "--config",
        metavar="FILE.json5",
        help="zenoh config file of the client (credentials, TLS; default: none)",
    )
    parser.add_argument(
        "--request", required=True, metavar="FILE|-", help="request JSON file, or - for stdin"
    )
    parser.add_argument("--json", action="store_true", help=json_help)
    parser.add_argument("--prefix", default=DEFAULT_PREFIX, help="key prefix of the service")
    parser.add_argument(
        "--timeout",
        type=float,
        default=DEFAULT_TIMEOUT_S,
        metavar="S",
        help="seconds one attempt waits before asking another worker, besides the time of "
        "the requests queued ahead of it on its worker; also how long a request waits for a "
        "worker to come back when none lives",
    )
    parser.add_argument(
        "--attempts", type=int, default=DEFAULT_ATTEMPTS, help="most workers to ask"
    )
    parser.add_argument(
        "--discovery-timeout",
        type=float,
        default=DISCOVERY_TIMEOUT_S,
        metavar="S",
        help="seconds to wait for a worker to register before saying that none is",
    )
    parser.add_argument(
        "--collision-model",
        metavar="NAME",
        help="collision model of the robot, e.g. meshes for the Panda; sets the request's "
        "collision_model (default: the request's, else the robot's)",
    )
    parser.add_argument(
        "--fixed-joint",
        action="append",
        type=fixed_joint,
        metavar="NAME=VALUE",
        help="fix a joint the robot's model locks at VALUE [rad] or [m], e.g. "
        "panda_finger_joint1=0.04, repeatable; added to the request's fixed_joints "
        "(default: the request's, else neutral)",
    )


def fixed_joint(text: str) -> tuple[str, float]:
    """A ``--fixed-joint NAME=VALUE`` option as its joint name and value.

    Raises:
        argparse.ArgumentTypeError: Not ``NAME=VALUE`` with a number as VALUE.
    """
    name, sep, value = text.partition("=")
    try:
        number = float(value)
    except ValueError:
        number = float("nan")
    if not sep or not name.strip() or not math.isfinite(number):
        raise argparse.ArgumentTypeError(
            f"{text!r}: write NAME=VALUE with a finite number as VALUE [rad] or [m], e.g. "
            "panda_finger_joint1=0.04"
        )
    return name.strip(), number


def robot_options(args: argparse.Namespace) -> dict[str, object]:
    """The request fields that ``--collision-model`` and ``--fixed-joint`` set."""
    options: dict[str, object] = {}
    if getattr(args, "collision_model", None) is not None:
        options["collision_model"] = args.collision_model
    fixed: list[tuple[str, float]] | None = getattr(args, "fixed_joint", None)
    if fixed:
        options["fixed_joints"] = dict(fixed)
    return options


def add_plan_arguments(parser: argparse.ArgumentParser) -> None:
    """The options of ``armplan plan``."""
    add_client_arguments(parser)
    parser.add_argument(
        "--scene",
        metavar="FILE|-",
        help="a MoveIt planning scene (moveit_msgs/PlanningScene, YAML or JSON); the request "
        "file is then a MoveIt motion plan request (moveit_msgs/MotionPlanRequest) and the "
        "answer MoveIt's response (default: none, the request file is armplan's plan request)",
    )
    parser.add_argument(
        "--out",
        type=Path,
        metavar="FILE",
        help="with a planning scene: write MoveIt's response (moveit_msgs/MotionPlanResponse) "
        "as YAML (default: none)",
    )
    parser.add_argument(
        "--view",
        action="store_true",
        help="draw and animate the plan in a meshcat server on 127.0.0.1, print its URL and "
        "serve it until Ctrl-C",
    )
    parser.add_argument(
        "--html",
        type=Path,
        metavar="FILE",
        help="write the plan as a standalone animated HTML page (plays from file://)",
    )
    parser.add_argument(
        "--progress",
        action="store_true",
        help="ask for progress replies and show a progress bar on standard error while the "
        "plan runs (potential and clfcbf plans)",
    )
    parser.add_argument(
        "--save",
        type=Path,
        metavar="FILE",
        help="write a replay bundle: the request (asking for provenance), the reply, the "
        "worker's versions and the hashes of every file the plan read (armplan replay FILE; "
        "default: none)",
    )


def _fmt(value: float | None, unit: str) -> str:
    if value is None:
        return "n/a"
    return f"{value:.4g} {unit}" if unit else f"{value:.4g}"


def format_summary(reply: PlanResponse) -> str:
    """A few lines on a plan: status, reason, numbers, worker, and one line per warning."""
    first, last = reply.tool_path[0], reply.tool_path[-1]
    point = ", ".join
    return "\n".join(
        [
            f"{reply.status.value}: {reply.robot} / {reply.planner}, worker {reply.worker}, "
            f"planned in {reply.planning_time_s:.3f} s",
            f"  {reply.reason}",
            f"  steps {reply.steps}, final distance {_fmt(reply.final_distance, 'm')}, "
            f"min clearance {_fmt(reply.min_clearance, 'm')}, "
            f"goal reached {'yes' if reply.goal_reached else 'no'}",
            *_goal_lines(reply),
            f"  tool ({point(f'{v:.4g}' for v in first if v is not None)}) -> "
            f"({point(f'{v:.4g}' for v in last if v is not None)}) [m]",
            *_viewer_lines(reply),
            *(f"  warning: {warning}" for warning in reply.warnings),
        ]
    )


def _goal_lines(reply: PlanResponse) -> list[str]:
    """The line on a goal's orientation or configuration error and the margin, when they apply."""
    parts = []
    if reply.final_orientation_error is not None:
        parts.append(f"orientation error {_fmt(reply.final_orientation_error, 'rad')}")
    if reply.final_joint_error is not None:
        parts.append(f"joint error {_fmt(reply.final_joint_error, '')}")
    if reply.margin > 0.0:
        parts.append(f"margin {reply.margin:g} m")
    if reply.self_collision:
        parts.append("self-collision on")
    return [f"  {reply.goal_kind} goal: " + ", ".join(parts)] if parts else []


def format_ik(reply: IkResponse) -> str:
    """A few lines on an inverse-kinematics answer: status, reason, configuration, numbers."""
    lines = [
        f"{reply.status}: {reply.robot}, worker {reply.worker}, solved in "
        f"{reply.planning_time_s:.3f} s",
        f"  {reply.reason}",
    ]
    if reply.configuration is not None:
        values = ", ".join(f"{v:.6g}" for v in reply.configuration)
        lines.append(f"  configuration [{values}]")
        lines.append(
            f"  position error {_fmt(reply.position_error, 'm')}, orientation error "
            f"{_fmt(reply.orientation_error, 'rad')}, min clearance "
            f"{_fmt(reply.min_clearance, 'm')} (margin {reply.margin:g} m)"
        )
    lines.append(f"  attempts: {', '.join(a.status for a in reply.attempts)}")
    return "\n".join(lines)


def run_ik(args: argparse.Namespace, stdin: TextIO = sys.stdin, stdout: TextIO = sys.stdout) -> int:
    """Run ``armplan ik``: print the answer (or the reply JSON) and return the exit code.

    Returns:
        :data:`EXIT_OK` for an answer, whatever its status, or the exit codes of
        ``armplan plan``.
    """
    outcome = _request_reply(args, stdin, stdout, PlanClient.ik)
    if isinstance(outcome, int):
        return outcome
    _, reply = outcome
    print(reply.model_dump_json() if args.json else format_ik(reply), file=stdout, flush=True)
    return EXIT_OK


def _viewer_lines(reply: PlanResponse) -> list[str]:
    """The line on the page of a ``"visualize": true`` request, if it was asked."""
    if reply.viewer_url is not None:
        kept = "" if reply.viewer_ttl_s is None else f", kept {reply.viewer_ttl_s:g} s"
        return [f"  viewer: {reply.viewer_url}  (this plan's page on the answering worker{kept})"]
    if reply.viewer_error is not None:
        return [f"  viewer: not drawn: {reply.viewer_error}"]
    return []


def format_error(error: PlanError) -> str:
    """One line on an error reply: code, field and message (which names what is allowed)."""
    where = f" (field {error.field})" if error.field else ""
    return f"error {error.code.value}{where}: {error.detail.message}"


def _read_request(source: str, stdin: TextIO) -> bytes:
    if source == "-":
        return stdin.read().encode()
    return Path(source).read_bytes()


def _show(payload: bytes, reply: PlanResponse, args: argparse.Namespace, out: TextIO) -> int:
    """Show the plan as ``--view`` and ``--html`` ask; the exit code."""
    from armplan.cli.plan_view import ReplyView, show_reply
    from armplan.viewer.meshcat_server import MeshcatServerError
    from planners import PlannerError
    from robots import RobotError
    from service.errors import ServiceError

    try:
        show_reply(ReplyView.create(payload, reply), args.html, args.view, out)
    except (RobotError, PlannerError, ServiceError, MeshcatServerError, OSError, ValueError) as exc:
        print(f"armplan plan: the plan could not be shown: {exc}", file=sys.stderr)
        return EXIT_VIEW_FAILED
    return EXIT_OK


def format_sweep(reply: SweepResponse, out: TextIO) -> None:
    """Write a sweep as a table, one row per cell, with a line of status counts.

    Starts and goals are numbered from 1 (start 1-5, g1/g2), as in the demo table and the
    figures; the reply's ``start`` and ``goal`` indices count from 0.

    Args:
        reply: The sweep.
        out: Where to write.
    """
    from rich import box  # the tables' library loads when a table is printed
    from rich.console import Console
    from rich.table import Table

    table = Table(
        title=f"sweep: {reply.robot} in {reply.world}, {len(reply.cells)} plans, worker "
        f"{reply.worker}, planned in {reply.planning_time_s:.3f} s",
        box=box.SIMPLE,
        pad_edge=False,
    )
    for name in ("planner", "shape", "α", "ε", "start", "goal", "status", "steps"):
        table.add_column(name, justify="right" if name in ("α", "ε", "steps") else "left")
    for name in ("final dist [m]", "min clear [m]", "reached"):
        table.add_column(name, justify="right")
    for c in reply.cells:
        table.add_row(
            c.planner,
            c.shape,
            f"{c.repulsive_weight:g}",
            f"{c.epsilon:g}",
            str(c.start + 1),
            f"g{c.goal + 1}",
            c.status.value,
            str(c.steps),
            _fmt(c.final_distance, ""),
            _fmt(c.min_clearance, ""),
            "yes" if c.goal_reached else "no",
        )
    counts = Counter(c.status.value for c in reply.cells)
    reached = sum(c.goal_reached for c in reply.cells)
    # Rendered to text first: rich answers a closed pipe with SystemExit(1) of its own, where
    # armplan's main ends quietly with 141 on the BrokenPipeError of a plain write.
    buffer = io.StringIO()
    console = Console(file=buffer, width=120, no_color=True, soft_wrap=True)
    console.print(table)
    console.print(
        ", ".join(f"{n} {status}" for status, n in sorted(counts.items()))
        + f"; goal reached in {reached} of {len(reply.cells)}"
    )
    out.write(buffer.getvalue())
    out.flush()


R = TypeVar("R", PlanResponse, SweepResponse, IkResponse, MoveItPlanReply)
"""A reply of ``armplan plan``, ``armplan sweep`` or ``armplan ik``."""


def _request_reply(
    args: argparse.Namespace,
    stdin: TextIO,
    stdout: TextIO,
    send: Callable[[PlanClient, bytes], R],
) -> tuple[bytes, R] | int:
    """Read the request, send it with ``send`` and report a failure.

    Returns:
        The request payload and the reply, or the exit code of a failure (already reported).
    """
    command = f"armplan {args.command}"
    try:
        payload = _asking(_read_request(args.request, stdin), robot_options(args))
    except OSError as exc:
        print(f"{command}: cannot read the request: {exc}", file=sys.stderr)
        return EXIT_USAGE
    outcome = _with_client(args, stdout, lambda client: send(client, payload))
    return outcome if isinstance(outcome, int) else (payload, outcome)


def _with_client(
    args: argparse.Namespace, stdout: TextIO, call: Callable[[PlanClient], R]
) -> R | int:
    """``call`` a client of the service as the options say, and report a failure.

    Returns:
        What ``call`` returned, or the exit code of a failure (already reported).
    """
    command = f"armplan {args.command}"
    client = PlanClient(
        tuple(args.connect or ()),
        config_file=args.config,
        prefix=args.prefix,
        timeout=args.timeout,
        attempts=args.attempts,
        discovery_timeout=args.discovery_timeout,
    )
    try:
        with client:
            return call(client)
    except PlanError as exc:
        if args.json:
            print(ErrorReply(error=exc.detail, worker=exc.worker).model_dump_json(), file=stdout)
        else:
            print(format_error(exc), file=stdout)
        return EXIT_ERROR_REPLY
    except ServiceUnavailableError as exc:
        print(f"{command}: {exc}", file=sys.stderr)
        return EXIT_UNAVAILABLE
    except ConfigFileError as exc:
        print(f"{command}: {exc}", file=sys.stderr)
        return EXIT_USAGE
    except ClientError as exc:
        print(f"{command}: {exc}", file=sys.stderr)
        return EXIT_ERROR_REPLY
    except KeyboardInterrupt:
        print(f"{command}: interrupted; the worker was told to cancel the request", file=sys.stderr)
        return EXIT_INTERRUPTED


def run_sweep(
    args: argparse.Namespace, stdin: TextIO = sys.stdin, stdout: TextIO = sys.stdout
) -> int:
    """Run ``armplan sweep``: print a table (or the reply JSON) and return the exit code.

    Returns:
        :data:`EXIT_OK`, :data:`EXIT_ERROR_REPLY`, :data:`EXIT_USAGE` or
        :data:`EXIT_UNAVAILABLE`, as ``armplan plan``.
    """
    outcome = _request_reply(args, stdin, stdout, PlanClient.sweep)
    if isinstance(outcome, int):
        return outcome
    _, reply = outcome
    if args.json:
        print(reply.model_dump_json(), file=stdout, flush=True)
    else:
        format_sweep(reply, stdout)
    return EXIT_OK


def _asking(payload: bytes, asked: Mapping[str, object]) -> bytes:
    """The request of ``payload`` with the ``asked`` fields set.

    An asked object is merged into the request's object of that field (``fixed_joints``), its
    entries first. Unchanged if nothing is asked, or if the payload is not a JSON object (the
    service's error reply then says why).
    """
    if not asked:
        return payload
    try:
        request = json.loads(payload)
    except ValueError:
        return payload
    if not isinstance(request, dict):
        return payload
    merged = {
        name: {**request[name], **value}
        if isinstance(value, dict) and isinstance(request.get(name), dict)
        else value
        for name, value in asked.items()
    }
    return json.dumps({**request, **merged}).encode()


def _plan_showing_progress(client: PlanClient, payload: bytes) -> PlanResponse:
    """``client.plan``, with a progress bar on standard error fed by the progress replies."""
    from rich.console import Console
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

    columns = (
        TextColumn("planning"),
        BarColumn(),
        MofNCompleteColumn(),
        TextColumn("{task.fields[state]}"),
        TimeElapsedColumn(),
    )
    with Progress(*columns, console=Console(stderr=True), transient=True) as bar:
        task = bar.add_task("plan", total=None, state="")

        def show(reply: ProgressReply) -> None:
            clearance = "n/a" if reply.min_clearance is None else f"{reply.min_clearance:.3g} m"
            bar.update(
                task,
                completed=reply.step + 1,
                total=reply.nb_steps,
                state=f"{reply.distance_to_goal:.3g} m to go, clearance {clearance}",
            )

        return client.plan(payload, on_progress=show)


def run_plan(
    args: argparse.Namespace, stdin: TextIO = sys.stdin, stdout: TextIO = sys.stdout
) -> int:
    """Run ``armplan plan``: print a summary (or the reply JSON) and return the exit code.

    With ``--html`` the plan is also written as a page; with ``--view`` it is served in meshcat
    until Ctrl-C or ``SIGTERM``.

    Returns:
        :data:`EXIT_OK`, :data:`EXIT_ERROR_REPLY`, :data:`EXIT_USAGE`,
        :data:`EXIT_UNAVAILABLE` or :data:`EXIT_VIEW_FAILED`.
    """
    if getattr(args, "scene", None) is not None:
        return run_moveit(args, stdin, stdout)
    html: Path | None = args.html
    save: Path | None = getattr(args, "save", None)
    for flag, path in (("--html", html), ("--save", save)):
        if path is not None and not path.parent.is_dir():
            print(f"armplan plan: {flag} {path}: no folder {path.parent}", file=sys.stderr)
            return EXIT_USAGE
    asked: dict[str, object] = {"provenance": True} if save is not None else {}
    if getattr(args, "progress", False):
        asked["progress"] = True

    def send(client: PlanClient, payload: bytes) -> PlanResponse:
        if "progress" in asked:
            return _plan_showing_progress(client, _asking(payload, asked))
        return client.plan(_asking(payload, asked))

    outcome = _request_reply(args, stdin, stdout, send)
    if isinstance(outcome, int):
        return outcome
    payload, reply = outcome
    print(reply.model_dump_json() if args.json else format_summary(reply), file=stdout, flush=True)
    if save is not None:
        from armplan.replay import save_bundle

        save_bundle(save, json.loads(_asking(payload, asked)), reply)
        print(f"  saved the replay bundle {save}", file=sys.stderr if args.json else stdout)
    if html is None and not args.view:
        return EXIT_OK
    return _show(payload, reply, args, sys.stderr if args.json else stdout)


def run_moveit(
    args: argparse.Namespace, stdin: TextIO = sys.stdin, stdout: TextIO = sys.stdout
) -> int:
    """Run ``armplan plan --scene FILE --request FILE``: a MoveIt problem.

    Prints a summary (or the reply JSON) and, with ``--out``, writes MoveIt's response.

    Returns:
        :data:`EXIT_OK`, :data:`EXIT_ERROR_REPLY`, :data:`EXIT_USAGE` or
        :data:`EXIT_UNAVAILABLE`.
    """
    from armplan.cli.moveit_plan import MessageFileError, format_moveit, plan_moveit, write_response

    out: Path | None = getattr(args, "out", None)
    if out is not None and not out.parent.is_dir():
        print(f"armplan plan: --out {out}: no folder {out.parent}", file=sys.stderr)
        return EXIT_USAGE
    for flag in ("view", "html", "save", "progress", "fixed_joint"):
        if getattr(args, flag, None):
            option = "--" + flag.replace("_", "-")
            print(f"armplan plan: {option} does not go with --scene", file=sys.stderr)
            return EXIT_USAGE
    try:
        outcome = _with_client(args, stdout, lambda client: plan_moveit(client, args, stdin))
    except (OSError, MessageFileError) as exc:
        print(f"armplan plan: cannot read the MoveIt messages: {exc}", file=sys.stderr)
        return EXIT_USAGE
    if isinstance(outcome, int):
        return outcome
    print(outcome.model_dump_json() if args.json else format_moveit(outcome), file=stdout)
    if out is not None:
        try:
            write_response(out, outcome)
        except OSError as exc:
            print(f"armplan plan: --out {out}: {exc}", file=sys.stderr)
            return EXIT_USAGE
        print(f"  wrote {out}", file=sys.stderr if args.json else stdout, flush=True)
    return EXIT_OK
