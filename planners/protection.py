"""What a plan keeps clear of obstacles: the tool point or the whole body.

Both give the same thing to the planners: one barrier row per (protected thing, obstacle), with
its signed distance, its gradient with respect to the joints and its influence distance. The
whole body adds one row per pair of its own bodies that may collide (self-collision).

A clearance margin ``μ`` [m] moves every barrier off the surfaces: the planners keep
``h = d − μ ≥ 0`` (CLF-CBF rows, and the repulsive potential, for which ``h ≤ 0`` is contact),
while the distances the plans report stay the true ``d``.
"""

from __future__ import annotations

import math
import weakref
from abc import ABC, abstractmethod
from collections import OrderedDict
from dataclasses import dataclass
from enum import StrEnum

import numpy as np
from numpy.typing import NDArray

from planners.exceptions import InvalidParameterError, NoCollisionBodiesError, UnknownChoiceError
from planners.world import Clearance, World
from robots import BodyScene, Enclosure, KinematicState, ObstacleGeometry, Robot

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]

SELF_INFLUENCE = 0.05
"""Influence distance of the self-collision rows, beyond the margin [m]: a pair of the robot's
own bodies closer than ``margin + SELF_INFLUENCE`` is repelled and its CBF row enforced."""


BUFFER_SHARE = 0.1
"""The CLF-CBF rows aim this share of the margin beyond it (see :func:`barrier_buffer`)."""
MAX_BUFFER = 2e-3
"""Largest buffer of the CLF-CBF rows beyond the margin [m]."""


def barrier_buffer(margin: float) -> float:
    """How far beyond the margin the CLF-CBF rows aim [m]: ``min(0.1 margin, 2 mm)``.

    A CBF row bounds the barrier's first-order change over a step; curved distances (a link
    turning about its joint) come back a little lower. The buffer absorbs that, so that the
    points of a plan, and the segments between them, stay outside the margin; without a
    margin there is none (the classic rows are ``d`` itself).
    """
    return min(BUFFER_SHARE * margin, MAX_BUFFER)


def check_margin(margin: float) -> float:
    """``margin`` as a float.

    Raises:
        InvalidParameterError: Not a finite number >= 0.
    """
    if not (isinstance(margin, int | float) and math.isfinite(margin) and margin >= 0.0):
        raise InvalidParameterError("margin", margin, "a finite number >= 0 [m]")
    return float(margin)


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
        influence: Influence distance per row, beyond the margin (n,) [m].
        active: Rows that the CLF-CBF QP enforces, (n,).
        tool: The tool's distances in task space (for the tool protection), else ``None``;
            they are barrier values ``h``, the margin taken off.
        h: Barrier value per row, ``d − margin`` (n,) [m]; ``distance`` itself without a
            margin.
    """

    distance: FloatArray
    gradient: FloatArray
    influence: FloatArray
    active: BoolArray
    tool: Clearance | None = None
    h: FloatArray = None  # type: ignore[assignment]

    def __post_init__(self) -> None:
        if self.h is None:
            object.__setattr__(self, "h", self.distance)

    @property
    def minimum(self) -> float:
        """Smallest signed distance [m] (``inf`` without rows)."""
        return float(self.distance.min()) if self.distance.size else float("inf")

    @property
    def h_minimum(self) -> float:
        """Smallest barrier value ``d − margin`` [m] (``inf`` without rows)."""
        return float(self.h.min()) if self.h.size else float("inf")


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

    def is_self(self, row: int) -> bool:
        """Whether a row is a pair of the robot's own bodies."""
        return False


class ToolProtection(Protection):
    """The tool point against every obstacle; every row is always enforced (classic).

    Args:
        world: The obstacles.
        margin: Clearance margin [m].
    """

    def __init__(self, world: World, margin: float = 0.0) -> None:
        self.world = world
        self.margin = check_margin(margin)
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
        gradient = clr.gradient @ state.jacobian
        if self.margin == 0.0:
            return Barrier(clr.distance, gradient, self._influence, self._active, clr)
        h = clr.distance - self.margin
        shifted = Clearance(h, clr.gradient)
        return Barrier(clr.distance, gradient, self._influence, self._active, shifted, h)

    def label(self, row: int) -> str:
        """The obstacle's name."""
        return self.world.label(row)


SCENE_CACHE_SIZE = 8
"""How many whole-body scenes a world keeps built (last used first), one per robot and
self-collision choice: a Panda scene with its 252 self pairs takes about 2 ms to build."""

