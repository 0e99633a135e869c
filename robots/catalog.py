"""The named robots: where each one's URDFs, SRDF and tool frame come from, and loading them.

Reading the catalogue (:func:`names`, :data:`REGISTRY`) loads neither Pinocchio nor coal; they
load with the first robot.
"""

from __future__ import annotations

import contextlib
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

from robots import erd
from robots.exceptions import (
    RobotDataError,
    UnknownCollisionModelError,
    UnknownRobotError,
)

if TYPE_CHECKING:
    from robots.attachments import CollisionRules
    from robots.robot import Robot

URDF_DIR = Path(__file__).parent / "urdf"


@dataclass(frozen=True)
class CollisionModel:
    """One collision model of a registered robot: the URDF that holds it.

    Attributes:
        urdf: Path of the URDF file, relative to the project's ``robots/urdf`` folder or, if
            :attr:`RobotSpec.robot_data`, to ``example-robot-data``'s ``robots`` folder.
        description: What the model is, for listings (e.g. ``capsule/sphere collision model``).
    """

    urdf: Path
    description: str


@dataclass(frozen=True)
class RobotSpec:
    """Where a named robot comes from.

    Attributes:
        collision_models: The robot's collision models by name, each the URDF that holds it
            (the URDFs differ in their collision geometry only).
        collision_model: The model :func:`load` loads unless told, a key of
            ``collision_models``.
        tool_frame: Frame whose origin is the tool point.
        task_dim: Number of coordinates of a goal (2 for planar robots).
        description: One line for listings; the collision model's description follows it.
        robot_data: Whether the URDFs are relative to ``example-robot-data``'s ``robots`` folder.
        locked_joints: Joints the planning model locks (a gripper's fingers), at their
            neutral value unless :func:`load` is given others.
        srdf: Path of the SRDF whose disabled collision pairs the robot's self pairs leave
            out, relative like the URDFs; ``None`` if the robot has none.
    """

    collision_models: Mapping[str, CollisionModel]
    collision_model: str
    tool_frame: str
    task_dim: int
    description: str
    robot_data: bool = False
    locked_joints: tuple[str, ...] = ()
    srdf: Path | None = None


REGISTRY: dict[str, RobotSpec] = {
    "point": RobotSpec(
        {"point": CollisionModel(Path("point_robot.urdf"), "")},
        "point",
        "tool",
        2,
        "planar point robot (prismatic x, y)",
    ),
    "two_link": RobotSpec(
        {"meshes": CollisionModel(Path("two_link.urdf"), "")},
        "meshes",
        "tool",
        2,
        "planar two-link arm, links of 5 m",
    ),
    "panda": RobotSpec(
        {
            "capsules": CollisionModel(
                Path("panda_description/urdf/panda_collision.urdf"),
                "capsule/sphere collision model",
            ),
            "meshes": CollisionModel(
                Path("panda_description/urdf/panda.urdf"),
                "convex hulls of its collision meshes, box fingers",
            ),
        },
        "meshes",
        "panda_hand_tcp",
        3,
        "Franka Panda, 7 arm joints (fingers fixed)",
        robot_data=True,
        locked_joints=("panda_finger_joint1", "panda_finger_joint2"),
        srdf=Path("panda_description/srdf/panda.srdf"),
    ),
    "ur5": RobotSpec(
        {
            "meshes": CollisionModel(
                Path("ur_description/urdf/ur5_robot.urdf"),
                "convex hulls of its collision meshes",
            )
        },
        "meshes",
        "tool0",
        3,
        "Universal Robots UR5, 6 joints",
        robot_data=True,
        srdf=Path("ur_description/srdf/ur5.srdf"),
    ),
}


def names() -> list[str]:
    """Names of the robots that :func:`load` accepts, sorted."""
    return sorted(REGISTRY)


