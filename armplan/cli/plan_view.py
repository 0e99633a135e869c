"""Showing a plan reply: a live meshcat scene on 127.0.0.1 and/or a standalone HTML page.

The robot is loaded locally: by name (:func:`robots.load`), or a URDF robot from the same path
(:func:`robots.load_urdf`, so the file must be there too). The world is built from the request
exactly as the service builds it (:func:`service.planning.build_world`), so that the view
shows what was planned.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import TextIO

import numpy as np
from numpy.typing import NDArray

import planners
import robots
from armplan.viewer.meshcat_server import MeshcatServer, wait_for_interrupt
from armplan.viewer.motion import TimedMotion
from armplan.viewer.scene import draw_plan, export_html, finite_prefix
from service.planning import build_world, parse_request
from service.protocol import PlanResponse, RobotRequest

FloatArray = NDArray[np.float64]


def local_robot(request: RobotRequest) -> robots.Robot:
    """The robot of a request, loaded here: by name, or from its URDF file.

    The request's ``collision_model`` and ``fixed_joints`` are those of the robot loaded.

    Raises:
        robots.RobotError: No such robot, or its URDF cannot be loaded here (or the options
            are not the robot's).
    """
    spec = request.robot
    if isinstance(spec, str):
        return robots.load(
            spec, collision_model=request.collision_model, fixed_joints=request.fixed_joints
        )
    return robots.load_urdf(
        spec.urdf,
        spec.tool_frame,
        spec.package_dirs,
        locked_joints=spec.locked_joints,
        fixed_joints=request.fixed_joints,
        collision_model=request.collision_model,
        task_dim=spec.task_dim,
        name=spec.name,
    )


@dataclass(frozen=True)
class ReplyView:
    """A plan reply with what it takes to draw it.

    Attributes:
        robot: The robot, loaded locally.
        world: The request's world.
        goal: Tool goal, shape (3,) [m].
        path: Configurations, (K, nq): the reply's path up to its last finite point.
        tool_path: Tool positions, (K, task_dim) [m].
        timed: The reply's trajectory, which the animation then follows at its own time.
    """

    robot: robots.Robot
    world: planners.World
    goal: FloatArray
    path: FloatArray
    tool_path: FloatArray
    timed: TimedMotion | None = None

    @classmethod
    def create(cls, payload: bytes, reply: PlanResponse) -> ReplyView:
        """The view of ``reply``, the service's answer to the request ``payload``.

        Args:
            payload: The request's JSON, as sent.
            reply: The plan.

        Raises:
            robots.RobotError: The robot cannot be loaded here.
            planners.PlannerError: The world cannot be built here.
            service.errors.ServiceError: The request does not parse here.
            ValueError: The request does not validate here, or the plan has no finite point.
        """
        request = parse_request(payload)
        robot = local_robot(request)
        world = build_world(request.world)
        target = request.target(robot)
        given = target.position
        goal = given if given is not None else robot.tool_position(request.start)
        path, tool_path = finite_prefix(reply.array("path"), reply.array("tool_path"))
        timed = None
        if reply.trajectory is not None and reply.trajectory.points:
            points = reply.trajectory.points
            timed = TimedMotion(
                np.array([p.time_from_start for p in points]),
                np.array([p.positions for p in points]),
            )
        return cls(robot, world, goal, path, tool_path, timed)


def show_reply(view: ReplyView, html: Path | None, live: bool, out: TextIO) -> None:
    """Write the page and/or serve the scene until Ctrl-C or ``SIGTERM``.

    Args:
        view: What to draw.
        html: Where to write a standalone animated page (it plays from ``file://``), or
            ``None``.
        live: Start a meshcat server on 127.0.0.1, draw and animate the plan, write its URL
            and wait for Ctrl-C or ``SIGTERM``; the server is stopped on the way out.
        out: Where the written file and the URL are reported.

    Raises:
        MeshcatServerError: The meshcat server did not start or answer.
        OSError: The page could not be written.
    """
    drawn = (view.robot, view.world, view.goal, view.path, view.tool_path)
    if not live:
        if html is not None:
            out.write(f"wrote {export_html(html, *drawn, timed=view.timed)}\n")
        return
    with MeshcatServer() as server:
        if html is not None:
            out.write(f"wrote {export_html(html, *drawn, server=server, timed=view.timed)}\n")
        else:
            draw_plan(server.visualizer, *drawn, timed=view.timed)

        def announce() -> None:
            out.write(f"meshcat: {server.url}  (Ctrl-C to stop)\n")
            out.flush()

        wait_for_interrupt(server, on_ready=announce)
        out.write("stopping the meshcat server\n")
