"""What a plan keeps clear of obstacles: the tool point or the whole body.

Both give the same thing to the planners: one barrier row per (protected thing, obstacle), with
its signed distance, its gradient with respect to the joints and its influence distance.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass
from enum import StrEnum

import numpy as np
from numpy.typing import NDArray

from planners.exceptions import UnknownChoiceError
from planners.world import Clearance, World
from robots import BodyScene, Enclosure, KinematicState, ObstacleGeometry, Robot

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]


class Protect(StrEnum):
    """What the repulsive potential and the CBF rows keep clear."""

    TOOL = "tool"
    """The tool point only (the classic behaviour)."""
    BODY = "body"
    """Every collision body of the robot."""

    @classmethod
    def parse(cls, value: str | Protect) -> Protect:
        """The choice named ``value``.

        Raises:
            UnknownChoiceError: Not ``tool`` or ``body``.
        """
        try:
            return cls(value)
        except ValueError:
            raise UnknownChoiceError("protect", value, [p.value for p in cls]) from None


@dataclass(frozen=True)
class Barrier:
    """Barrier rows at one configuration, in joint space.

    Attributes:
        distance: Signed distance per row, (n,) [m]; negative in collision.
        gradient: d distance / d q per row, (n, nv).
        influence: Influence distance per row, (n,) [m].
        active: Rows that the CLF-CBF QP enforces, (n,).
        tool: The tool's distances in task space (for the tool protection), else ``None``.
    """

    distance: FloatArray
    gradient: FloatArray
    influence: FloatArray
    active: BoolArray
    tool: Clearance | None = None

    @property
    def minimum(self) -> float:
        """Smallest signed distance [m] (``inf`` without rows)."""
        return float(self.distance.min()) if self.distance.size else float("inf")


class Protection(ABC):
    """Barrier rows of a robot in a world, built once per problem."""

    @property
    @abstractmethod
    def n_rows(self) -> int:
        """Number of rows; fixed for the problem."""

    @property
    @abstractmethod
    def influence(self) -> FloatArray:
        """Influence distance per row, (n,) [m]."""

    @abstractmethod
    def barrier(self, state: KinematicState) -> Barrier:
        """The rows at ``state``."""

    @abstractmethod
    def label(self, row: int) -> str:
        """How reasons name a row."""


class ToolProtection(Protection):
    """The tool point against every obstacle; every row is always enforced (classic)."""

    def __init__(self, world: World) -> None:
        self.world = world
        self._influence = world.influence
        self._active = np.ones(self._influence.size, dtype=bool)

    @property
    def n_rows(self) -> int:
        """One row per obstacle."""
        return int(self._influence.size)

    @property
    def influence(self) -> FloatArray:
        """The world's influence distances."""
        return self._influence

    def barrier(self, state: KinematicState) -> Barrier:
        """Tool distances, pulled back through the tool Jacobian."""
        clr = self.world.clearance(state.position)
        return Barrier(
            clr.distance, clr.gradient @ state.jacobian, self._influence, self._active, clr
        )

    def label(self, row: int) -> str:
        """The obstacle's name."""
        return self.world.label(row)


class BodyProtection(Protection):
    """Every collision body against every obstacle, through coal.

    Rows outside their influence distance are inactive (the QP keeps them with infinite
    bounds, so that its size never changes). A hollow sphere's rows use the closed form of
    :mod:`robots.scene` (clearance to each body's farthest point).
    """

    def __init__(self, robot: Robot, world: World) -> None:
        self.world = world
        filled = [i for i, s in enumerate(world.spheres) if not s.hollow]
        hollow = [i for i, s in enumerate(world.spheres) if s.hollow]
        n_spheres = len(world.spheres)
        obstacles = [
            ObstacleGeometry(world.label(i), world.spheres[i].shape(), world.spheres[i].placement())
            for i in filled
        ]
        obstacles += [
            ObstacleGeometry(world.label(n_spheres + k), s.shape(), s.placement())
            for k, s in enumerate(world.solids)
        ]
        enclosures = [
            Enclosure(world.label(i), world.spheres[i].center, abs(world.spheres[i].radius))
            for i in hollow
        ]
        self.scene = BodyScene(robot, obstacles, enclosures)
        order = filled + [n_spheres + k for k in range(len(world.solids))] + hollow
        self._influence = np.repeat(world.influence[order], self.scene.n_bodies)

    @property
    def n_rows(self) -> int:
        """One row per (body, obstacle) pair."""
        return self.scene.n_pairs

    @property
    def influence(self) -> FloatArray:
        """Each pair's obstacle's influence distance."""
        return self._influence

    def barrier(self, state: KinematicState) -> Barrier:
        """Whole-body distances; the rows inside their influence distance are active."""
        res = self.scene.distances(state)
        return Barrier(res.distance, res.gradient, self._influence, res.distance < self._influence)

    def label(self, row: int) -> str:
        """``body / obstacle``."""
        return self.scene.pair_name(row)
