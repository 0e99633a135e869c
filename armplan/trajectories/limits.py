"""Joint velocity, acceleration and jerk limits of a trajectory, with per-robot defaults.

Velocities come from the URDF (``robot.velocity_limits``); a joint whose URDF gives none (0)
gets :data:`DEFAULT_VELOCITY`. URDFs carry no acceleration, so each shipped robot has a
documented default (:data:`DEFAULT_ACCELERATIONS`):

- ``panda``: Franka's datasheet ("robot and interface specifications"): 15, 7.5, 10, 12.5, 15,
  20, 20 [rad/s²]; jerk 7500, 3750, 5000, 6250, 7500, 10000, 10000 [rad/s³].
- ``ur5``: Universal Robots publishes no per-joint acceleration; the default is 3.0 [rad/s²]
  for every joint, so that a joint reaches its URDF velocity (3.15–3.2 rad/s) in about 1 s: a
  moderate value for a 5 kg-payload arm whose shoulder swings the whole arm, a little above
  URScript's ``movej`` default of 1.4 rad/s². Pass measured values as ``acceleration``.
- ``point`` and ``two_link`` (toy planar robots of metre-sized worlds): 1.0 per joint
  ([m/s²] for the point robot's prismatic joints, [rad/s²] for the two-link arm).

Any other robot gets :data:`DEFAULT_ACCELERATION` per joint.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from armplan.trajectories.exceptions import InvalidLimitError
from robots import Robot

FloatArray = NDArray[np.float64]

DEFAULT_VELOCITY = 1.0
"""Velocity of a joint whose URDF gives none (0 or missing) [rad/s] or [m/s]."""
DEFAULT_ACCELERATION = 1.0
"""Acceleration of every joint of a robot without its own default [rad/s²] or [m/s²]."""
PANDA_ACCELERATION = (15.0, 7.5, 10.0, 12.5, 15.0, 20.0, 20.0)
"""Franka's datasheet joint accelerations of the Panda [rad/s²]."""
PANDA_JERK = (7500.0, 3750.0, 5000.0, 6250.0, 7500.0, 10000.0, 10000.0)
"""Franka's datasheet joint jerks of the Panda [rad/s³]."""
UR5_ACCELERATION = 3.0
"""Default joint acceleration of the UR5 (none published) [rad/s²]."""
DEFAULT_ACCELERATIONS: dict[str, tuple[float, ...] | float] = {
    "panda": PANDA_ACCELERATION,
    "ur5": UR5_ACCELERATION,
    "point": 1.0,
    "two_link": 1.0,
}
"""Acceleration default per shipped robot: one value per joint, or one for all [rad/s²]."""
DEFAULT_JERKS: dict[str, tuple[float, ...]] = {"panda": PANDA_JERK}
"""Jerk limits of the robots that publish them [rad/s³]."""


def _vector(name: str, values: ArrayLike, size: int, unit: str) -> FloatArray:
    """``values`` as a read-only (size,) array of finite numbers > 0.

    Raises:
        InvalidLimitError: Wrong size, or a value that is not a finite number > 0.
    """
    try:
        arr = np.asarray(values, dtype=float).reshape(-1)
    except (TypeError, ValueError):
        raise InvalidLimitError(name, values, f"{size} finite numbers > 0 [{unit}]") from None
    if arr.size != size:
        raise InvalidLimitError(name, arr.tolist(), f"{size} values, one per joint [{unit}]")
    for i, v in enumerate(arr):
        if not (math.isfinite(v) and v > 0.0):
            raise InvalidLimitError(f"{name}[{i}]", float(v), f"a finite number > 0 [{unit}]")
    out = arr.copy()
    out.setflags(write=False)
    return out


def _scale(name: str, value: float) -> float:
    """A scale in (0, 1].

    Raises:
        InvalidLimitError: Not a finite number in (0, 1].
    """
    if not (isinstance(value, int | float) and math.isfinite(value) and 0.0 < value <= 1.0):
        raise InvalidLimitError(name, value, "a finite number in (0, 1]")
    return float(value)


@dataclass(frozen=True)
class JointLimits:
    """Per-joint limits a trajectory keeps.

    Attributes:
        velocity: Largest |joint velocity|, (nv,) [rad/s] or [m/s].
        acceleration: Largest |joint acceleration|, (nv,) [rad/s²] or [m/s²].
        jerk: Largest |joint jerk|, (nv,) [rad/s³], or ``None`` (not enforced by the
            time-optimal parameterization, which bounds velocity and acceleration only).

    Raises:
        InvalidLimitError: A limit that is not a finite number > 0, or sizes that differ.
    """

    velocity: FloatArray
    acceleration: FloatArray
    jerk: FloatArray | None = None

    def __post_init__(self) -> None:
        velocity = np.asarray(self.velocity, dtype=float).reshape(-1)
        n = velocity.size
        if n == 0:
            raise InvalidLimitError("velocity_limits", [], "at least 1 value [rad/s]")
        object.__setattr__(self, "velocity", _vector("velocity_limits", velocity, n, "rad/s"))
        object.__setattr__(
            self, "acceleration", _vector("acceleration_limits", self.acceleration, n, "rad/s²")
        )
        if self.jerk is not None:
            object.__setattr__(self, "jerk", _vector("jerk_limits", self.jerk, n, "rad/s³"))

    @property
    def nv(self) -> int:
        """Number of joints."""
        return int(self.velocity.size)

    def scaled(self, velocity_scale: float = 1.0, acceleration_scale: float = 1.0) -> JointLimits:
        """These limits with velocity and acceleration multiplied by scales in (0, 1].

        Raises:
            InvalidLimitError: A scale outside (0, 1].
        """
        vs = _scale("velocity_scale", velocity_scale)
        acs = _scale("acceleration_scale", acceleration_scale)
        return JointLimits(self.velocity * vs, self.acceleration * acs, self.jerk)

    @classmethod
    def for_robot(
        cls,
        robot: Robot,
        velocity_scale: float = 1.0,
        acceleration_scale: float = 1.0,
        velocity: Sequence[float] | FloatArray | None = None,
        acceleration: Sequence[float] | FloatArray | None = None,
    ) -> JointLimits:
        """The limits of ``robot``: URDF velocities, its acceleration default, overrides.

        Args:
            robot: The robot.
            velocity_scale: Multiplies every velocity limit, in (0, 1].
            acceleration_scale: Multiplies every acceleration limit, in (0, 1].
            velocity: The request's own velocity limits (nv,) [rad/s], replacing the URDF's.
            acceleration: The request's own acceleration limits (nv,) [rad/s²], replacing
                the default.

        Raises:
            InvalidLimitError: A limit ≤ 0, non-finite or of the wrong size, or a scale
                outside (0, 1].
        """
        nv = robot.nv
        if velocity is None:
            urdf = np.asarray(robot.velocity_limits, dtype=float)
            usable = np.isfinite(urdf) & (urdf > 0.0)
            v = np.where(usable, urdf, DEFAULT_VELOCITY)
        else:
            v = _vector("velocity_limits", velocity, nv, "rad/s")
        if acceleration is None:
            default = DEFAULT_ACCELERATIONS.get(robot.name, DEFAULT_ACCELERATION)
            a = np.broadcast_to(np.asarray(default, dtype=float), (nv,)).copy()
        else:
            a = _vector("acceleration_limits", acceleration, nv, "rad/s²")
        jerk = DEFAULT_JERKS.get(robot.name)
        limits = cls(v, a, None if jerk is None or len(jerk) != nv else np.array(jerk))
        return limits.scaled(velocity_scale, acceleration_scale)
