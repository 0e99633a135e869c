"""Planner parameters, validated on construction."""

from __future__ import annotations

import math
from dataclasses import dataclass

from planners.exceptions import InvalidParameterError
from planners.potentials import Shape


def _positive(field: str, value: float) -> None:
    if not (isinstance(value, int | float) and math.isfinite(value) and value > 0.0):
        raise InvalidParameterError(field, value, "a finite number > 0")


@dataclass(frozen=True)
class PotentialParams:
    """Shape and weights of the total potential.

    Attributes:
        shape: Attractive shape, conic or quadratic.
        repulsive_weight: ``α`` in ``U = U_attr + α Σ U_rep``.
    """

    shape: Shape = Shape.QUADRATIC
    repulsive_weight: float = 1.0

    def __post_init__(self) -> None:
        object.__setattr__(self, "shape", Shape.parse(self.shape))
        w = self.repulsive_weight
        if not (isinstance(w, int | float) and math.isfinite(w) and w >= 0.0):
            raise InvalidParameterError("potential.repulsive_weight", w, "a finite number >= 0")


@dataclass(frozen=True)
class DescentParams:
    """Parameters of the descent loop shared by both planners.

    Attributes:
        epsilon: Step size ``ε`` of ``x[k+1] = x[k] + ε · control``.
        nb_steps: Maximum number of points of the path, start included.
        tolerance: Stop when ``||control|| < tolerance``.
        goal_tolerance: A stop this close to the goal is ``converged`` [m].
        time_limit: Compute deadline of the plan [s]; the plan stops ``timed_out`` when it
            passes. ``None`` for none.
    """

    epsilon: float = 0.01
    nb_steps: int = 1000
    tolerance: float = 1e-3
    goal_tolerance: float = 0.01
    time_limit: float | None = None

    def __post_init__(self) -> None:
        _positive("epsilon", self.epsilon)
        _positive("goal_tolerance", self.goal_tolerance)
        if self.time_limit is not None:
            _positive("time_limit", self.time_limit)
        if not (isinstance(self.nb_steps, int) and self.nb_steps >= 1):
            raise InvalidParameterError("nb_steps", self.nb_steps, "an integer >= 1")
        t = self.tolerance
        if not (isinstance(t, int | float) and math.isfinite(t) and t >= 0.0):
            raise InvalidParameterError("tolerance", t, "a finite number >= 0")


@dataclass(frozen=True)
class ClfCbfParams:
    """Weights of the CLF-CBF QP.

    Attributes:
        c_v: CLF rate ``c_V``.
        c_h: CBF rate ``c_h``.
        m: Slack weight; ``None`` means the repulsive weight ``α`` (the classic choice) for
            planar robots and :data:`SPATIAL_SLACK_WEIGHT` for spatial arms.
        velocity_bound: Bound on every joint velocity ``|u_i|`` [rad/s] or [m/s]; ``None``
            for none.
        joint_limits: Add the joint position limits as barrier rows; ``None`` means yes for
            spatial arms and no for planar robots. Staying inside them is guaranteed for
            ``ε · c_h ≤ 1``.
    """

    c_v: float = 1.0
    c_h: float = 1.0
    m: float | None = None
    velocity_bound: float | None = None
    joint_limits: bool | None = None

    def __post_init__(self) -> None:
        _positive("c_v", self.c_v)
        _positive("c_h", self.c_h)
        if self.m is not None:
            _positive("m", self.m)
        if self.velocity_bound is not None:
            _positive("velocity_bound", self.velocity_bound)

    def slack_weight(self, repulsive_weight: float, spatial: bool = False) -> float:
        """The slack weight in force: ``m``, or else ``α`` (planar) or 1e4 (spatial).

        Raises:
            InvalidParameterError: ``m`` is unset and ``α = 0`` on a planar robot.
        """
        default = SPATIAL_SLACK_WEIGHT if spatial else repulsive_weight
        m = self.m if self.m is not None else default
        _positive("m", m)
        return float(m)


GRADIENT_DEFAULTS = DescentParams(epsilon=0.01, nb_steps=1000)
"""Descent defaults of the gradient planner (the classic report's)."""
CLFCBF_DEFAULTS = DescentParams(epsilon=0.5, nb_steps=20)
"""Descent defaults of the CLF-CBF planner (the classic report's)."""
SPATIAL_CLFCBF_DEFAULTS = DescentParams(epsilon=0.05, nb_steps=400)
"""Descent defaults of the CLF-CBF planner on spatial arms."""
SPATIAL_SLACK_WEIGHT = 1e4
"""Default CLF slack weight on spatial arms: with ``m = α`` the slack wins centimetres short
of the goal on metre-sized arms."""
