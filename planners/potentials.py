"""Attractive, repulsive and total potentials, in task space and pulled back to joint space."""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray

from planners.exceptions import InvalidParameterError
from planners.params import Shape as Shape

if TYPE_CHECKING:  # the wire protocol reads Shape without loading coal or Pinocchio
    from planners.world import Clearance, World
    from robots import Robot

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class PotentialValue:
    """A potential's value and gradient at one point.

    Attributes:
        value: Potential (NaN where undefined).
        gradient: Gradient w.r.t. the point, same shape as the point.
    """

    value: float
    gradient: FloatArray


class Potential(ABC):
    """A scalar field over task space."""

    @abstractmethod
    def compute(self, x: FloatArray, clearance: Clearance | None = None) -> PotentialValue:
        """Value and gradient at ``x``.

        Args:
            x: Task-space point, shape (3,) [m].
            clearance: The world's distances at ``x`` if already known, to avoid a second
                distance query.
        """

    def value(self, x: FloatArray) -> float:
        """Value at ``x``."""
        return self.compute(x).value

    def gradient(self, x: FloatArray) -> FloatArray:
        """Gradient at ``x``."""
        return self.compute(x).gradient


class Attractive(Potential):
    """``U_attr = ||x - x_goal||^p`` with ``p = 1`` (conic) or ``2`` (quadratic)."""

    def __init__(self, goal: FloatArray, shape: Shape | str = Shape.QUADRATIC) -> None:
        self.goal = np.asarray(goal, dtype=float)
        self.shape = Shape.parse(shape)

    def compute(self, x: FloatArray, clearance: Clearance | None = None) -> PotentialValue:
        """``p ||x - x_goal||^(p-2) (x - x_goal)``, and the zero vector at the goal."""
        e = x - self.goal
        dist = float(np.sqrt(np.sum(e * e)))
        if self.shape is Shape.QUADRATIC:
            return PotentialValue(dist * dist, 2.0 * e)
        if dist == 0.0:
            return PotentialValue(0.0, np.zeros_like(e))
        return PotentialValue(dist, e / dist)


class Repulsive(Potential):
    """``Σ_i ½ (1/d_i - 1/d_influence,i)²`` over the spheres whose influence contains ``x``.

    Undefined (NaN value and gradient) where any ``d_i ≤ 0``.
    """

    def __init__(self, world: World) -> None:
        self.world = world
        self._influence = world.influence

    def compute(self, x: FloatArray, clearance: Clearance | None = None) -> PotentialValue:
        """Value and ``-Σ_i (1/d_i - 1/d_influence,i) (1/d_i²) ∇d_i``."""
        clr = clearance if clearance is not None else self.world.clearance(x)
        return self.from_clearance(clr)

    def from_clearance(self, clearance: Clearance) -> PotentialValue:
        """Value and gradient from the distances of one point."""
        return barrier_potential(clearance.distance, clearance.gradient, self._influence)


def barrier_potential(
    distance: FloatArray, gradient: FloatArray, influence: FloatArray
) -> PotentialValue:
    """``Σ_i ½ (1/d_i − 1/η_i)²`` over the rows with ``d_i < η_i``, and its gradient.

    Args:
        distance: Signed distances ``d_i`` [m], (n,).
        gradient: Gradient of each ``d_i`` w.r.t. the variables (a point or the joints), (n, k).
        influence: Influence distances ``η_i`` [m], (n,).

    Returns:
        Value and gradient ``−Σ_i (1/d_i − 1/η_i) (1/d_i²) ∇d_i``; NaN where any ``d_i ≤ 0``.
        The sum runs row by row in order (no fused multiply-add), as the batched sweep of
        :mod:`planners.sweep` sums it.
    """
    k = gradient.shape[1]
    if distance.size and distance.min() <= 0.0:
        return PotentialValue(float("nan"), np.full(k, np.nan))
    near = distance < influence
    if not near.any():
        return PotentialValue(0.0, np.zeros(k))
    dn = distance[near]
    gap = 1.0 / dn - 1.0 / influence[near]
    value = 0.5 * float(gap @ gap)
    weights = (gap / (dn * dn))[:, None]
    return PotentialValue(value, -np.sum(weights * gradient[near], axis=0))


class Total(Potential):
    """``U = U_attr + α Σ U_rep`` with ``α`` the repulsive weight."""

    def __init__(self, attractive: Attractive, repulsive: Repulsive, weight: float) -> None:
        if not (np.isfinite(weight) and weight >= 0.0):
            raise InvalidParameterError(
                "potential.repulsive_weight", weight, "a finite number >= 0"
            )
        self.attractive = attractive
        self.repulsive = repulsive
        self.weight = float(weight)

    def compute(self, x: FloatArray, clearance: Clearance | None = None) -> PotentialValue:
        """Sum of the attractive and weighted repulsive values and gradients."""
        att = self.attractive.compute(x)
        rep = self.repulsive.compute(x, clearance)
        return PotentialValue(
            att.value + self.weight * rep.value, att.gradient + self.weight * rep.gradient
        )


def pull_back(jacobian: FloatArray, task: PotentialValue) -> PotentialValue:
    """A task-space potential seen in joint space: same value, gradient ``Jᵀ ∇_p U``.

    Args:
        jacobian: Tool Jacobian, shape (3, nv).
        task: Value and task-space gradient at the tool position.
    """
    return PotentialValue(task.value, jacobian.T @ task.gradient)


class JointPotential:
    """A task-space potential evaluated at a robot's tool, as a function of the joints.

    Args:
        robot: The robot whose tool the potential acts on.
        potential: The task-space potential.
    """

    def __init__(self, robot: Robot, potential: Potential) -> None:
        self.robot = robot
        self.potential = potential

    def compute(self, q: FloatArray) -> PotentialValue:
        """Value and joint-space gradient ``J(q)ᵀ ∇_p U(p(q))`` at configuration ``q``."""
        kin = self.robot.kinematics(q)
        return pull_back(kin.jacobian, self.potential.compute(kin.position))
