"""Objects the robot holds (``attached_collision_objects``) and the allowed-collision matrix.

An attached object's shapes are posed in its link's frame: a header ``frame_id`` that is the
link itself gives them there; the world's frame (also an empty ``frame_id``) or another link's
places them by the robot's start state. An attached object whose id is a world object takes
that object off the world (its shapes too when the message has none), as MoveIt's attach does;
a detach (REMOVE) puts it back where the start state holds it.

The allowed-collision matrix (``entry_names`` × ``entry_values``, and ``default_entry_*``: a
name allowed with every other) becomes armplan's ``allowed_collisions``: pairs of robot links,
held objects' ids and world obstacles' names that are never checked.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import pinocchio as pin

from armplan.moveit.exceptions import InvalidLinkError, InvalidObjectError, MessageFormatError
from armplan.moveit.fields import child, field, items, mapping, text
from armplan.moveit.scene import (
    SceneObject,
    Shape,
    WorldConversion,
    check_frame,
    object_of,
    obstacles_of,
    operation_of,
)

ADD, REMOVE, APPEND = 0, 1, 2
"""``CollisionObject.operation`` values that apply to a held object."""
FramePlacement = Callable[[str], pin.SE3]
"""The world pose of a robot link's frame at the start state."""


@dataclass(frozen=True)
class Attachment:
    """An object held by a link.

    Attributes:
        object: The object, its pose relative to the link's frame.
        link_name: The link that holds it.
        touch_links: Links it may touch (its own link always may).
    """

    object: SceneObject
    link_name: str
    touch_links: tuple[str, ...]

    def native(self, influence: float) -> dict[str, Any]:
        """The attachment in armplan's request format (``attached_objects[]``)."""
        shapes = []
        for shape in obstacles_of(self.object, influence):
            shape.pop("name", None)
            shapes.append(shape)
        return {
            "id": self.object.id,
            "link_name": self.link_name,
            "shapes": shapes,
            "touch_links": list(self.touch_links),
        }


def attachments(
    messages: Sequence[tuple[object, str]],
    links: Sequence[str],
    world_frames: Sequence[str],
    placement: FramePlacement,
    world: dict[str, SceneObject],
) -> list[Attachment]:
    """The held objects of ``attached_collision_objects`` lists, in order.

    Args:
        messages: Each list with its field's path (the scene's ``robot_state`` and the
            request's ``start_state``).
        links: The robot's links.
        world_frames: The frames that are the world's.
        placement: The start state's link frames.
        world: The scene's world objects, by id: one attached by id alone leaves it.

    Raises:
        InvalidLinkError: A ``link_name`` or touch link that the robot does not have.
        InvalidObjectError: A detach (REMOVE) of an object that is not held, or an attach by
            id of an object the world does not hold.
        UnsupportedFrameError: A header frame that is neither the world's nor a link's.
        MessageFormatError: A field missing or malformed.
    """
    held: dict[str, Attachment] = {}
    frames = [*world_frames, *links]
    for values, path in messages:
        for i, raw in enumerate(items(values, path)):
            where = child(path, i)
            message = mapping(raw, where)
            at = child(where, "object")
            obj_message = mapping(field(message, "object", where), at)
            operation = attach_operation(obj_message, at)
            name = text(field(obj_message, "id", at), child(at, "id"))
            link = text(message.get("link_name", ""), child(where, "link_name"))
            if operation == REMOVE:
                _detach(held, name, link, child(at, "id"), placement, world)
                continue
            if link not in links:
                raise InvalidLinkError(child(where, "link_name"), link, links)
            touch = _touch_links(message, where, links)
            frame = check_frame(obj_message, at, frames)
            reference = (
                pin.SE3.Identity()
                if frame == link
                else _frame(frame, link, world_frames, placement)
            )
            obj = object_of(obj_message, at, frames, reference)
            taken = world.pop(name, None)  # a held object leaves the world, as MoveIt's attach
            if not obj.shapes:
                if taken is None:
                    raise InvalidObjectError(child(at, "id"), name, list(world))
                obj = SceneObject(name, placement(link).actInv(taken.pose), taken.shapes)
            before = held.get(name)
            if operation == APPEND and before is not None:
                shapes = before.object.shapes + tuple(
                    Shape(s.obstacle, before.object.pose.actInv(obj.pose) * s.local)
                    for s in obj.shapes
                )  # fmt: skip
                obj = SceneObject(name, before.object.pose, shapes)
                touch = [*before.touch_links, *touch]
            held[name] = Attachment(obj, link, tuple(dict.fromkeys(touch)))
    return list(held.values())


def attach_operation(message: Mapping[str, object], path: str) -> int:
    """An attached object's ``operation``: ADD, REMOVE (a detach) or APPEND.

    Raises:
        MessageFormatError: Another value (MOVE does not apply to a held object).
    """
    allowed = {ADD: "ADD", REMOVE: "REMOVE", APPEND: "APPEND"}
    return operation_of(message, path, allowed, " for a held object")


