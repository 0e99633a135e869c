"""Objects a robot holds, and the collision pairs that are never checked.

An attached object is one or more coal shapes posed in the frame of one of the robot's links: it
becomes collision geometry of the robot, on that link's joint, named ``<id>_<k>`` (its ``k``-th
shape). Every planner, the inverse kinematics and the safety filter then keep it clear of the
world (one row per shape and obstacle, as for the robot's own bodies) and, with self-collision,
of every body of the robot except those of its own link and of its ``touch_links``.

An allowed collision is a pair of names that is never checked: two links (their bodies' self
pairs are left out), a link and an attached object, two attached objects, or either of them and
an obstacle of the world (those rows are left out of the whole-body distances, see
:data:`robots.scene.UNCHECKED_DISTANCE`). A name is matched against the robot's links first,
then the attached objects' ids; any other name must be an obstacle of the world the robot is
used in (:meth:`robots.Robot.check_obstacle_names`).
"""

from __future__ import annotations

import json
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

import coal
import numpy as np
import pinocchio as pin

from robots.exceptions import (
    AttachmentError,
    DuplicateObjectIdError,
    UnknownLinkError,
)


@dataclass(frozen=True)
class AttachedShape:
    """One shape of an attached object.

    Attributes:
        geometry: The coal shape, in its own frame.
        placement: Pose of the shape's frame in the frame of the object's link.
    """

    geometry: coal.CollisionGeometry
    placement: pin.SE3


@dataclass(frozen=True)
class AttachedObject:
    """An object the robot holds, rigidly fixed to one of its links.

    Attributes:
        id: Unique name of the object (not the name of a link).
        link_name: The link that holds it (a link, i.e. a body frame, of the robot's model).
        shapes: Its shapes, each posed in the link's frame (one at least).
        touch_links: Links whose bodies it may touch (e.g. the fingers that grasp it); the
            bodies of ``link_name`` are never checked against it either.
    """

    id: str
    link_name: str
    shapes: tuple[AttachedShape, ...]
    touch_links: tuple[str, ...] = ()


def _shape_key(shape: AttachedShape) -> dict[str, object]:
    """What identifies a shape: its kind, its dimensions and its pose."""
    geometry = shape.geometry
    kind = type(geometry).__name__
    values: object
    if isinstance(geometry, coal.Box):
        values = [float(v) for v in geometry.halfSide]
    elif isinstance(geometry, coal.Sphere):
        values = [float(geometry.radius)]
    elif isinstance(geometry, coal.Capsule | coal.Cylinder | coal.Cone):
        values = [float(geometry.radius), float(geometry.halfLength)]
    elif isinstance(geometry, coal.ConvexBase):
        values = np.asarray(geometry.points(), dtype=float).reshape(-1).tolist()
    else:  # a shape without parameters read here: by identity
        values = f"object {id(geometry)}"
    pose = np.asarray(shape.placement.homogeneous, dtype=float)[:3].reshape(-1).tolist()
    return {"kind": kind, "values": values, "placement": pose}


@dataclass(frozen=True)
class CollisionRules:
    """The objects a robot holds and the pairs of names that are never checked.

    Attributes:
        attached_objects: The held objects, in order.
        allowed_collisions: Pairs of names (links, attached object ids or world obstacles)
            that are never checked against each other.
        key: What identifies the rules in a robot's variant (e.g. the canonical JSON of a
            request's fields); built from the rules themselves if empty.
    """

    attached_objects: tuple[AttachedObject, ...] = ()
    allowed_collisions: tuple[tuple[str, str], ...] = ()
    key: str = field(default="")

    def __post_init__(self) -> None:
        if not self.key and not self.empty:
            described = {
                "attached_objects": [
                    {
                        "id": o.id,
                        "link_name": o.link_name,
                        "shapes": [_shape_key(s) for s in o.shapes],
                        "touch_links": list(o.touch_links),
                    }
                    for o in self.attached_objects
                ],
                "allowed_collisions": [list(p) for p in self.allowed_collisions],
            }
            key = json.dumps(described, sort_keys=True, separators=(",", ":"))
            object.__setattr__(self, "key", key)

    @property
    def empty(self) -> bool:
        """Whether the rules hold nothing: no object and no allowed pair."""
        return not self.attached_objects and not self.allowed_collisions


@dataclass(frozen=True)
class CollisionLayout:
    """What a robot's rules make of its collision geometry.

    Attributes:
        objects: The geometry objects to append to the robot's collision model, in order.
        self_pairs: Every self pair of the robot with the rules, sorted.
        allowed_rows: Per name that is neither a link nor an attached object (a world
            obstacle), the collision bodies allowed to touch it (indices into the collision
            model with the objects appended).
        outside: ``(field, name)`` of every such name, for the check against a world.
    """

    objects: tuple[pin.GeometryObject, ...]
    self_pairs: tuple[tuple[int, int], ...]
    allowed_rows: Mapping[str, frozenset[int]]
    outside: tuple[tuple[str, str], ...]


def link_names(model: pin.Model) -> tuple[str, ...]:
    """The links of a model: its body frames, in the model's order."""
    return tuple(str(f.name) for f in model.frames if f.type == pin.FrameType.BODY)