def load(
    name: str,
    *,
    collision_model: str | None = None,
    fixed_joints: Mapping[str, float] | None = None,
    collisions: CollisionRules | None = None,
) -> Robot:
    """Load a robot by name.

    Args:
        name: One of :func:`names`.
        collision_model: One of the robot's :attr:`RobotSpec.collision_models`; its
            :attr:`RobotSpec.collision_model` if ``None``.
        fixed_joints: Values of the robot's locked joints [rad] or [m] (e.g. the Panda's
            fingers open, ``{"panda_finger_joint1": 0.04, "panda_finger_joint2": 0.04}``);
            the omitted ones take their neutral value.
        collisions: Objects the robot holds and collisions that are never checked
            (:meth:`Robot.with_collisions`); none if ``None``.

    Raises:
        UnknownRobotError: The name is not known.
        UnknownCollisionModelError: The robot has no such collision model.
        UnknownFixedJointError: A joint of ``fixed_joints`` is not a locked joint.
        FixedJointLimitError: A value of ``fixed_joints`` is outside its joint's limits.
        RobotDataError: The robot's files are not installed.
        AttachmentError: ``collisions`` names a link the robot lacks, or an id twice.
    """
    from robots.robot import Robot

    spec = REGISTRY.get(name)
    if spec is None:
        raise UnknownRobotError(name, names())
    chosen = spec.collision_model if collision_model is None else collision_model
    model = spec.collision_models.get(chosen)
    if model is None:
        raise UnknownCollisionModelError(name, chosen, list(spec.collision_models))
    description = ", ".join(part for part in (spec.description, model.description) if part)
    folder, dirs = URDF_DIR, None
    if spec.robot_data:
        share = erd.share_dir()
        folder, dirs = share / erd.PACKAGE / "robots", [str(share)]
    robot = Robot(
        name,
        folder / model.urdf,
        spec.tool_frame,
        spec.task_dim,
        dirs,
        locked_joints=spec.locked_joints,
        fixed_joints=fixed_joints,
        description=description,
        srdf=None if spec.srdf is None else folder / spec.srdf,
        collision_model_name=chosen,
        collision_model_names=tuple(spec.collision_models),
    )
    return robot if collisions is None else robot.with_collisions(collisions)


def load_urdf(
    path: str | Path,
    tool_frame: str,
    package_dirs: Sequence[str | Path] = (),
    *,
    locked_joints: Sequence[str] = (),
    fixed_joints: Mapping[str, float] | None = None,
    collision_model: str | None = None,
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
        locked_joints: Joints the planning model locks (e.g. a gripper's fingers).
        fixed_joints: Values of locked joints [rad] or [m]; the omitted ones take their
            neutral value.
        collision_model: :data:`URDF_COLLISION_MODEL` (the file's own collision geometry,
            its one model) or ``None``.
        task_dim: 3 for spatial arms, 2 for robots that move in the plane z = 0.
        name: Name of the robot; the file's stem if omitted.
        srdf: SRDF file whose disabled collision pairs :attr:`Robot.self_pairs` leaves out.
        text: The URDF document to parse instead of reading ``path`` (e.g. one whose mesh
            paths were checked and made absolute); ``path`` still names the robot.

    Raises:
        RobotDataError: The file (or ``srdf``) does not exist, is not a valid URDF or SRDF (or
            one of its meshes cannot be loaded), or ``task_dim`` is not 2 or 3.
        UnknownFrameError: ``tool_frame`` or a locked joint is not in the model.
        UnknownFixedJointError: A joint of ``fixed_joints`` is not a locked joint.
        FixedJointLimitError: A value of ``fixed_joints`` is outside its joint's limits.
        UnknownCollisionModelError: ``collision_model`` is not :data:`URDF_COLLISION_MODEL`.
    """
    from robots.robot import URDF_COLLISION_MODEL, Robot

    urdf = Path(path)
    if collision_model not in (None, URDF_COLLISION_MODEL):
        robot = name or urdf.stem
        raise UnknownCollisionModelError(robot, collision_model, (URDF_COLLISION_MODEL,))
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
            fixed_joints=fixed_joints,
            description=f"URDF {urdf.name}",
            srdf=None if srdf is None else Path(srdf),
            text=text,
        )
    except (ValueError, RuntimeError) as exc:  # Pinocchio's parse and mesh errors
        raise RobotDataError(f"urdf = {str(urdf)!r} cannot be loaded: {exc}") from exc
