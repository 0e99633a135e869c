"""A ``moveit_msgs/PlanningScene`` as armplan's world: its collision objects, held objects and ACM.

Each shape ``k`` of ``world.collision_objects[i]`` becomes one obstacle of the world file
format (:mod:`planners.world`), posed at ``pose ∘ primitive_poses[k]`` (``mesh_poses``,
``plane_poses`` likewise; ``pose`` the identity when absent) and named by the object's ``id``
(``id#k`` when the object has several shapes). MoveIt's shapes map as: a box's ``dimensions``
are its full sizes (x, y, z); a cylinder's and a cone's are ``[height, radius]``, the axis
along the local z (a cone's tip at +z, its bounding box centred); a sphere's are ``[radius]``;
a mesh keeps its triangles (at most :data:`MAX_MESH_TRIANGLES` each); a plane ``a x + b y +
c z + d = 0`` keeps its coefficients in the world frame. Quaternions are read and written
x, y, z, w.

``operation`` is applied in order as MoveIt does: ADD puts the object (replacing one of the
same id), APPEND adds shapes to it (creating it if absent), MOVE gives it a new ``pose``
(its shapes keep their poses relative to it), REMOVE takes it away (an empty ``id`` takes
every object away). A scene with ``is_diff: true`` applies to a base scene (a shared world's
objects); otherwise it replaces it.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from dataclasses import field as dataclass_field
from typing import Any, Final

import numpy as np
import pinocchio as pin

from armplan.moveit.exceptions import (
    InvalidObjectError,
    MessageFormatError,
    MoveItError,
    UnsupportedFrameError,
    UnsupportedShapeError,
)
from armplan.moveit.fields import child, field, items, mapping, number, numbers, text
from planners.world import DEFAULT_INFLUENCE as DEFAULT_INFLUENCE
from planners.world import MAX_MESH_TRIANGLES as MAX_MESH_TRIANGLES

DEFAULT_FRAMES: Final = ("", "world", "panda_link0")
"""Frames an object's pose may be given in: the planning frame (``""``, ``world``) and the
Panda's base, which stands at the world's origin."""
SHAPES: Final = ("box", "sphere", "cylinder", "cone", "mesh", "plane")
"""The shapes that convert."""
SHAPE_NUMBERS: Final = {1: "box", 2: "sphere", 3: "cylinder", 4: "cone"}
"""``shape_msgs/SolidPrimitive`` type constants of the primitives that convert (PRISM, 5,
does not)."""
PRIMITIVES: Final = ("box", "sphere", "cylinder", "cone")
"""The ``SolidPrimitive`` types that convert."""
OPERATIONS: Final = {0: "ADD", 1: "REMOVE", 2: "APPEND", 3: "MOVE"}
"""``CollisionObject.operation`` values and their names."""
TOLERANCE: Final = 1e-9
"""How far a transform of the robot's base may be from the identity [m] or [rad]."""
SHAPE_SEPARATOR: Final = "#"
"""Separates an object's id from its shape's index in an obstacle's name (``shelf#2``)."""


@dataclass(frozen=True)
class Shape:
    """One shape of a collision object, posed relative to the object.

    Attributes:
        obstacle: The shape in the world file format, without pose, name or influence
            (``{"type": "box", "size": [...]}``, a plane's ``coefficients`` in the object's
            frame).
        local: The shape's pose in the object's frame.
    """

    obstacle: Mapping[str, Any]
    local: pin.SE3


@dataclass(frozen=True)
class SceneObject:
    """A collision object of a scene.

    Attributes:
        id: Its id.
        pose: Its pose in the world.
        shapes: Its shapes, posed relative to ``pose``.
    """

    id: str
    pose: pin.SE3
    shapes: tuple[Shape, ...]


