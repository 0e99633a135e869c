"""A planning problem: robot, world, start, goal and potential, validated once."""

from __future__ import annotations

import copy
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from armplan.goals import Goal, GoalKind
from planners.params import PotentialParams
from planners.potentials import Attractive, Repulsive, Total
from planners.protection import Protect, Protection, check_margin, protection_for
from planners.world import World
from robots import Robot

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class Problem:
    """What to plan: from a start configuration to a goal among obstacles.

    Attributes:
        robot: The robot (owns model, data and geometry).
        world: The obstacles.
        start: Start configuration, shape (nq,).
        goal: Tool goal position, shape (3,) [m] (z = 0 for planar robots): the target's
            position, the tool position of a configuration goal, or for an orientation goal
            the start's tool position.
        potential: Shape and weights of the total potential.
        protect: ``tool`` keeps the tool point clear (the classic behaviour), ``body`` every
            collision body of the robot.
        target: The goal itself (position, pose, orientation or configuration); the
            position ``goal`` of the robot's tool frame if ``None``.
        margin: Clearance margin [m]: the barriers keep ``d − margin ≥ 0``.
        self_collision: Keep the robot's own bodies apart (whole-body protection only).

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
    target: Goal | None = None
    margin: float = 0.0
    self_collision: bool = False

    def __post_init__(self) -> None:
        object.__setattr__(self, "protect", Protect.parse(self.protect))
        object.__setattr__(self, "margin", check_margin(self.margin))
        if self.target is None:
            object.__setattr__(
                self,
                "target",
                Goal(GoalKind.POSITION, self.robot.tool_frame, self.robot.tool_frame_id, self.goal),
            )
        body = self.protect is Protect.BODY
        protection = protection_for(
            self.robot, self.world, self.protect, self.margin, self.self_collision and body
        )
        object.__setattr__(self, "_protection", protection)

    def with_potential(self, potential: PotentialParams) -> Problem:
        """The same problem (sharing its barrier rows) with another potential."""
        return self._sharing_rows(potential=potential)

    def with_start(self, start: ArrayLike) -> Problem:
        """The same problem (sharing its barrier rows) from another start.

        Raises:
            robots.ConfigurationError: ``start`` has the wrong size, a non-finite value, or is
                outside the joint limits.
        """
        q0 = self.robot.check_configuration(start, "start")
        q0.setflags(write=False)
        return self._sharing_rows(start=q0)

    def _sharing_rows(self, **changes: object) -> Problem:
        """A shallow copy with ``changes``: the barrier rows (and their scene) are shared."""
        other = copy.copy(self)
        for name, value in changes.items():
            object.__setattr__(other, name, value)
        return other

    @property
    def goal_spec(self) -> Goal:
        """The goal (never ``None`` after construction)."""
        target = self.target
        if target is None:  # pragma: no cover - set in __post_init__
            raise RuntimeError("the problem has no goal")
        return target

    @property
    def classic_goal(self) -> bool:
        """Whether the goal is a position of the robot's own tool frame (the classic path)."""
        goal = self.goal_spec
        return goal.kind is GoalKind.POSITION and goal.frame_id == self.robot.tool_frame_id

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
        goal: ArrayLike | Goal,
        potential: PotentialParams | None = None,
        protect: Protect | str | None = None,
        *,
        margin: float = 0.0,
        self_collision: bool | None = None,
    ) -> Problem:
        """A validated problem.

        Args:
            robot: The robot.
            world: The obstacles.
            start: One value per joint.
            goal: ``robot.task_dim`` values [m] (a tool position), or a :class:`goals.Goal`.
            potential: Potential parameters; the defaults if omitted.
            protect: ``tool`` or ``body``; the robot's ``default_protect`` if omitted
                (``tool`` for planar robots and robots without collision geometry, ``body``
                for spatial arms).
            margin: Clearance margin [m], >= 0.
            self_collision: Keep the robot's own bodies apart; if ``None``, yes for
                whole-body protection on spatial arms.

        Raises:
            UnknownChoiceError: ``protect`` is not ``tool`` or ``body``.
            NoCollisionBodiesError: ``protect`` is ``body`` and the robot has no collision
                geometry.
            robots.ConfigurationError: ``start`` or ``goal`` has the wrong size, a non-finite
                value, or ``start`` is outside the joint limits.
        """
        q0 = robot.check_configuration(start, "start")
        target = goal if isinstance(goal, Goal) else Goal.position_goal(robot, goal)
        if target.position is not None:
            g = np.array(target.position, dtype=float)
        else:
            g = np.array(robot.tool_position(q0), dtype=float)
        q0.setflags(write=False)
        g.setflags(write=False)
        choice = Protect.parse(protect if protect is not None else robot.default_protect)
        selfc = self_collision
        if selfc is None:
            selfc = robot.spatial and choice is Protect.BODY
        return cls(
            robot,
            world,
            q0,
            g,
            potential or PotentialParams(),
            choice,
            target,
            margin,
            bool(selfc),
        )

    def total_potential(self) -> Total:
        """The total potential ``U_attr + α Σ U_rep`` of this problem."""
        return Total(
            Attractive(self.goal, self.potential.shape),
            Repulsive(self.world),
            self.potential.repulsive_weight,
        )
