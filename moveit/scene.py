"""A ``moveit_msgs/PlanningScene`` as armplan's world: its collision objects' primitives.

Each primitive ``k`` of ``world.collision_objects[i]`` becomes one obstacle of the world file
format (:mod:`planners.world`), posed at ``pose ∘ primitive_poses[k]`` (``pose`` the identity
when absent). MoveIt's shapes map as: a box's ``dimensions`` are its full sizes (x, y, z); a
cylinder's are ``[height, radius]``, its axis along its local z (as armplan's cylinder); a
sphere's are ``[radius]``. Quaternions are read and written x, y, z, w. Meshes, planes, cones,
octomaps and objects attached to the robot do not convert.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any, Final

import numpy as np
import pinocchio as pin

from moveit.exceptions import (
    MessageFormatError,
    MoveItError,
    UnsupportedFrameError,
    UnsupportedShapeError,
)
from moveit.fields import child, field, items, mapping, number, numbers, text

DEFAULT_INFLUENCE: Final = 0.05
"""Distance below which a converted obstacle repels [m]."""
DEFAULT_FRAMES: Final = ("", "world", "panda_link0")
"""Frames an object's pose may be given in: the planning frame (``""``, ``world``) and the
Panda's base, which stands at the world's origin."""
SHAPES: Final = ("box", "cylinder", "sphere")
"""The ``SolidPrimitive`` types that convert."""
SHAPE_NUMBERS: Final = {1: "box", 2: "sphere", 3: "cylinder"}
"""``shape_msgs/SolidPrimitive`` type constants of the shapes that convert."""
ADD: Final = 0
"""``CollisionObject.operation`` of an object added to the scene."""
TOLERANCE: Final = 1e-9
"""How far a transform of the robot's base may be from the identity [m] or [rad]."""


@dataclass(frozen=True)
class WorldConversion:
    """A planning scene converted.

    Attributes:
        world: The world in armplan's world file format (``spheres`` empty, every primitive
            in ``obstacles``); :meth:`planners.World.from_dict` reads it.
        ids: The MoveIt id of each obstacle's collision object, in ``obstacles`` order (an
            object of several primitives gives several obstacles of the same id).
    """

    world: dict[str, Any]
    ids: tuple[str, ...]


def _vector(value: object, path: str, names: str) -> tuple[float, ...]:
    """A list of ``len(names)`` numbers, or a mapping with those keys (``{x: .., y: ..}``)."""
    if isinstance(value, Mapping):
        return tuple(number(field(value, n, path), child(path, n)) for n in names)
    return numbers(value, path, len(names))


def _pose(value: object, path: str) -> pin.SE3:
    """A ``geometry_msgs/Pose`` (position [m], orientation x, y, z, w) as a transform.

    An absent position is the origin and an absent orientation no rotation; the orientation is
    normalized (as MoveIt does).
    """
    pose = mapping(value, path)
    position = pose.get("position")
    orientation = pose.get("orientation")
    where = np.zeros(3)
    if position is not None:
        where = np.array(_vector(position, child(path, "position"), "xyz"))
    rotation = np.eye(3)
    if orientation is not None:
        at = child(path, "orientation")
        x, y, z, w = _vector(orientation, at, "xyzw")
        norm = math.sqrt(x * x + y * y + z * z + w * w)
        if norm < 1e-6:
            raise MessageFormatError(
                f"{at} = {[x, y, z, w]} is not allowed; it must be a quaternion x, y, z, w of "
                "non-zero norm",
                at,
            )
        rotation = pin.Quaternion(w / norm, x / norm, y / norm, z / norm).toRotationMatrix()
    return pin.SE3(rotation, where)


def _frame(obj: Mapping[str, object], path: str, frames: Sequence[str]) -> None:
    header = obj.get("header")
    if header is None:
        return
    at = child(path, "header")
    frame_id = mapping(header, at).get("frame_id", "")
    at = child(at, "frame_id")
    frame = text(frame_id, at)
    if frame not in frames:
        raise UnsupportedFrameError(at, frame, frames)


def _shape_name(value: object, path: str) -> str:
    if isinstance(value, int) and not isinstance(value, bool) and value in SHAPE_NUMBERS:
        return SHAPE_NUMBERS[value]
    if isinstance(value, str) and value in SHAPES:
        return value
    raise UnsupportedShapeError(f"{path} = {value!r} is not supported", path, SHAPES)