@dataclass(frozen=True)
class WorldConversion:
    """A planning scene's world converted.

    Attributes:
        world: The world in armplan's world file format (``spheres`` empty, every shape in
            ``obstacles``, each named); :meth:`planners.World.from_dict` reads it.
        ids: The MoveIt id of each obstacle's collision object, in ``obstacles`` order (an
            object of several shapes gives several obstacles of the same id).
        objects: The scene's objects by id, in the order they were added.
        warnings: What was changed or left out, a sentence each.
    """

    world: dict[str, Any]
    ids: tuple[str, ...]
    objects: Mapping[str, SceneObject] = dataclass_field(default_factory=dict)
    warnings: tuple[str, ...] = ()

    def obstacle_names(self, object_id: str) -> list[str]:
        """The names of the obstacles of object ``object_id`` (none if it is not held)."""
        return [
            o["name"]
            for o, i in zip(self.world["obstacles"], self.ids, strict=True)
            if i == object_id
        ]


def _vector(value: object, path: str, names: str) -> tuple[float, ...]:
    """A list of ``len(names)`` numbers, or a mapping with those keys (``{x: .., y: ..}``)."""
    if isinstance(value, Mapping):
        return tuple(number(field(value, n, path), child(path, n)) for n in names)
    return numbers(value, path, len(names))


def quaternion_rotation(value: object, path: str) -> np.ndarray:
    """A ``geometry_msgs/Quaternion`` (x, y, z, w) as a rotation matrix, normalized.

    A zero quaternion is no rotation (as MoveIt reads an empty one).

    Raises:
        MessageFormatError: Not four finite numbers.
    """
    x, y, z, w = _vector(value, path, "xyzw")
    norm = math.sqrt(x * x + y * y + z * z + w * w)
    if norm == 0.0:
        return np.eye(3)
    if norm < 1e-6:
        raise MessageFormatError(
            f"{path} = {[x, y, z, w]} is not allowed; it must be a quaternion x, y, z, w of "
            "non-zero norm",
            path,
        )
    out: np.ndarray = pin.Quaternion(w / norm, x / norm, y / norm, z / norm).toRotationMatrix()
    return out


def pose(value: object, path: str) -> pin.SE3:
    """A ``geometry_msgs/Pose`` (position [m], orientation x, y, z, w) as a transform.

    An absent position is the origin and an absent (or all-zero) orientation no rotation;
    the orientation is normalized (as MoveIt does).
    """
    message = mapping(value, path)
    position = message.get("position")
    orientation = message.get("orientation")
    where = np.zeros(3)
    if position is not None:
        where = np.array(_vector(position, child(path, "position"), "xyz"))
    rotation = np.eye(3)
    if orientation is not None:
        rotation = quaternion_rotation(orientation, child(path, "orientation"))
    return pin.SE3(rotation, where)


def check_frame(message: Mapping[str, object], path: str, frames: Sequence[str]) -> str:
    """The ``header.frame_id`` of ``message`` ("" when absent), if it is one of ``frames``.

    Raises:
        UnsupportedFrameError: Another frame.
    """
    header = message.get("header")
    if header is None:
        return ""
    at = child(path, "header")
    frame_id = mapping(header, at).get("frame_id", "")
    at = child(at, "frame_id")
    frame = text(frame_id, at)
    if frame not in frames:
        raise UnsupportedFrameError(at, frame, frames)
    return frame


def _primitive(primitive: Mapping[str, object], path: str) -> dict[str, Any]:
    """A ``shape_msgs/SolidPrimitive`` in the world file format (no pose)."""
    value = field(primitive, "type", path)
    at = child(path, "type")
    if isinstance(value, int) and not isinstance(value, bool) and value in SHAPE_NUMBERS:
        kind = SHAPE_NUMBERS[value]
    elif isinstance(value, str) and value.lower() in PRIMITIVES:
        kind = value.lower()
    else:
        raise UnsupportedShapeError(f"{at} = {value!r} is not supported", at, PRIMITIVES)
    at = child(path, "dimensions")
    count = {"box": 3, "cylinder": 2, "cone": 2, "sphere": 1}[kind]
    dims = numbers(field(primitive, "dimensions", path), at, count)
    if not all(d > 0.0 for d in dims):
        raise MessageFormatError(f"{at} = {list(dims)} is not allowed; every size must be > 0", at)
    if kind == "sphere":
        return {"type": "sphere", "radius": dims[0]}
    if kind == "box":
        return {"type": "box", "size": list(dims)}
    return {"type": kind, "radius": dims[1], "length": dims[0]}


