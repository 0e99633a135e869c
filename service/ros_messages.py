"""ROS 2 messages of the replies that speak MoveIt: trajectories, robot states, error codes."""

from __future__ import annotations

from pydantic import ConfigDict, Field

from service.wire import WireModel


class DurationReply(WireModel):
    """A ``builtin_interfaces/Duration``."""

    model_config = ConfigDict(frozen=True)

    sec: int = Field(description="Whole seconds [s].")
    nanosec: int = Field(description="Nanoseconds past them [ns], 0 to 999,999,999.")

    @classmethod
    def of(cls, seconds: float) -> DurationReply:
        """The duration of ``seconds`` [s] (>= 0), to the nearest nanosecond."""
        total = round(seconds * 1e9)
        return cls.model_construct(sec=total // 1_000_000_000, nanosec=total % 1_000_000_000)

    @property
    def seconds(self) -> float:
        """The duration [s]."""
        return self.sec + self.nanosec * 1e-9


class HeaderReply(WireModel):
    """A ``std_msgs/Header``."""

    model_config = ConfigDict(frozen=True)

    stamp: DurationReply = Field(description="Time stamp (zero).")
    frame_id: str = Field(description="The planning frame.")


class JointTrajectoryPointReply(WireModel):
    """A ``trajectory_msgs/JointTrajectoryPoint``."""

    model_config = ConfigDict(frozen=True)

    positions: list[float] = Field(description="Joint positions [rad] or [m].")
    velocities: list[float] = Field(description="Joint velocities [rad/s] or [m/s].")
    accelerations: list[float] = Field(description="Joint accelerations [rad/s²] or [m/s²].")
    effort: list[float] = Field(default_factory=list, description="Empty.")
    time_from_start: DurationReply


class JointTrajectoryReply(WireModel):
    """A ``trajectory_msgs/JointTrajectory``."""

    model_config = ConfigDict(frozen=True)

    header: HeaderReply
    joint_names: list[str] = Field(description="The moving joints, in every point's order.")
    points: list[JointTrajectoryPointReply] = Field(
        description="The path's configurations, the start first, each with its timing."
    )


class RobotTrajectoryReply(WireModel):
    """A ``moveit_msgs/RobotTrajectory`` (its joint trajectory)."""

    model_config = ConfigDict(frozen=True)

    joint_trajectory: JointTrajectoryReply


class JointStateReply(WireModel):
    """A ``sensor_msgs/JointState``."""

    model_config = ConfigDict(frozen=True)

    name: list[str]
    position: list[float]
    velocity: list[float] = Field(default_factory=list)
    effort: list[float] = Field(default_factory=list)


class RobotStateReply(WireModel):
    """A ``moveit_msgs/RobotState``."""

    model_config = ConfigDict(frozen=True)

    joint_state: JointStateReply
    is_diff: bool = False


class ErrorCodeReply(WireModel):
    """A ``moveit_msgs/MoveItErrorCodes``."""

    model_config = ConfigDict(frozen=True)

    val: int = Field(description="One of MoveIt's error codes (SUCCESS 1).")