def _obstacle(
    primitive: Mapping[str, object], path: str, placement: pin.SE3, influence: float
) -> dict[str, Any]:
    """One primitive at ``placement`` in the world file format."""
    kind = _shape_name(field(primitive, "type", path), child(path, "type"))
    at = child(path, "dimensions")
    count = {"box": 3, "cylinder": 2, "sphere": 1}[kind]
    dims = numbers(field(primitive, "dimensions", path), at, count)
    if not all(d > 0.0 for d in dims):
        raise MessageFormatError(f"{at} = {list(dims)} is not allowed; every size must be > 0", at)
    position = [float(v) for v in placement.translation]
    if kind == "sphere":
        return {"type": "sphere", "radius": dims[0], "position": position, "influence": influence}
    quat = pin.Quaternion(placement.rotation)
    quat.normalize()
    out: dict[str, Any] = {"type": kind}
    if kind == "box":
        out["size"] = list(dims)
    else:
        out["radius"], out["length"] = dims[1], dims[0]
    out.update(
        position=position,
        orientation=[float(v) for v in quat.coeffs()],
        influence=influence,
    )
    return out


def _check_robot_state(scene: Mapping[str, object]) -> None:
    """Refuse a scene whose robot carries objects or whose base is not at the world origin."""
    if scene.get("robot_state") is None:
        return
    state = mapping(scene["robot_state"], "robot_state")
    at = child("robot_state", "attached_collision_objects")
    if items(state.get("attached_collision_objects"), at):
        raise MessageFormatError(
            f"{at} must be empty: objects attached to the robot are not converted", at
        )
    if state.get("multi_dof_joint_state") is None:
        return
    at = child("robot_state", "multi_dof_joint_state")
    multi = mapping(state["multi_dof_joint_state"], at)
    at = child(at, "transforms")
    for i, transform in enumerate(items(multi.get("transforms"), at)):
        where = child(at, i)
        tf = mapping(transform, where)
        moved = _pose({"position": tf.get("translation"), "orientation": tf.get("rotation")}, where)
        if not moved.isIdentity(TOLERANCE):
            raise MessageFormatError(
                f"{where} must be the identity: a robot base away from the world origin is "
                "not converted",
                where,
            )


def scene_to_world(
    scene: Mapping[str, Any],
    influence: float = DEFAULT_INFLUENCE,
    frames: Sequence[str] = DEFAULT_FRAMES,
) -> WorldConversion:
    """The obstacles of a ``moveit_msgs/PlanningScene`` as armplan's world.

    Args:
        scene: The planning scene as parsed YAML (e.g. ``yaml.safe_load``).
        influence: Distance below which each obstacle repels [m], > 0.
        frames: Frames an object's ``header.frame_id`` may name (the world's and the robot
            base's, which must coincide).

    Raises:
        MessageFormatError: A field is missing or malformed, an object is not added
            (``operation`` other than ADD), or the robot carries objects or is moved.
        UnsupportedShapeError: A primitive type other than box, cylinder and sphere, a mesh,
            a plane or an octomap.
        UnsupportedFrameError: An object in another frame.
        MoveItError: ``influence`` is not > 0.
    """
    if not (math.isfinite(influence) and influence > 0.0):
        raise MoveItError(f"influence = {influence!r} is not allowed; it must be > 0", "influence")
    scene = mapping(scene, "")
    _check_robot_state(scene)
    world = mapping(scene.get("world", {}), "world")
    octomap = world.get("octomap")
    if isinstance(octomap, Mapping) and isinstance(octomap.get("octomap"), Mapping):
        at = "world.octomap.octomap.data"
        if items(octomap["octomap"].get("data"), at):
            raise UnsupportedShapeError(f"{at} is not supported", at, SHAPES)
    objects = items(world.get("collision_objects"), "world.collision_objects")
    obstacles: list[dict[str, Any]] = []
    ids: list[str] = []
    for i, raw in enumerate(objects):
        path = f"world.collision_objects[{i}]"
        obj = mapping(raw, path)
        name = text(field(obj, "id", path), child(path, "id"))
        _frame(obj, path, frames)
        operation = obj.get("operation", ADD)
        if operation != ADD:
            at = child(path, "operation")
            raise MessageFormatError(f"{at} = {operation!r} is not allowed; choose {ADD} (ADD)", at)
        for key in ("meshes", "planes"):
            at = child(path, key)
            if items(obj.get(key), at):
                raise UnsupportedShapeError(f"{at} is not supported", child(at, 0), SHAPES)
        placed = _pose(obj["pose"], child(path, "pose")) if "pose" in obj else pin.SE3.Identity()
        primitives = items(obj.get("primitives"), child(path, "primitives"))
        at = child(path, "primitive_poses")
        poses = items(obj.get("primitive_poses"), at)
        if len(poses) != len(primitives):
            raise MessageFormatError(
                f"{at} must have one pose per primitive ({len(primitives)}), got {len(poses)}", at
            )
        for k, primitive in enumerate(primitives):
            where = child(child(path, "primitives"), k)
            local = _pose(poses[k], child(at, k))
            obstacles.append(_obstacle(mapping(primitive, where), where, placed * local, influence))
            ids.append(name)
    return WorldConversion({"spheres": [], "obstacles": obstacles}, tuple(ids))