def _mesh(mesh: Mapping[str, object], path: str) -> dict[str, Any]:
    """A ``shape_msgs/Mesh`` in the world file format (no pose)."""
    at = child(path, "vertices")
    vertices = [
        list(_vector(v, child(at, i), "xyz"))
        for i, v in enumerate(items(field(mesh, "vertices", path), at))
    ]
    at = child(path, "triangles")
    raw = items(field(mesh, "triangles", path), at)
    if len(raw) > MAX_MESH_TRIANGLES:
        raise MessageFormatError(
            f"{at} has {len(raw)} triangles, above the cap of {MAX_MESH_TRIANGLES}", at
        )
    if not raw or len(vertices) < 3:
        raise MessageFormatError(f"{path} must have at least one triangle and 3 vertices", path)
    triangles: list[list[int]] = []
    for i, t in enumerate(raw):
        where = child(at, i)
        corners = mapping(t, where).get("vertex_indices") if isinstance(t, Mapping) else t
        where = child(where, "vertex_indices") if isinstance(t, Mapping) else where
        values = items(corners, where)
        ok = len(values) == 3 and all(
            isinstance(v, int) and not isinstance(v, bool) and 0 <= v < len(vertices)
            for v in values
        )
        if not ok:
            raise MessageFormatError(
                f"{where} = {values!r} is not allowed; it must be 3 vertex indices in "
                f"[0, {len(vertices) - 1}]",
                where,
            )
        triangles.append([int(v) for v in values])  # type: ignore[call-overload]
    return {"type": "mesh", "vertices": vertices, "triangles": triangles}


def _plane(plane: Mapping[str, object], path: str) -> dict[str, Any]:
    """A ``shape_msgs/Plane`` in the world file format (no pose)."""
    at = child(path, "coef")
    a, b, c, d = numbers(field(plane, "coef", path), at, 4)
    if math.sqrt(a * a + b * b + c * c) < 1e-9:
        raise MessageFormatError(
            f"{at} = {[a, b, c, d]} is not allowed; its normal (a, b, c) must not be zero", at
        )
    return {"type": "plane", "coefficients": [a, b, c, d]}


def _shapes(obj: Mapping[str, object], path: str) -> list[Shape]:
    """Every shape of a collision object, in the order primitives, meshes, planes."""
    out: list[Shape] = []
    parts = (("primitives", "primitive_poses", _primitive), ("meshes", "mesh_poses", _mesh),
             ("planes", "plane_poses", _plane))  # fmt: skip
    for key, poses_key, read in parts:
        shapes = items(obj.get(key), child(path, key))
        at = child(path, poses_key)
        poses = items(obj.get(poses_key), at)
        if len(poses) > len(shapes):
            raise MessageFormatError(
                f"{at} has {len(poses)} poses for {len(shapes)} {key}; give at most one per "
                f"{key[:-1]} (a missing one is the identity)",
                at,
            )
        for k, raw in enumerate(shapes):
            where = child(child(path, key), k)
            local = pose(poses[k], child(at, k)) if k < len(poses) else pin.SE3.Identity()
            out.append(Shape(read(mapping(raw, where), where), local))
    return out


def _shape_poses(obj: Mapping[str, object], path: str) -> list[pin.SE3]:
    """The shape poses a message gives (``primitive_poses``, ``mesh_poses``, ``plane_poses``)."""
    out = []
    for key in ("primitive_poses", "mesh_poses", "plane_poses"):
        at = child(path, key)
        out += [pose(p, child(at, k)) for k, p in enumerate(items(obj.get(key), at))]
    return out


