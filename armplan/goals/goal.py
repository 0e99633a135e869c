"""What a plan is asked to reach: a tool position, pose or orientation, or a configuration."""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from enum import StrEnum

import numpy as np
import pinocchio as pin
from numpy.typing import ArrayLike, NDArray

from armplan.goals.defaults import DEFAULT_ORIENTATION_WEIGHT
from armplan.goals.exceptions import InvalidGoalError, UnknownGoalFrameError
from robots import Robot

FloatArray = NDArray[np.float64]


class GoalKind(StrEnum):
    """What a goal fixes."""

    POSITION = "position"
    """The tool frame's origin [m]."""
    POSE = "pose"
    """The tool frame's origin and orientation."""
    ORIENTATION = "orientation"
    """The tool frame's orientation only."""
    CONFIGURATION = "configuration"
    """Every joint [rad] or [m]."""


def _values(values: ArrayLike, field: str, size: int) -> FloatArray:
    arr = np.asarray(values, dtype=float).reshape(-1)
    if arr.size != size:
        raise InvalidGoalError(f"{field} must have {size} values, got {arr.size}", field)
    if not np.all(np.isfinite(arr)):
        raise InvalidGoalError(f"{field} must be finite numbers, got {arr.tolist()}", field)
    return arr


def rotation_from_quaternion(values: ArrayLike, field: str = "goal.orientation") -> FloatArray:
    """The rotation matrix of a quaternion ``[qx, qy, qz, qw]`` (normalized here).

    Raises:
        InvalidGoalError: Not 4 finite values, or a norm below 1e-9.
    """
    q = _values(values, field, 4)
    norm = float(np.linalg.norm(q))
    if norm < 1e-9:
        raise InvalidGoalError(f"{field} must be a quaternion [qx, qy, qz, qw] of norm > 0", field)
    x, y, z, w = (q / norm).tolist()
    return np.asarray(pin.Quaternion(w, x, y, z).matrix(), dtype=float)


def rotation_from_rpy(values: ArrayLike, field: str = "goal.rpy") -> FloatArray:
    """The rotation matrix of roll, pitch, yaw angles ``[r, p, y]`` [rad] (``R = Rz Ry Rx``).

    Raises:
        InvalidGoalError: Not 3 finite values.
    """
    r, p, y = _values(values, field, 3).tolist()
    return np.asarray(pin.rpy.rpyToMatrix(r, p, y), dtype=float)


def _frozen(arr: FloatArray | None) -> FloatArray | None:
    if arr is not None:
        arr = np.array(arr, dtype=float)
        arr.setflags(write=False)
    return arr