_SCENES: dict[int, OrderedDict[tuple[int, bool], BodyScene]] = {}
"""Per live world (by id, dropped when the world is), the scenes of its last robots."""


def _scene_of(robot: Robot, world: World, self_collision: bool) -> BodyScene | None:
    """The scene already built for ``robot`` in ``world``, if it is kept."""
    kept = _SCENES.get(id(world))
    if kept is None:
        return None
    key = (id(robot), self_collision)
    scene = kept.get(key)
    if scene is None or scene.robot is not robot:
        return None
    kept.move_to_end(key)
    return scene


def _keep_scene(robot: Robot, world: World, self_collision: bool, scene: BodyScene) -> BodyScene:
    """Keep ``scene`` among ``world``'s last :data:`SCENE_CACHE_SIZE` scenes; return it."""
    kept = _SCENES.get(id(world))
    if kept is None:
        kept = _SCENES[id(world)] = OrderedDict()
        weakref.finalize(world, _SCENES.pop, id(world), None)
    kept[(id(robot), self_collision)] = scene
    while len(kept) > SCENE_CACHE_SIZE:
        kept.popitem(last=False)
    return scene


class BodyProtection(Protection):
    """Every collision body against every obstacle, through coal, and against each other.

    Rows outside their influence distance are inactive (the QP keeps them with infinite
    bounds, so that its size never changes). A hollow sphere's rows use the closed form of
    :mod:`robots.scene` (clearance to each body's farthest point). A solid's rows are one per
    body and piece (:meth:`planners.world.Solid.pieces`: a mesh's flat pieces), all named as it.

    Args:
        robot: The robot.
        world: The obstacles.
        margin: Clearance margin [m], for every row.
        self_collision: Add a row per pair of the robot's bodies that may collide
            (:attr:`robots.Robot.self_pairs`), with influence :data:`SELF_INFLUENCE`.
    """

    def __init__(
        self, robot: Robot, world: World, margin: float = 0.0, self_collision: bool = False
    ) -> None:
        self.world = world
        self.margin = check_margin(margin)
        filled = [i for i, s in enumerate(world.spheres) if not s.hollow]
        hollow = [i for i, s in enumerate(world.spheres) if s.hollow]
        n_spheres = len(world.spheres)
        obstacles = [
            ObstacleGeometry(world.label(i), world.spheres[i].shape(), world.spheres[i].placement())
            for i in filled
        ]
        pieces = [s.pieces() for s in world.solids]  # a mesh's rows: one per triangle
        obstacles += [
            ObstacleGeometry(world.label(n_spheres + k), piece, s.placement())
            for k, s in enumerate(world.solids)
            for piece in pieces[k]
        ]
        enclosures = [
            Enclosure(world.label(i), world.spheres[i].center, abs(world.spheres[i].radius))
            for i in hollow
        ]
        pairs = robot.self_pairs if self_collision else ()
        self.scene = _scene_of(robot, world, self_collision) or _keep_scene(
            robot, world, self_collision, BodyScene(robot, obstacles, enclosures, self_pairs=pairs)
        )
        nb = self.scene.n_bodies
        solid = filled + [n_spheres + k for k, shapes in enumerate(pieces) for _ in shapes]
        self._influence = np.concatenate(
            [
                np.repeat(world.influence[solid], nb),
                np.full(len(pairs), SELF_INFLUENCE),
                np.repeat(world.influence[hollow], nb),
            ]
        )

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
        h = res.distance if self.margin == 0.0 else res.distance - self.margin
        return Barrier(res.distance, res.gradient, self._influence, h < self._influence, h=h)

    def label(self, row: int) -> str:
        """``body / obstacle``, or ``body / body`` for a self-collision pair."""
        return self.scene.pair_name(row)

    def is_self(self, row: int) -> bool:
        """Whether a row is a self-collision pair."""
        return bool(self.scene.is_self(row))


def protection_for(
    robot: Robot, world: World, protect: Protect, margin: float, self_collision: bool
) -> Protection:
    """The barrier rows that keep ``protect`` of ``robot`` clear in ``world``.

    Raises:
        NoCollisionBodiesError: Whole-body protection of a robot without collision geometry.
    """
    if protect is Protect.BODY:
        if robot.collision_model.ngeoms == 0:
            raise NoCollisionBodiesError(robot.name, [Protect.TOOL.value])
        return BodyProtection(robot, world, margin, self_collision)
    return ToolProtection(world, margin)