def _empty_pose(message: Mapping[str, object]) -> bool:
    """Whether a message gives no object pose (absent, or ROS's all-zero default)."""
    raw = message.get("pose")
    if raw is None:
        return True
    if not isinstance(raw, Mapping):
        return False
    values = [raw.get("position"), raw.get("orientation")]
    flat: list[object] = []
    for value in values:
        if isinstance(value, Mapping):
            flat += list(value.values())
        elif isinstance(value, list | tuple):
            flat += list(value)
    return all(isinstance(v, int | float) and v == 0 for v in flat)


def _placed(shape: Shape, placement: pin.SE3, name: str, influence: float) -> dict[str, Any]:
    """One shape at ``placement`` (the world pose of its frame) in the world file format."""
    out = dict(shape.obstacle)
    if out["type"] == "plane":
        a, b, c, d = out["coefficients"]
        normal = np.array([a, b, c], dtype=float)
        scale = float(np.linalg.norm(normal))
        normal /= scale
        point = -d / scale * normal  # the plane's point nearest its frame's origin
        world_normal = placement.rotation @ normal
        world_point = placement.act(point)
        coefficients = [*world_normal.tolist(), float(-world_normal @ world_point)]
        return {"type": "plane", "coefficients": coefficients, "name": name, "influence": influence}
    position = [float(v) for v in placement.translation]
    if out["type"] == "sphere":
        return {**out, "position": position, "name": name, "influence": influence}
    quat = pin.Quaternion(placement.rotation)
    quat.normalize()
    return {
        **out,
        "position": position,
        "orientation": [float(v) for v in quat.coeffs()],
        "name": name,
        "influence": influence,
    }


def obstacles_of(obj: SceneObject, influence: float) -> list[dict[str, Any]]:
    """The obstacles of one object, in the world file format, named after it."""
    several = len(obj.shapes) > 1
    return [
        _placed(
            shape,
            obj.pose * shape.local,
            f"{obj.id}{SHAPE_SEPARATOR}{k}" if several else obj.id,
            influence,
        )
        for k, shape in enumerate(obj.shapes)
    ]


def object_of(
    message: Mapping[str, object], path: str, frames: Sequence[str], reference: pin.SE3
) -> SceneObject:
    """A ``moveit_msgs/CollisionObject`` as an object; ``reference`` places its header frame.

    Raises:
        MessageFormatError: A field missing or malformed.
        UnsupportedShapeError: A shape that does not convert.
        UnsupportedFrameError: A header frame not in ``frames``.
    """
    name = text(field(message, "id", path), child(path, "id"))
    check_frame(message, path, frames)
    shapes = _shapes(message, path)
    if _empty_pose(message):
        if len(shapes) == 1:  # MoveIt's reading: the one shape's pose is the object's
            return SceneObject(name, reference * shapes[0].local,
                               (Shape(shapes[0].obstacle, pin.SE3.Identity()),))  # fmt: skip
        placed = pin.SE3.Identity()
    else:
        placed = pose(message["pose"], child(path, "pose"))
    return SceneObject(name, reference * placed, tuple(shapes))


def operation_of(
    message: Mapping[str, object],
    path: str,
    allowed: Mapping[int, str] = OPERATIONS,
    where: str = "",
) -> int:
    """A collision object's ``operation`` (a number or its name), one of ``allowed``.

    Args:
        message: The collision object.
        path: Its field's path.
        allowed: The operations that apply, by number.
        where: Said after "is not allowed" (e.g. `` for a held object``).

    Raises:
        MessageFormatError: Another value.
    """
    value = message.get("operation", 0)
    if isinstance(value, str) and value.upper() in allowed.values():
        return next(k for k, v in allowed.items() if v == value.upper())
    if isinstance(value, bool) or not isinstance(value, int) or value not in allowed:
        at = child(path, "operation")
        names = ", ".join(f"{k} ({v})" for k, v in allowed.items())
        raise MessageFormatError(
            f"{at} = {value!r} is not allowed{where}; choose one of: {names}", at
        )
    return value