@dataclass(frozen=True)
class Goal:
    """A plan's goal on one robot.

    Build it with :meth:`position_goal`, :meth:`pose_goal` or :meth:`configuration_goal`.

    Attributes:
        kind: What the goal fixes.
        frame: The tool frame the goal is about (configuration goals: the robot's tool frame).
        frame_id: Its index in the robot's model.
        position: Tool position, (3,) [m] (z = 0 on planar robots), or ``None``.
        rotation: Tool orientation, (3, 3), or ``None``.
        configuration: Joint goal, (nq,), or ``None``.
        orientation_weight: Weight of the orientation error against the position error in
            the pose error's norm [m/rad].
    """

    kind: GoalKind
    frame: str
    frame_id: int
    position: FloatArray | None = None
    rotation: FloatArray | None = None
    configuration: FloatArray | None = None
    orientation_weight: float = DEFAULT_ORIENTATION_WEIGHT

    def __post_init__(self) -> None:
        for name in ("position", "rotation", "configuration"):
            object.__setattr__(self, name, _frozen(getattr(self, name)))
        w = self.orientation_weight
        if not (isinstance(w, int | float) and math.isfinite(w) and w > 0.0):
            raise InvalidGoalError(
                f"orientation_weight = {w!r}; it must be a finite number > 0 [m/rad]",
                "orientation_weight",
            )

    @property
    def placement(self) -> pin.SE3:
        """The goal pose (pose and orientation goals; the origin for orientation goals)."""
        rotation = np.eye(3) if self.rotation is None else self.rotation
        position = np.zeros(3) if self.position is None else self.position
        return pin.SE3(np.asarray(rotation), np.asarray(position))

    @staticmethod
    def frame_of(robot: Robot, frame: str | None) -> tuple[str, int]:
        """The name and index of a tool frame of ``robot`` (its own tool frame if ``None``).

        Raises:
            UnknownGoalFrameError: The model has no frame of that name.
        """
        if frame is None:
            return robot.tool_frame, int(robot.tool_frame_id)
        if not robot.model.existFrame(frame):
            raise UnknownGoalFrameError(frame, [str(f.name) for f in robot.model.frames])
        return frame, int(robot.model.getFrameId(frame))

    @classmethod
    def position_goal(
        cls, robot: Robot, position: ArrayLike, frame: str | None = None, field: str = "goal"
    ) -> Goal:
        """A tool position: ``task_dim`` values [m].

        Raises:
            robots.ConfigurationError: Not ``task_dim`` finite values.
            UnknownGoalFrameError: ``frame`` is not a frame of the robot.
        """
        point = robot.task_point(position, field)
        name, fid = cls.frame_of(robot, frame)
        return cls(GoalKind.POSITION, name, fid, position=point)

    @classmethod
    def pose_goal(
        cls,
        robot: Robot,
        position: ArrayLike | None,
        rotation: ArrayLike | None,
        frame: str | None = None,
        orientation_weight: float = DEFAULT_ORIENTATION_WEIGHT,
    ) -> Goal:
        """A tool pose, or a position or orientation alone (the other left free).

        Args:
            robot: The robot (spatial arms only take orientations).
            position: ``task_dim`` values [m], or ``None`` for any position.
            rotation: Rotation matrix (3, 3), or ``None`` for any orientation.
            frame: Tool frame; the robot's own if ``None``.
            orientation_weight: Weight of the orientation error [m/rad].

        Raises:
            InvalidGoalError: Neither part given, an orientation on a planar robot, or a
                matrix that is not a rotation.
        """
        if rotation is None:
            if position is None:
                raise InvalidGoalError(
                    "goal must give a position, an orientation (or rpy), or both", "goal"
                )
            return cls.position_goal(robot, position, frame, "goal.position")
        if not robot.spatial:
            raise InvalidGoalError(
                f"goal.orientation: {robot.name} is planar; its goals are positions only",
                "goal.orientation",
            )
        rot = np.asarray(rotation, dtype=float)
        if rot.shape != (3, 3) or not np.allclose(rot.T @ rot, np.eye(3), atol=1e-6):
            raise InvalidGoalError("goal.orientation must be a rotation", "goal.orientation")
        name, fid = cls.frame_of(robot, frame)
        point = None if position is None else robot.task_point(position, "goal.position")
        kind = GoalKind.ORIENTATION if point is None else GoalKind.POSE
        return cls(kind, name, fid, point, rot, orientation_weight=orientation_weight)

    @classmethod
    def configuration_goal(cls, robot: Robot, configuration: ArrayLike) -> Goal:
        """A joint configuration, inside the joint limits.

        Raises:
            robots.ConfigurationError: Wrong size, non-finite, or outside the limits.
        """
        q = robot.check_configuration(configuration, "goal.configuration")
        position = robot.tool_position(q)
        return cls(
            GoalKind.CONFIGURATION,
            robot.tool_frame,
            int(robot.tool_frame_id),
            position=np.array(position),
            configuration=q,
        )

    def describe(self, digits: int = 4) -> str:
        """The goal as reasons name it, e.g. ``position [0.45, 0.25, 0.35]``."""

        def text(values: Sequence[float]) -> str:
            return "[" + ", ".join(f"{float(v) + 0.0:.{digits}g}" for v in values) + "]"

        if self.kind is GoalKind.CONFIGURATION and self.configuration is not None:
            return f"configuration {text(self.configuration.tolist())}"
        parts = []
        if self.position is not None:
            parts.append(f"position {text(self.position.tolist())}")
        if self.rotation is not None:
            quat = pin.Quaternion(np.asarray(self.rotation)).coeffs()
            parts.append(f"orientation {text(np.asarray(quat).tolist())}")
        return " and ".join(parts)
