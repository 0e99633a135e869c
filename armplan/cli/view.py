"""``armplan view``: plan in-process and show the plan in meshcat, or write it as an HTML page."""

from __future__ import annotations

import argparse
import sys
from dataclasses import dataclass, replace
from pathlib import Path
from typing import TextIO

import robots
from armplan.viewer.meshcat_server import MeshcatServer, MeshcatServerError, wait_for_interrupt
from armplan.viewer.scene import draw_plan, export_html
from planners.classic import ARM_GRADIENT, POINT_CLFCBF, POINT_GRADIENT
from planners.clfcbf import ClfCbfPlanner
from planners.escape import prepend
from planners.exceptions import PlannerError, UnknownChoiceError
from planners.gradient import GradientPlanner
from planners.params import (
    GRADIENT_DEFAULTS,
    SPATIAL_CLFCBF_DEFAULTS,
    DescentParams,
    PotentialParams,
)
from planners.potentials import Shape
from planners.problem import Problem
from planners.result import PlanResult
from planners.world import World, load_world
from service.errors import StartInCollisionError, StartInMarginError
from service.planning import check_start, goal_warnings, way_out

DEFAULTS: dict[tuple[str, str], tuple[PotentialParams, DescentParams]] = {
    ("point", GradientPlanner.name): POINT_GRADIENT,
    ("point", ClfCbfPlanner.name): POINT_CLFCBF,
    ("two_link", GradientPlanner.name): ARM_GRADIENT,
    ("two_link", ClfCbfPlanner.name): POINT_CLFCBF,
    **{
        (arm, planner): (PotentialParams(), descent)
        for arm in ("panda", "ur5")
        for planner, descent in (
            (GradientPlanner.name, GRADIENT_DEFAULTS),
            (ClfCbfPlanner.name, SPATIAL_CLFCBF_DEFAULTS),
        )
    },
}
"""Parameters per (robot, planner) when none are given: the classic ones for the planar robots,
the service's defaults for the spatial arms."""
PLANNER_NAMES = (GradientPlanner.name, ClfCbfPlanner.name)
"""Planners that ``armplan view`` runs."""


@dataclass(frozen=True)
class ViewRequest:
    """What ``armplan view`` plans and shows.

    Attributes:
        robot: Robot name.
        planner: ``potential`` or ``clfcbf``.
        start: Start configuration.
        goal: Tool goal [m].
        world: Shipped world name.
        potential: Potential parameters.
        descent: Descent parameters.
    """

    robot: str
    planner: str
    start: tuple[float, ...]
    goal: tuple[float, ...]
    world: str = "sphereworld"
    potential: PotentialParams | None = None
    descent: DescentParams | None = None

    def __post_init__(self) -> None:
        if self.robot not in robots.names():
            raise robots.UnknownRobotError(self.robot, robots.names())
        if self.planner not in PLANNER_NAMES:
            raise UnknownChoiceError("planner", self.planner, list(PLANNER_NAMES))

    def parameters(self) -> tuple[PotentialParams, DescentParams]:
        """The given parameters, the classic ones for this robot and planner otherwise."""
        pot, desc = DEFAULTS[(self.robot, self.planner)]
        return self.potential or pot, self.descent or desc


@dataclass(frozen=True)
class PlannedView:
    """A request planned in-process, ready to draw.

    Attributes:
        robot: The loaded robot.
        world: The loaded world.
        problem: The validated problem.
        result: The plan.
    """

    robot: robots.Robot
    world: World
    problem: Problem
    result: PlanResult


def plan_request(request: ViewRequest) -> PlannedView:
    """Load the robot and world, check the start as the service does, and plan.

    Raises:
        robots.RobotError: Unknown robot, or a start/goal of the wrong size or out of limits.
        planners.PlannerError: Unknown world or planner, or invalid parameters.
        service.errors.StartInCollisionError: The start touches or is inside an obstacle
            (:func:`service.planning.check_start`); nothing is planned.
        service.errors.StartInMarginError: The start is inside the margin with no way out.
    """
    robot = robots.load(request.robot)
    world = load_world(request.world)
    pot, desc = request.parameters()
    problem = Problem.create(robot, world, request.start, request.goal, pot)
    escape = way_out(problem, check_start(problem))
    planner = (
        ClfCbfPlanner(desc) if request.planner == ClfCbfPlanner.name else GradientPlanner(desc)
    )
    if escape is None:
        return PlannedView(robot, world, problem, planner.plan(problem))
    planned = planner.plan(problem.with_start(escape.end))
    return PlannedView(robot, world, problem, prepend(escape, planned, problem))


