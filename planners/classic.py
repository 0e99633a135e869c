"""The classic sphere-world scenarios: parameter sets of the classic report, as data."""

from __future__ import annotations

from dataclasses import dataclass

import robots
from planners.clfcbf import ClfCbfPlanner
from planners.gradient import GradientPlanner
from planners.params import ClfCbfParams, DescentParams, PotentialParams
from planners.potentials import Shape
from planners.problem import Problem
from planners.result import PlanResult
from planners.world import World, load_world


@dataclass(frozen=True)
class Scenario:
    """One classic run: a robot, a planner, a start and a goal of the sphere world.

    Attributes:
        robot: Robot name.
        planner: ``potential`` or ``clfcbf``.
        start: Index into the world's starts (point) or theta starts (two-link).
        goal: Index into the world's goals.
        potential: Potential parameters.
        descent: Loop parameters.
        clfcbf: QP weights (CLF-CBF only).
    """

    robot: str
    planner: str
    start: int
    goal: int
    potential: PotentialParams
    descent: DescentParams
    clfcbf: ClfCbfParams | None = None

    def problem(self, world: World, robot: robots.Robot) -> Problem:
        """The problem of this scenario in ``world`` for ``robot``."""
        starts = world.theta_starts if self.robot == "two_link" else world.starts[:, :2]
        return Problem.create(
            robot, world, starts[self.start], world.goals[self.goal, :2], self.potential
        )

    def run(self, world: World, robot: robots.Robot) -> PlanResult:
        """Plan this scenario in-process."""
        if self.planner == ClfCbfPlanner.name:
            return ClfCbfPlanner(self.descent, self.clfcbf).plan(self.problem(world, robot))
        return GradientPlanner(self.descent).plan(self.problem(world, robot))


POINT_GRADIENT = (
    PotentialParams(Shape.QUADRATIC, 0.1),
    DescentParams(epsilon=0.01, nb_steps=1000),
)
"""Point robot, gradient planner: quadratic, α = 0.1, ε = 0.01."""
POINT_CLFCBF = (PotentialParams(Shape.QUADRATIC, 1.0), DescentParams(epsilon=0.5, nb_steps=20))
"""Point robot, CLF-CBF: quadratic, α = 1, ε = 0.5, 20 steps."""
ARM_GRADIENT = (
    PotentialParams(Shape.QUADRATIC, 0.005),
    DescentParams(epsilon=0.0005, nb_steps=5000),
)
"""Two-link arm, gradient planner, goal g2: quadratic, α = 0.005, ε = 0.0005."""


def demo_scenarios(world: World | None = None) -> list[Scenario]:
    """The scenarios of ``armplan demo``.

    The point robot with both planners from every start to both goals, and the two-link arm
    from its five starts to g2.
    """
    w = world or load_world("sphereworld")
    out: list[Scenario] = []
    for planner, (pot, desc) in (("potential", POINT_GRADIENT), ("clfcbf", POINT_CLFCBF)):
        out += [
            Scenario("point", planner, s, g, pot, desc)
            for g in range(len(w.goals))
            for s in range(len(w.starts))
        ]
    out += [
        Scenario("two_link", "potential", s, 1, *ARM_GRADIENT) for s in range(len(w.theta_starts))
    ]
    return out
