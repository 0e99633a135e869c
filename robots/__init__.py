"""Robots as URDF loaded into Pinocchio, by name or file.

A robot owns its model, data and geometry; its kinematics come back as a read-only state, and
the whole body's signed distances to obstacles come from coal. The lowest layer: it imports no
other package of the project.
"""

from __future__ import annotations

import contextlib
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

from robots import erd
from robots.exceptions import (
    ConfigurationError,
    NonFiniteError,
    OutOfLimitsError,
    RobotDataError,
    RobotError,
    StaleStateError,
    UnknownFrameError,
    UnknownRobotError,
    WrongDimensionError,
)
from robots.robot import KinematicState, Robot, RobotInfo, frame_jacobian
from robots.scene import BodyDistances, BodyScene, Enclosure, ObstacleGeometry

URDF_DIR = Path(__file__).parent / "urdf"


@dataclass(frozen=True)
class RobotSpec:
    """Where a named robot comes from.

    Attributes:
        urdf: Path of the URDF file.
        tool_frame: Frame whose origin is the tool point.
        task_dim: Number of coordinates of a goal (2 for planar robots).
        description: One line for listings.
        robot_data: Whether ``urdf`` is relative to ``example-robot-data``'s ``robots`` folder.
        locked_joints: Joints fixed at their neutral value (a gripper's fingers).
        srdf: Path of the SRDF whose disabled collision pairs the robot's self pairs leave
            out, relative like ``urdf``; ``None`` if the robot has none.
    """

    urdf: Path
    tool_frame: str
    task_dim: int
    description: str
    robot_data: bool = False
    locked_joints: tuple[str, ...] = ()
    srdf: Path | None = None


REGISTRY: dict[str, RobotSpec] = {
    "point": RobotSpec(
        URDF_DIR / "point_robot.urdf", "tool", 2, "planar point robot (prismatic x, y)"
    ),
    "two_link": RobotSpec(
        URDF_DIR / "two_link.urdf", "tool", 2, "planar two-link arm, links of 5 m"
    ),
    "panda": RobotSpec(
        Path("panda_description/urdf/panda_collision.urdf"),
        "panda_hand_tcp",
        3,
        "Franka Panda, 7 arm joints (fingers fixed), capsule/sphere collision model",
        robot_data=True,
        locked_joints=("panda_finger_joint1", "panda_finger_joint2"),
        srdf=Path("panda_description/srdf/panda.srdf"),
    ),
    "ur5": RobotSpec(
        Path("ur_description/urdf/ur5_robot.urdf"),
        "tool0",
        3,
        "Universal Robots UR5, 6 joints, convex hulls of its collision meshes",
        robot_data=True,
        srdf=Path("ur_description/srdf/ur5.srdf"),
    ),
}


def names() -> list[str]:
    """Names of the robots that :func:`load` accepts, sorted."""
    return sorted(REGISTRY)


def load(name: str) -> Robot:
    """Load a robot by name.

    Args:
        name: One of :func:`names`.

    Raises:
        UnknownRobotError: The name is not known.
        RobotDataError: The robot's files are not installed.
    """
    spec = REGISTRY.get(name)
    if spec is None:
        raise UnknownRobotError(name, names())
    if spec.robot_data:
        share = erd.share_dir()
        robots_dir = share / erd.PACKAGE / "robots"
        return Robot(
            name,
            robots_dir / spec.urdf,
            spec.tool_frame,
            spec.task_dim,
            [str(share)],
            locked_joints=spec.locked_joints,
            description=spec.description,
            srdf=None if spec.srdf is None else robots_dir / spec.srdf,
        )
    return Robot(
        name,
        spec.urdf,
        spec.tool_frame,
        spec.task_dim,
        description=spec.description,
        srdf=spec.srdf,
    )


def load_urdf(
    path: str | Path,
    tool_frame: str,
    package_dirs: Sequence[str | Path] = (),
    *,
    locked_joints: Sequence[str] = (),
    task_dim: int = 3,
    name: str | None = None,
    srdf: str | Path | None = None,
    text: str | None = None,
) -> Robot:
    """Load any URDF as a robot.

    ``example-robot-data``'s share folder is always among the package folders, so URDFs that
    use its meshes load as they are.

    Args:
        path: URDF file.
        tool_frame: Frame whose origin is the tool point.
        package_dirs: Folders that contain the packages of ``package://`` mesh paths.
        locked_joints: Joints fixed at their neutral value.
        task_dim: 3 for spatial arms, 2 for robots that move in the plane z = 0.
        name: Name of the robot; the file's stem if omitted.
        srdf: SRDF file whose disabled collision pairs :attr:`Robot.self_pairs` leaves out.
        text: The URDF document to parse instead of reading ``path`` (e.g. one whose mesh
            paths were checked and made absolute); ``path`` still names the robot.

    Raises:
        RobotDataError: The file (or ``srdf``) does not exist, is not a valid URDF or SRDF (or
            one of its meshes cannot be loaded), or ``task_dim`` is not 2 or 3.
        UnknownFrameError: ``tool_frame`` or a locked joint is not in the model.
    """
    urdf = Path(path)
    if not urdf.is_file():
        raise RobotDataError(f"urdf = {str(urdf)!r}: no such file")
    if task_dim not in (2, 3):
        raise RobotDataError(f"task_dim = {task_dim!r} is not allowed; task_dim must be 2 or 3")
    dirs = [str(d) for d in package_dirs]
    with contextlib.suppress(RobotDataError):
        dirs.append(str(erd.share_dir()))
    try:
        return Robot(
            name or urdf.stem,
            urdf,
            tool_frame,
            task_dim,
            dirs,
            locked_joints=locked_joints,
            description=f"URDF {urdf.name}",
            srdf=None if srdf is None else Path(srdf),
            text=text,
        )
    except (ValueError, RuntimeError) as exc:  # Pinocchio's parse and mesh errors
        raise RobotDataError(f"urdf = {str(urdf)!r} cannot be loaded: {exc}") from exc


__all__ = [
    "BodyDistances",
    "BodyScene",
    "ConfigurationError",
    "Enclosure",
    "KinematicState",
    "NonFiniteError",
    "ObstacleGeometry",
    "OutOfLimitsError",
    "Robot",
    "RobotDataError",
    "RobotError",
    "RobotInfo",
    "RobotSpec",
    "StaleStateError",
    "UnknownFrameError",
    "UnknownRobotError",
    "WrongDimensionError",
    "frame_jacobian",
    "load",
    "load_urdf",
    "names",
]