def request_from_args(
    robot: str,
    planner: str,
    start: list[float],
    goal: list[float],
    world: str,
    shape: str | None = None,
    alpha: float | None = None,
    epsilon: float | None = None,
    steps: int | None = None,
) -> ViewRequest:
    """A request from command-line values, overriding the classic parameters given."""
    base = ViewRequest(robot, planner, tuple(start), tuple(goal), world)
    pot, desc = base.parameters()
    if shape is not None or alpha is not None:
        pot = PotentialParams(
            Shape.parse(shape) if shape is not None else pot.shape,
            alpha if alpha is not None else pot.repulsive_weight,
        )
    if epsilon is not None:
        desc = replace(desc, epsilon=epsilon)
    if steps is not None:
        desc = replace(desc, nb_steps=steps)
    return replace(base, potential=pot, descent=desc)


def run_view(
    request: ViewRequest, html: Path | None, serve: bool, out: TextIO, wait: bool = True
) -> PlannedView:
    """Plan, print its summary, then write the HTML page and/or serve the scene.

    Args:
        request: What to plan.
        html: Where to write a standalone page, or ``None``.
        serve: Start a meshcat server, draw the plan, print its URL and wait for Ctrl-C (or
            ``SIGTERM``); the server is stopped on the way out.
        out: Where the summary (with one ``warning:`` line per reason the goal cannot be
            reached, :func:`service.planning.goal_warnings`) and URL are written.
        wait: Wait for Ctrl-C after serving (``False`` returns at once, stopping the server).

    Returns:
        The planned view.

    Raises:
        service.errors.StartInCollisionError: The start touches or is inside an obstacle;
            nothing is planned, written or served.
    """
    view = plan_request(request)
    res = view.result
    out.write(
        f"{request.robot} / {request.planner}: {res.status.value} after {res.steps} steps, "
        f"{res.final_distance:.4g} m from the goal — {res.reason}\n"
    )
    for warning in goal_warnings(view.problem):
        out.write(f"  warning: {warning}\n")
    if html is not None:
        written = export_html(html, view.robot, view.world, view.problem.goal, res)
        out.write(f"wrote {written}\n")
    if serve:
        with MeshcatServer() as server:
            draw_plan(server.visualizer, view.robot, view.world, view.problem.goal, res)

            def announce() -> None:
                out.write(f"meshcat: {server.url}  (Ctrl-C to stop)\n")
                out.flush()

            if wait:
                wait_for_interrupt(server, on_ready=announce)
                out.write("stopping the meshcat server\n")
            else:
                announce()
    return view


def run_view_command(args: argparse.Namespace, out: TextIO) -> int:
    """``armplan view`` from parsed arguments: plan, then show as ``--html`` and ``--view`` ask.

    With neither option the plan's summary is printed, with a line naming the two options,
    and the command ends.

    Returns:
        The process exit code: 0; 1 with the service's ``start_in_collision`` message on
        standard error when the start touches or is inside an obstacle (nothing is written);
        2 with a message on standard error when the request is invalid or the page or server
        could not be made.
    """
    try:
        request = request_from_args(
            args.robot,
            args.planner,
            args.start,
            args.goal,
            args.world,
            args.shape,
            args.alpha,
            args.epsilon,
            args.steps,
        )
        run_view(request, args.html, serve=args.view, out=out)
    except (StartInCollisionError, StartInMarginError) as exc:
        sys.stderr.write(f"armplan view: error {exc.code.value} (field {exc.field}): {exc}\n")
        return 1
    except (robots.RobotError, PlannerError, MeshcatServerError, OSError) as exc:
        sys.stderr.write(f"armplan view: {exc}\n")
        return 2
    if args.html is None and not args.view:
        out.write(
            "not shown: add --view to serve it in meshcat (until Ctrl-C) or --html FILE to "
            "write a page\n"
        )
    return 0
