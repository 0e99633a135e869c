"""``armplan plan --scene scene.yaml --request request.yaml``: a MoveIt problem, planned.

The two files are a ``moveit_msgs/PlanningScene`` and a ``moveit_msgs/MotionPlanRequest`` as
YAML (as robowflex and MotionBenchMaker write them) or JSON; the answer is printed as a
summary (or as the reply's JSON) and, with ``--out``, MoveIt's ``MotionPlanResponse`` is
written in the same YAML style.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any, Final, TextIO

import yaml

from armplan.moveit.yaml_text import SAFE_LOADER
from clients.plan_client import PlanClient
from service.moveit_protocol import MoveItPlanReply

SAFE_DUMPER: Final = getattr(yaml, "CSafeDumper", yaml.SafeDumper)
"""PyYAML's safe dumper, libyaml's when PyYAML was built with it."""


class MessageFileError(ValueError):
    """A scene or request file that is not YAML (or JSON) of a mapping."""


def read_message(path: str, what: str, stdin: TextIO) -> dict[str, Any]:
    """A MoveIt message from a YAML or JSON file (``-``: standard input).

    Raises:
        OSError: The file cannot be read.
        MessageFileError: Not YAML of a mapping.
    """
    text = stdin.read() if path == "-" else Path(path).read_text()
    try:
        data = yaml.load(text, Loader=SAFE_LOADER)
    except yaml.YAMLError as exc:
        raise MessageFileError(f"the {what} {path} is not valid YAML: {exc}") from exc
    if not isinstance(data, dict):
        raise MessageFileError(f"the {what} {path} must be a YAML mapping of fields")
    return data


def response_yaml(reply: MoveItPlanReply) -> str:
    """MoveIt's response as YAML in robowflex's style: lists of numbers on one line."""
    data = reply.motion_plan_response.model_dump(mode="json")
    out: str = yaml.dump(data, Dumper=SAFE_DUMPER, sort_keys=False, default_flow_style=None)
    return out


def format_moveit(reply: MoveItPlanReply) -> str:
    """A few lines on a MoveIt answer: its code, trajectory, the native outcome, warnings."""
    response, native = reply.motion_plan_response, reply.armplan
    points = response.trajectory.joint_trajectory.points
    duration = 0.0
    if points:
        last = points[-1].time_from_start
        duration = last.sec + last.nanosec * 1e-9
    clearance = "n/a" if native.clearance is None else f"{native.clearance:.4g} m"
    return "\n".join(
        [
            f"{native.error_name} (error_code {response.error_code.val}): group "
            f"{response.group_name}, {len(points)} trajectory points over {duration:.3f} s, "
            f"planned in {response.planning_time:.3f} s by worker {native.worker}",
            f"  armplan: {native.status}, planner {native.planner_used or 'n/a'}, "
            f"min clearance {clearance}, {native.attempts} plan(s)",
            f"  {native.reason}",
            *(f"  warning: {warning}" for warning in native.warnings),
        ]
    )


def plan_moveit(
    client: PlanClient,
    args: argparse.Namespace,
    stdin: TextIO = sys.stdin,
) -> MoveItPlanReply:
    """Read ``--scene`` and ``--request`` and ask the ``moveit/plan`` key.

    Raises:
        OSError: A file cannot be read.
        MessageFileError: A file is not YAML of a mapping.
        clients.errors.ClientError: As :meth:`PlanClient.moveit_plan`.
    """
    scene = read_message(args.scene, "planning scene", stdin)
    request = read_message(args.request, "motion plan request", stdin)
    options: dict[str, Any] = {}
    if getattr(args, "collision_model", None) is not None:
        options["collision_model"] = args.collision_model
    return client.moveit_plan(scene, request, options=options)


def write_response(path: Path, reply: MoveItPlanReply) -> None:
    """Write MoveIt's response to ``path`` as YAML.

    Raises:
        OSError: The file cannot be written.
    """
    path.write_text(response_yaml(reply))