def _checked_objects(
    robot: str, model: pin.Model, collision: pin.GeometryModel, rules: CollisionRules
) -> None:
    """Check the objects' ids, links and touch links.

    Raises:
        DuplicateObjectIdError: An id given twice, the name of a link, or whose geometry
            names are taken.
        UnknownLinkError: A ``link_name`` or touch link that is not a link of the model.
        AttachmentError: An object without shapes.
    """
    links = link_names(model)
    known = set(links)
    taken = {str(g.name) for g in collision.geometryObjects}
    first: dict[str, int] = {}
    for i, obj in enumerate(rules.attached_objects):
        where = f"attached_objects[{i}]"
        if obj.id in first:
            raise DuplicateObjectIdError(
                f"{where}.id = {obj.id!r} is the id of attached_objects[{first[obj.id]}]; give "
                "every attached object its own id",
                f"{where}.id",
                obj.id,
            )
        if obj.id in known:
            raise DuplicateObjectIdError(
                f"{where}.id = {obj.id!r} is the name of a link of {robot}; an attached "
                "object's id must differ from every link name",
                f"{where}.id",
                obj.id,
            )
        first[obj.id] = i
        if obj.link_name not in known:
            raise UnknownLinkError(f"{where}.link_name", obj.link_name, robot, links)
        for k, touch in enumerate(obj.touch_links):
            if touch not in known:
                raise UnknownLinkError(f"{where}.touch_links[{k}]", touch, robot, links)
        if not obj.shapes:
            raise AttachmentError(
                f"{where}.shapes is empty; an attached object needs one shape at least",
                f"{where}.shapes",
                obj.id,
            )
        for k in range(len(obj.shapes)):
            name = f"{obj.id}_{k}"
            if name in taken:
                raise DuplicateObjectIdError(
                    f"{where}.id = {obj.id!r}: its shape {k} would be named {name!r}, the "
                    "name of another collision body; choose another id",
                    f"{where}.id",
                    obj.id,
                )
            taken.add(name)


def lay_out(
    robot: str,
    model: pin.Model,
    collision: pin.GeometryModel,
    self_pairs: Sequence[tuple[int, int]],
    rules: CollisionRules,
) -> CollisionLayout:
    """The geometry, self pairs and allowed obstacle rows of a robot with ``rules``.

    Args:
        robot: The robot's name, for errors.
        model: Its kinematic model.
        collision: Its collision model without the objects (left as it is).
        self_pairs: Its self pairs without the rules (indices into ``collision``).
        rules: The objects and allowed pairs.

    Raises:
        DuplicateObjectIdError: An id given twice, the name of a link, or whose geometry
            names are taken.
        UnknownLinkError: A ``link_name`` or touch link that is not a link of the model.
        AttachmentError: An object without shapes.
    """
    _checked_objects(robot, model, collision, rules)
    frames = model.frames
    body_link = [str(frames[g.parentFrame].name) for g in collision.geometryObjects]
    links = set(link_names(model))
    n0 = len(body_link)
    objects: list[pin.GeometryObject] = []
    shapes_of: dict[str, list[int]] = {}
    owner: list[int] = []  # the object of every appended geometry
    for i, obj in enumerate(rules.attached_objects):
        frame_id = model.getFrameId(obj.link_name, pin.FrameType.BODY)
        frame = frames[frame_id]
        for k, shape in enumerate(obj.shapes):
            placement = frame.placement * shape.placement
            objects.append(
                pin.GeometryObject(
                    f"{obj.id}_{k}", int(frame.parentJoint), int(frame_id), placement,
                    shape.geometry,
                )
            )  # fmt: skip
            shapes_of.setdefault(obj.id, []).append(n0 + len(owner))
            owner.append(i)

    def bodies(name: str) -> list[int]:
        if name in links:
            return [b for b in range(n0) if body_link[b] == name]
        return shapes_of[name]

    allowed: set[frozenset[str]] = set()
    allowed_rows: dict[str, set[int]] = {}
    outside: list[tuple[str, str]] = []
    for k, pair in enumerate(rules.allowed_collisions):
        inside = [n in links or n in shapes_of for n in pair]
        for s, name in enumerate(pair):
            if not inside[s]:
                outside.append((f"allowed_collisions[{k}][{s}]", name))
        if all(inside):
            allowed.add(frozenset(pair))
        elif any(inside):
            mine, other = pair if inside[0] else pair[::-1]
            allowed_rows.setdefault(other, set()).update(bodies(mine))
    pairs = {
        (a, b) for a, b in self_pairs if frozenset((body_link[a], body_link[b])) not in allowed
    }
    for g, i in enumerate(owner, start=n0):
        obj = rules.attached_objects[i]
        spared = {obj.link_name, *obj.touch_links}
        for b in range(n0):
            link = body_link[b]
            if link not in spared and frozenset((link, obj.id)) not in allowed:
                pairs.add((b, g))
        for h, j in enumerate(owner[: g - n0], start=n0):
            other = rules.attached_objects[j].id
            if j != i and frozenset((obj.id, other)) not in allowed:
                pairs.add((h, g))
    return CollisionLayout(
        objects=tuple(objects),
        self_pairs=tuple(sorted(pairs)),
        allowed_rows={name: frozenset(rows) for name, rows in allowed_rows.items()},
        outside=tuple(outside),
    )
