"""A planning problem: robot, world, start, goal and potential, validated once."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from planners.exceptions import NoCollisionBodiesError
from planners.params import PotentialParams
from planners.potentials import Attractive, Repulsive, Total
from planners.protection import BodyProtection, Protect, Protection, ToolProtection
from planners.world import World
from robots import Robot

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class Problem:
    """What to plan: from a start configuration to a tool goal among obstacles.

    Attributes:
        robot: The robot (owns model, data and geometry).
        world: The obstacles.
        start: Start configuration, shape (nq,).
        goal: Tool goal, shape (3,) [m] (z = 0 for planar robots).
        potential: Shape and weights of the total potential.
        protect: ``tool`` keeps the tool point clear (the classic behaviour), ``body`` every
            collision body of the robot.

    Raises:
        UnknownChoiceError: ``protect`` is not ``tool`` or ``body``.
        NoCollisionBodiesError: ``protect`` is ``body`` and the robot has no collision
            geometry (it would keep nothing clear).
    """

    robot: Robot
    world: World
    start: FloatArray
    goal: FloatArray
    potential: PotentialParams
    protect: Protect = Protect.TOOL

    def __post_init__(self) -> None:
        object.__setattr__(self, "protect", Protect.parse(self.protect))
        if self.protect is Protect.BODY and self.robot.collision_model.ngeoms == 0:
            raise NoCollisionBodiesError(self.robot.name, [Protect.TOOL.value])
        protection: Protection = (
            BodyProtection(self.robot, self.world)
            if self.protect is Protect.BODY
            else ToolProtection(self.world)
        )
        object.__setattr__(self, "_protection", protection)

    @property
    def protection(self) -> Protection:
        """The barrier rows of this problem, built once."""
        found: Protection = self.__dict__["_protection"]
        return found

    @classmethod
    def create(
        cls,
        robot: Robot,
        world: World,
        start: ArrayLike,
        goal: ArrayLike,
        potential: PotentialParams | None = None,
        protect: Protect | str | None = None,
    ) -> Problem:
        """A validated problem.

        Args:
            robot: The robot.
            world: The obstacles.
            start: One value per joint.
            goal: ``robot.task_dim`` values [m].
            potential: Potential parameters; the defaults if omitted.
            protect: ``tool`` or ``body``; the robot's ``default_protect`` if omitted
                (``tool`` for planar robots and robots without collision geometry, ``body``
                for spatial arms).

        Raises:
            UnknownChoiceError: ``protect`` is not ``tool`` or ``body``.
            NoCollisionBodiesError: ``protect`` is ``body`` and the robot has no collision
                geometry.
            robots.ConfigurationError: ``start`` or ``goal`` has the wrong size, a non-finite
                value, or ``start`` is outside the joint limits.
        """
        q0 = robot.check_configuration(start, "start")
        g = robot.task_point(goal, "goal")
        q0.setflags(write=False)
        g.setflags(write=False)
        choice = Protect.parse(protect if protect is not None else robot.default_protect)
        return cls(robot, world, q0, g, potential or PotentialParams(), choice)

    def total_potential(self) -> Total:
        """The total potential ``U_attr + α Σ U_rep`` of this problem."""
        return Total(
            Attractive(self.goal, self.potential.shape),
            Repulsive(self.world),
            self.potential.repulsive_weight,
        )