def _touch_links(message: Mapping[str, object], path: str, links: Sequence[str]) -> list[str]:
    """An attached object's ``touch_links``, each a link of the robot."""
    at = child(path, "touch_links")
    touch = []
    for k, t in enumerate(items(message.get("touch_links"), at)):
        touch_link = text(t, child(at, k))
        if touch_link not in links:
            raise InvalidLinkError(child(at, k), touch_link, links)
        touch.append(touch_link)
    return touch


def _detach(
    held: dict[str, Attachment],
    name: str,
    link: str,
    path: str,
    placement: FramePlacement,
    world: dict[str, SceneObject],
) -> None:
    """Detach ``name`` (every object of ``link``, or every object, when empty) into the world.

    Raises:
        InvalidObjectError: ``name`` is not held.
    """
    if name and name not in held:
        raise InvalidObjectError(path, name, list(held))
    names = [name] if name else [k for k, h in held.items() if not link or h.link_name == link]
    for key in names:
        attachment = held.pop(key)
        pose = placement(attachment.link_name) * attachment.object.pose
        world[key] = SceneObject(key, pose, attachment.object.shapes)


def _frame(
    frame: str, link: str, world_frames: Sequence[str], placement: FramePlacement
) -> pin.SE3:
    """The pose of ``frame`` relative to ``link`` at the start state."""
    at_link = placement(link)
    if frame in world_frames:
        return at_link.inverse()
    return at_link.actInv(placement(frame))


def _entries(values: object, path: str, size: int) -> list[list[bool]]:
    """``entry_values`` as rows of bools (a row is ``{enabled: [...]}`` or a plain list)."""
    rows = items(values, path)
    if len(rows) != size:
        raise MessageFormatError(
            f"{path} must have one row per entry name ({size}), got {len(rows)}", path
        )
    out: list[list[bool]] = []
    for i, row in enumerate(rows):
        where = child(path, i)
        if isinstance(row, Mapping):
            row = row.get("enabled")
            where = child(where, "enabled")
        cells = items(row, where)
        if len(cells) != size or not all(isinstance(c, bool) for c in cells):
            raise MessageFormatError(f"{where} must be {size} bools", where)
        out.append([bool(c) for c in cells])
    return out


def allowed_pairs(
    scene: Mapping[str, Any],
    links: Sequence[str],
    world: WorldConversion,
    held: Sequence[Attachment],
) -> tuple[list[list[str]], list[str]]:
    """The allowed-collision matrix's pairs as armplan's ``allowed_collisions``, with warnings.

    A world object's id stands for each of its obstacles; names the scene does not hold are
    left out (with a warning), as are pairs of two world objects (never checked).

    Raises:
        MessageFormatError: A malformed matrix.
    """
    matrix = scene.get("allowed_collision_matrix")
    if matrix is None:
        return [], []
    path = "allowed_collision_matrix"
    matrix = mapping(matrix, path)
    at = child(path, "entry_names")
    names = [text(n, child(at, i)) for i, n in enumerate(items(matrix.get("entry_names"), at))]
    rows = _entries(matrix.get("entry_values"), child(path, "entry_values"), len(names))
    at = child(path, "default_entry_names")
    defaults = [
        text(n, child(at, i)) for i, n in enumerate(items(matrix.get("default_entry_names"), at))
    ]
    at = child(path, "default_entry_values")
    default_values = items(matrix.get("default_entry_values"), at)
    if len(default_values) != len(defaults) or not all(isinstance(v, bool) for v in default_values):
        raise MessageFormatError(f"{at} must have one bool per default entry name", at)
    robot_side = [*links, *(h.object.id for h in held)]
    expand: dict[str, list[str]] = {n: [n] for n in robot_side}
    for object_id in world.objects:
        expand.setdefault(object_id, world.obstacle_names(object_id))
    unknown = sorted({n for n in (*names, *defaults) if n not in expand})
    pairs: set[tuple[str, str]] = set()

    def allow(a: str, b: str) -> None:
        if a == b or a not in expand or b not in expand:
            return
        if a not in robot_side and b not in robot_side:
            return
        for x in expand[a]:
            for y in expand[b]:
                pairs.add((min(x, y), max(x, y)))

    for i, a in enumerate(names):
        for j in range(i + 1, len(names)):
            if rows[i][j] or rows[j][i]:
                allow(a, names[j])
    for name, value in zip(defaults, default_values, strict=True):
        if value:
            for other in expand:
                allow(name, other)
    warnings = []
    if unknown:
        warnings.append(
            "allowed_collision_matrix: "
            + ", ".join(unknown)
            + " are neither links of the robot nor objects of the scene; left out"
        )
    return [list(p) for p in sorted(pairs)], warnings