def apply_objects(
    objects: dict[str, SceneObject],
    messages: Sequence[object],
    path: str,
    frames: Sequence[str],
) -> None:
    """Apply ``world.collision_objects`` to ``objects`` (by id, in insertion order), in order.

    Raises:
        InvalidObjectError: A MOVE or REMOVE of an object that is not there.
        MessageFormatError: A field missing or malformed.
        UnsupportedShapeError: A shape that does not convert.
        UnsupportedFrameError: A header frame not in ``frames``.
    """
    for i, raw in enumerate(messages):
        where = child(path, i)
        message = mapping(raw, where)
        operation = operation_of(message, where)
        name = text(field(message, "id", where), child(where, "id"))
        if operation == 1:  # REMOVE
            if not name:
                objects.clear()
            elif objects.pop(name, None) is None:
                raise InvalidObjectError(child(where, "id"), name, list(objects))
            continue
        if operation == 3:  # MOVE
            held = objects.get(name)
            if held is None:
                raise InvalidObjectError(child(where, "id"), name, list(objects))
            check_frame(message, where, frames)
            moved = (
                held.pose if _empty_pose(message) else pose(message["pose"], child(where, "pose"))
            )
            shapes = held.shapes
            new_poses = _shape_poses(message, where)
            if new_poses:
                if len(new_poses) != len(shapes):
                    raise MessageFormatError(
                        f"{where} moves {len(new_poses)} shapes of object {name!r}, which has "
                        f"{len(shapes)}; give one pose per shape or none",
                        where,
                    )
                shapes = tuple(Shape(s.obstacle, p) for s, p in zip(shapes, new_poses, strict=True))
            objects[name] = SceneObject(name, moved, shapes)
            continue
        held = objects.get(name)
        if operation == 2 and held is not None:  # APPEND: new shapes posed on the held object
            added = tuple(_shapes(message, where))
            check_frame(message, where, frames)
            objects[name] = SceneObject(name, held.pose, held.shapes + added)
            continue
        obj = object_of(message, where, frames, pin.SE3.Identity())
        if not obj.shapes:
            raise MessageFormatError(
                f"{where} adds object {name!r} without a shape; give primitives, meshes or planes",
                where,
            )
        objects[name] = obj  # an ADD of a held id replaces it


def objects_of_world(
    world: Mapping[str, Any], poses: Mapping[str, pin.SE3]
) -> dict[str, SceneObject]:
    """The objects of a world in the world file format (e.g. a shared world), by id.

    An obstacle named ``id`` or ``id#k`` is a shape of object ``id``; an unnamed one is object
    ``obstacle <i>``. An object's pose is ``poses[id]`` (the identity when absent); its shapes
    keep their world poses.
    """
    objects: dict[str, list[dict[str, Any]]] = {}
    for i, raw in enumerate(list(world.get("spheres", [])) + list(world.get("obstacles", []))):
        data = dict(raw)
        name = str(data.pop("name", f"obstacle {i}"))
        head, sep, tail = name.rpartition(SHAPE_SEPARATOR)
        object_id = head if sep and tail.isdigit() else name
        objects.setdefault(object_id, []).append(data)
    out: dict[str, SceneObject] = {}
    for object_id, shapes in objects.items():
        frame = poses.get(object_id, pin.SE3.Identity())
        kept = []
        for data in shapes:
            data.pop("influence", None)
            placement = placement_of(data)
            for key in ("position", "center", "orientation", "rpy"):
                data.pop(key, None)
            kept.append(Shape(data, frame.actInv(placement)))
        out[object_id] = SceneObject(object_id, frame, tuple(kept))
    return out


