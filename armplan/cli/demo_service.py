"""``armplan demo`` over zenoh: start the service, plan every classic scenario through the client.

The service runs with its embedded default (a peer on ``tcp/127.0.0.1:7447``, multicast
scouting off); if that port is taken, on a free loopback port instead.
"""

from __future__ import annotations

from typing import Final

from rich.console import Console

import robots
from armplan.cli.demo import print_table
from clients import PlanClient
from planners import ClfCbfParams, World, load_world
from planners.classic import Scenario, demo_scenarios
from service.ports import free_port, port_is_free, tcp_endpoint
from service.protocol import PlanRequest, PlanResponse, PotentialSpec
from service.server import Service, ServiceOptions
from service.session import SessionSettings

DEMO_PORT: Final = 7447
"""Loopback port the demo's service listens on when it is free."""
DEMO_WORLD: Final = "sphereworld"
"""The shipped world of the classic scenarios."""


def demo_endpoint(preferred: int = DEMO_PORT) -> str:
    """``tcp/127.0.0.1:<preferred>``, or a free loopback port if ``preferred`` is taken."""
    return tcp_endpoint(preferred if port_is_free(preferred) else free_port())


def scenario_request(scenario: Scenario, world: World, robot: robots.Robot) -> PlanRequest:
    """The plan request of a classic scenario (same start, goal and parameters)."""
    problem = scenario.problem(world, robot)
    clfcbf = scenario.clfcbf or ClfCbfParams()
    return PlanRequest(
        robot=scenario.robot,
        planner="clfcbf" if scenario.planner == "clfcbf" else "potential",
        start=problem.start.tolist(),
        goal=problem.goal[: robot.task_dim].tolist(),
        world=DEMO_WORLD,
        potential=PotentialSpec(
            shape="conic" if scenario.potential.shape.value == "conic" else "quadratic",
            repulsive_weight=scenario.potential.repulsive_weight,
        ),
        epsilon=scenario.descent.epsilon,
        nb_steps=scenario.descent.nb_steps,
        tolerance=scenario.descent.tolerance,
        goal_tolerance=scenario.descent.goal_tolerance,
        c_v=clfcbf.c_v,
        c_h=clfcbf.c_h,
        m=clfcbf.m,
        velocity_bound=(
            list(clfcbf.velocity_bound)
            if isinstance(clfcbf.velocity_bound, tuple)
            else clfcbf.velocity_bound
        ),
        joint_limits=clfcbf.joint_limits,
    )


def plan_scenarios(client: PlanClient) -> list[tuple[Scenario, PlanResponse]]:
    """Every demo scenario, planned by the service behind ``client``."""
    world = load_world(DEMO_WORLD)
    scenarios = demo_scenarios(world)
    loaded = {name: robots.load(name) for name in sorted({sc.robot for sc in scenarios})}
    return [(sc, client.plan(scenario_request(sc, world, loaded[sc.robot]))) for sc in scenarios]


def run_service_demo(
    console: Console | None = None, endpoint: str | None = None, workers: int = 1
) -> list[tuple[Scenario, PlanResponse]]:
    """Start the service, plan the demo scenarios over zenoh and print the demo table.

    Args:
        console: Where to print; standard output if omitted.
        endpoint: Where the service listens; :func:`demo_endpoint` if omitted.
        workers: Planner processes of the service.

    Returns:
        Each scenario with the service's reply.
    """
    where = endpoint or demo_endpoint()
    options = ServiceOptions(
        SessionSettings.for_service(listen=(where,)), workers=workers, log_level="WARNING"
    )
    with Service(options), PlanClient(where) as client:
        client.workers(workers, timeout=10.0)
        rows = plan_scenarios(client)
    print_table(rows, console)
    return rows
