"""Planner parameters, validated on construction."""

from __future__ import annotations

import math
from dataclasses import dataclass
from enum import StrEnum

from planners.exceptions import InvalidParameterError, UnknownChoiceError


def _positive(field: str, value: float) -> None:
    if not (isinstance(value, int | float) and math.isfinite(value) and value > 0.0):
        raise InvalidParameterError(field, value, "a finite number > 0")


PROGRESS_RATIO = 0.005
"""Default share of its best the goal error must lose in every window of the no-progress
rule."""
SPATIAL_PROGRESS_WINDOW = 50
"""Default window of the no-progress rule on spatial arms [steps]: a Panda step in a cluttered
scene costs 0.1–1 ms, so a stuck plan stops 5–50 ms after its last progress."""


class Shape(StrEnum):
    """Shape of the attractive potential: ``||x - x_goal||^p``."""

    CONIC = "conic"
    QUADRATIC = "quadratic"

    @property
    def power(self) -> int:
        """Exponent ``p`` (1 for conic, 2 for quadratic)."""
        return 1 if self is Shape.CONIC else 2

    @classmethod
    def parse(cls, value: str | Shape) -> Shape:
        """The shape named ``value``.

        Raises:
            UnknownChoiceError: Not ``conic`` or ``quadratic``.
        """
        try:
            return cls(value)
        except ValueError:
            raise UnknownChoiceError("potential.shape", value, [s.value for s in cls]) from None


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
        orientation_tolerance: A pose or orientation goal is reached within this angle [rad].
        joint_tolerance: A configuration goal is reached when every joint is this close
            [rad] or [m].
        stop_at_goal: Stop ``converged`` at the first point within the goal's tolerances
            (spatial arms), not only when the control falls below ``tolerance``.
        progress_window: The no-progress rule's window ``K`` [steps]: the plan stops
            ``stalled`` at point ``k`` when the best goal error so far has not dropped below
            ``(1 − progress_ratio)`` times the best of point ``k − K``, farther than ten times
            the goal's tolerances from it (:mod:`planners.no_progress`). ``None`` for no rule.
        progress_ratio: The share ``r`` of its best the goal error must lose in every window.
    """

    epsilon: float = 0.01
    nb_steps: int = 1000
    tolerance: float = 1e-3
    goal_tolerance: float = 0.01
    time_limit: float | None = None
    orientation_tolerance: float = 0.01
    joint_tolerance: float = 1e-3
    stop_at_goal: bool = False
    progress_window: int | None = None
    progress_ratio: float = PROGRESS_RATIO

    def __post_init__(self) -> None:
        _positive("epsilon", self.epsilon)
        _positive("goal_tolerance", self.goal_tolerance)
        _positive("orientation_tolerance", self.orientation_tolerance)
        _positive("joint_tolerance", self.joint_tolerance)
        if self.time_limit is not None:
            _positive("time_limit", self.time_limit)
        if not (isinstance(self.nb_steps, int) and self.nb_steps >= 1):
            raise InvalidParameterError("nb_steps", self.nb_steps, "an integer >= 1")
        t = self.tolerance
        if not (isinstance(t, int | float) and math.isfinite(t) and t >= 0.0):
            raise InvalidParameterError("tolerance", t, "a finite number >= 0")
        w = self.progress_window
        if w is not None and not (isinstance(w, int) and not isinstance(w, bool) and w >= 1):
            raise InvalidParameterError("progress_window", w, "an integer >= 1, or None")
        r = self.progress_ratio
        if not (isinstance(r, int | float) and math.isfinite(r) and 0.0 < r < 1.0):
            raise InvalidParameterError("progress_ratio", r, "a number in (0, 1)")


@dataclass(frozen=True)
class ClfCbfParams:
    """Weights of the CLF-CBF QP.

    Attributes:
        c_v: CLF rate ``c_V``.
        c_h: CBF rate ``c_h``.
        m: Slack weight; ``None`` means the repulsive weight ``α`` (the classic choice) for
            planar robots and :data:`SPATIAL_SLACK_WEIGHT` for spatial arms.
        velocity_bound: Bound on each joint velocity ``|u_i|`` [rad/s] or [m/s]: one value for
            every joint, or one per joint (e.g. the URDF's velocity limits); ``None``
            for none.
        joint_limits: Add the joint position limits as barrier rows; ``None`` means yes for
            spatial arms and no for planar robots. Staying inside them is guaranteed for
            ``ε · c_h ≤ 1``.
        clf_shape: Shape of the CLF ``V = U_attr``; ``None`` means the potential's shape on
            planar robots (the classic CLF) and conic on spatial arms, ``V = ||e||``, whose
            rate ``c_V V`` shrinks only linearly near the goal, so that the plan reaches it
            instead of slowing down exponentially with the slack taking over.
    """

    c_v: float = 1.0
    c_h: float = 1.0
    m: float | None = None
    velocity_bound: float | tuple[float, ...] | None = None
    joint_limits: bool | None = None
    clf_shape: Shape | None = None

    def __post_init__(self) -> None:
        _positive("c_v", self.c_v)
        _positive("c_h", self.c_h)
        if self.m is not None:
            _positive("m", self.m)
        bound = self.velocity_bound
        if isinstance(bound, list | tuple):
            for i, value in enumerate(bound):
                _positive(f"velocity_bound[{i}]", value)
            if not bound:
                raise InvalidParameterError("velocity_bound", bound, "one number > 0 per joint")
            object.__setattr__(self, "velocity_bound", tuple(float(v) for v in bound))
        elif bound is not None:
            _positive("velocity_bound", bound)

    def velocity_bounds(self, nv: int) -> tuple[float, ...] | None:
        """The bound of each of ``nv`` joints [rad/s], or ``None`` for none.

        Raises:
            InvalidParameterError: Per-joint bounds that are not ``nv`` values.
        """
        bound = self.velocity_bound
        if bound is None:
            return None
        if isinstance(bound, tuple):
            if len(bound) != nv:
                allowed = f"one number > 0, or {nv} of them (one per joint)"
                raise InvalidParameterError("velocity_bound", list(bound), allowed)
            return bound
        return (float(bound),) * nv
        if self.clf_shape is not None:
            object.__setattr__(self, "clf_shape", Shape.parse(self.clf_shape))

    def clf_shape_for(self, potential_shape: Shape, spatial: bool) -> Shape:
        """The CLF's shape in force: ``clf_shape``, else conic (spatial) or the potential's."""
        if self.clf_shape is not None:
            return self.clf_shape
        return Shape.CONIC if spatial else potential_shape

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
SPATIAL_GOAL_TOLERANCE = 1e-3
"""Default goal tolerance on spatial arms [m]."""
SPATIAL_GRADIENT_DEFAULTS = DescentParams(
    epsilon=0.01,
    nb_steps=1000,
    goal_tolerance=SPATIAL_GOAL_TOLERANCE,
    stop_at_goal=True,
    progress_window=SPATIAL_PROGRESS_WINDOW,
)
"""Descent defaults of the gradient planner on spatial arms: it stops at the goal, and
``stalled`` when it makes no progress (so that the fallback starts early)."""
CLFCBF_DEFAULTS = DescentParams(epsilon=0.5, nb_steps=20)
"""Descent defaults of the CLF-CBF planner (the classic report's)."""
SPATIAL_CLFCBF_DEFAULTS = DescentParams(
    epsilon=0.05,
    nb_steps=1000,
    goal_tolerance=SPATIAL_GOAL_TOLERANCE,
    stop_at_goal=True,
    progress_window=SPATIAL_PROGRESS_WINDOW,
)
"""Descent defaults of the CLF-CBF planner on spatial arms: it stops at the goal, and
``stalled`` when it makes no progress (so that the fallback starts early)."""
SPATIAL_MARGIN = 0.01
"""Default clearance margin on spatial arms [m]."""
SPATIAL_SLACK_WEIGHT = 1e4
"""Default CLF slack weight on spatial arms: with ``m = α`` the slack wins centimetres short
of the goal on metre-sized arms."""


DEFAULT_CBF_RATE = 5.0
"""The filter's CBF rate ``c_h`` unless told [1/s]: a barrier may shrink by at most this share
of itself per second."""