def placement_of(data: Mapping[str, Any]) -> pin.SE3:
    """The pose of an obstacle of the world file format.

    Its ``position`` (or ``center``) and ``orientation`` (x, y, z, w) or ``rpy``; the identity
    for what is absent.
    """
    where = data.get("position", data.get("center", (0.0, 0.0, 0.0)))
    position = np.array([*where, 0.0][:3] if len(where) == 2 else where, dtype=float)
    rotation = np.eye(3)
    if data.get("orientation") is not None:
        x, y, z, w = data["orientation"]
        rotation = pin.Quaternion(w, x, y, z).normalized().toRotationMatrix()
    elif data.get("rpy") is not None:
        rotation = pin.rpy.rpyToMatrix(*data["rpy"])
    return pin.SE3(rotation, position)


def _check_robot_base(scene: Mapping[str, object]) -> None:
    """Refuse a scene whose robot's base is not at the world origin."""
    state = scene.get("robot_state")
    if state is None:
        return
    state = mapping(state, "robot_state")
    if state.get("multi_dof_joint_state") is None:
        return
    at = child("robot_state", "multi_dof_joint_state")
    multi = mapping(state["multi_dof_joint_state"], at)
    at = child(at, "transforms")
    for i, transform in enumerate(items(multi.get("transforms"), at)):
        where = child(at, i)
        tf = mapping(transform, where)
        moved = pose({"position": tf.get("translation"), "orientation": tf.get("rotation")}, where)
        if not moved.isIdentity(TOLERANCE):
            raise UnsupportedFrameError(where, "a moved robot base", ["the identity"])


def scene_to_world(
    scene: Mapping[str, Any],
    influence: float = DEFAULT_INFLUENCE,
    frames: Sequence[str] = DEFAULT_FRAMES,
    base: Mapping[str, SceneObject] | None = None,
) -> WorldConversion:
    """The obstacles of a ``moveit_msgs/PlanningScene`` as armplan's world.

    Args:
        scene: The planning scene as parsed YAML or JSON.
        influence: Distance below which each obstacle repels [m], > 0.
        frames: Frames an object's ``header.frame_id`` may name (the world's and the robot
            base's, which must coincide).
        base: The objects a scene with ``is_diff: true`` applies to (none if omitted); a
            scene without ``is_diff`` replaces them.

    Raises:
        MessageFormatError: A field is missing or malformed, or an octomap with data.
        UnsupportedShapeError: A shape that does not convert (a prism).
        UnsupportedFrameError: An object in another frame, or the robot's base moved.
        InvalidObjectError: A MOVE or REMOVE of an object that is not there.
        MoveItError: ``influence`` is not > 0.
    """
    if not (math.isfinite(influence) and influence > 0.0):
        raise MoveItError(f"influence = {influence!r} is not allowed; it must be > 0", "influence")
    scene = mapping(scene, "")
    _check_robot_base(scene)
    is_diff = scene.get("is_diff", False)
    if not isinstance(is_diff, bool):
        raise MessageFormatError(
            f"is_diff = {is_diff!r} is not allowed; it must be a bool", "is_diff"
        )
    world = mapping(scene.get("world") or {}, "world")
    octomap = world.get("octomap")
    if isinstance(octomap, Mapping) and isinstance(octomap.get("octomap"), Mapping):
        at = "world.octomap.octomap.data"
        if items(octomap["octomap"].get("data"), at):
            raise UnsupportedShapeError(f"{at} is not supported", at, SHAPES)
    objects: dict[str, SceneObject] = dict(base) if (is_diff and base) else {}
    messages = items(world.get("collision_objects"), "world.collision_objects")
    apply_objects(objects, messages, "world.collision_objects", frames)
    return world_of(objects, influence)


def world_of(
    objects: Mapping[str, SceneObject], influence: float, warnings: Sequence[str] = ()
) -> WorldConversion:
    """The world of ``objects``, in their order, each obstacle named after its object."""
    obstacles: list[dict[str, Any]] = []
    ids: list[str] = []
    for obj in objects.values():
        placed = obstacles_of(obj, influence)
        obstacles += placed
        ids += [obj.id] * len(placed)
    world = {"spheres": [], "obstacles": obstacles}
    return WorldConversion(world, tuple(ids), dict(objects), tuple(warnings))
