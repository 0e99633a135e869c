"""A robot loaded from URDF: Pinocchio model, data and geometry in one object."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pinocchio as pin
from numpy.typing import ArrayLike, NDArray

from robots.exceptions import NonFiniteError, OutOfLimitsError, WrongDimensionError

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class ToolKinematics:
    """Tool position and translational Jacobian at one configuration.

    Attributes:
        position: Tool position in the world frame, shape (3,) [m].
        jacobian: d position / d q, shape (3, nv), world-aligned [m/rad] or [m/m].
    """

    position: FloatArray
    jacobian: FloatArray


class Robot:
    """Owns a robot's Pinocchio model, data and geometry models.

    Every kinematic update goes through :meth:`kinematics`, so that planners share one model and
    one data and never rebuild them.

    Attributes:
        name: Registry name of the robot.
        model: Pinocchio kinematic model.
        data: Pinocchio data of ``model``.
        collision_model: Pinocchio collision geometry.
        visual_model: Pinocchio visual geometry.
        tool_frame: Name of the tool frame.
        task_dim: Number of task-space coordinates a goal has (2 for planar robots, else 3).
    """

    def __init__(
        self,
        name: str,
        urdf: Path,
        tool_frame: str,
        task_dim: int,
        package_dirs: list[str] | None = None,
    ) -> None:
        dirs = [str(urdf.parent), *(package_dirs or [])]
        self.name = name
        self.urdf = urdf
        self.model, self.collision_model, self.visual_model = pin.buildModelsFromUrdf(
            str(urdf), package_dirs=dirs
        )
        self.data = self.model.createData()
        self.collision_data = pin.GeometryData(self.collision_model)
        self.tool_frame = tool_frame
        self.tool_frame_id = self.model.getFrameId(tool_frame)
        self.task_dim = task_dim

    @property
    def nq(self) -> int:
        """Number of configuration values."""
        return int(self.model.nq)

    @property
    def nv(self) -> int:
        """Number of joint velocities."""
        return int(self.model.nv)

    @property
    def joint_names(self) -> list[str]:
        """Names of the actuated joints, in configuration order."""
        return [str(n) for n in list(self.model.names)[1:]]

    @property
    def lower_limits(self) -> FloatArray:
        """Lower joint position limits [rad] or [m]."""
        return np.asarray(self.model.lowerPositionLimit, dtype=float)

    @property
    def upper_limits(self) -> FloatArray:
        """Upper joint position limits [rad] or [m]."""
        return np.asarray(self.model.upperPositionLimit, dtype=float)

    def kinematics(self, q: FloatArray) -> ToolKinematics:
        """Update the kinematics at ``q`` and return the tool's position and Jacobian.

        Args:
            q: Configuration, shape (nq,).

        Returns:
            The tool position [m] and its translational Jacobian, world-aligned.
        """
        jac = pin.computeFrameJacobian(
            self.model, self.data, q, self.tool_frame_id, pin.LOCAL_WORLD_ALIGNED
        )
        return ToolKinematics(
            position=self.data.oMf[self.tool_frame_id].translation.copy(),
            jacobian=jac[:3].copy(),
        )

    def tool_position(self, q: ArrayLike) -> FloatArray:
        """Tool position at ``q`` in the world frame, shape (3,) [m]."""
        return self.kinematics(np.asarray(q, dtype=float)).position

    def tool_jacobian(self, q: ArrayLike) -> FloatArray:
        """Translational tool Jacobian at ``q``, shape (3, nv)."""
        return self.kinematics(np.asarray(q, dtype=float)).jacobian

    def task_point(self, values: ArrayLike, field: str = "goal") -> FloatArray:
        """A task-space point from ``task_dim`` values, padded to 3-D with z = 0.

        Raises:
            WrongDimensionError: Not ``task_dim`` values.
            NonFiniteError: A value is NaN or infinite.
        """
        arr = np.asarray(values, dtype=float).reshape(-1)
        if arr.size != self.task_dim:
            raise WrongDimensionError(field, self.task_dim, arr.size)
        if not np.all(np.isfinite(arr)):
            raise NonFiniteError(field, arr.tolist())
        out = np.zeros(3)
        out[: self.task_dim] = arr
        return out

    def check_configuration(self, q: ArrayLike, field: str = "start") -> FloatArray:
        """Validate a configuration before it reaches Pinocchio.

        Pinocchio raises nothing on NaN and silently gives garbage, so every input is checked.

        Args:
            q: Configuration values.
            field: Name of the input, used in error messages.

        Returns:
            The configuration as a float array of shape (nq,).

        Raises:
            WrongDimensionError: Not ``nq`` values.
            NonFiniteError: A value is NaN or infinite.
            OutOfLimitsError: A joint is outside its position limits.
        """
        arr = np.asarray(q, dtype=float).reshape(-1)
        if arr.size != self.nq:
            raise WrongDimensionError(field, self.nq, arr.size)
        if not np.all(np.isfinite(arr)):
            raise NonFiniteError(field, arr.tolist())
        lower, upper = self.lower_limits, self.upper_limits
        for i, name in enumerate(self.joint_names):
            if not lower[i] <= arr[i] <= upper[i]:
                raise OutOfLimitsError(field, name, float(arr[i]), lower[i], upper[i])
        return arr
