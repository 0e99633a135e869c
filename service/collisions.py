"""A request's attached objects and allowed collisions, as :class:`robots.CollisionRules`.

The shapes of an attached object are obstacles of the world format, read by
:meth:`planners.World.from_dict` (so that every solid the worlds take is held the same way),
each posed in the frame of the object's link. A request's rules are identified by
:func:`rules_key`, the canonical JSON of its two fields, so that a robot holding them is loaded
once (see :meth:`service.planning.PlanExecutor.robot`).
"""

from __future__ import annotations

import json
from collections.abc import Mapping, Sequence
from typing import Any, Final

import coal
import numpy as np

import planners
import robots
from service.errors import InvalidAttachedShapeError
from service.protocol import AttachedObjectSpec

HELD_KINDS: Final = ("box", "sphere", "capsule", "cylinder", "cone", "mesh")
"""The obstacle types an attached object's shapes may have (solids: no plane)."""
FLAT_TOLERANCE: Final = 1e-9
"""Smallest extent of a held mesh across its thinnest direction, relative to its largest."""


def rules_key(
    attached: Sequence[AttachedObjectSpec] | None, allowed: Sequence[Sequence[str]] | None
) -> str:
    """The canonical JSON of a request's ``attached_objects`` and ``allowed_collisions``.

    Empty when the request has neither; two requests whose fields hold the same values (keys
    in any order) have the same key.
    """
    if not attached and not allowed:
        return ""
    content = {
        "attached_objects": [o.model_dump() for o in attached or ()],
        "allowed_collisions": [list(p) for p in allowed or ()],
    }
    return json.dumps(content, sort_keys=True, separators=(",", ":"))


def _hull(geometry: coal.CollisionGeometry, field: str) -> coal.CollisionGeometry:
    """A held mesh's convex hull (coal's signed distances need convex shapes).

    Raises:
        InvalidAttachedShapeError: Fewer than 4 vertices, or all of them on one plane.
    """
    vertices = np.array(geometry.vertices(), dtype=np.float64)
    extents = (
        np.linalg.svd(vertices - vertices.mean(axis=0), compute_uv=False)
        if len(vertices) >= 4
        else np.zeros(3)
    )
    if not extents[0] > 0.0 or extents[-1] <= FLAT_TOLERANCE * extents[0]:
        raise InvalidAttachedShapeError(
            f"{field}.vertices are flat or fewer than 4: a held mesh is its convex hull, which "
            "must enclose a volume",
            f"{field}.vertices",
        )
    geometry.buildConvexHull(True, "Qt")
    hull: coal.CollisionGeometry = geometry.convex
    return hull


def attached_shape(data: Mapping[str, Any], field: str) -> robots.AttachedShape:
    """One shape of an attached object, from the world format.

    Args:
        data: The shape: an obstacle of the world format, posed in the link's frame.
        field: Its path in the request, e.g. ``attached_objects[0].shapes[1]``.

    Raises:
        InvalidAttachedShapeError: A shape the world format refuses, or one that is not a
            solid (a plane, a hollow sphere).
    """
    kind = data.get("type")
    if kind not in HELD_KINDS:
        raise InvalidAttachedShapeError(
            f"{field}.type = {kind!r} is not allowed; an attached shape is a solid: choose one "
            f"of: {', '.join(HELD_KINDS)}",
            f"{field}.type",
            HELD_KINDS,
        )
    if kind == "sphere" and data.get("hollow", False):
        raise InvalidAttachedShapeError(
            f"{field}.hollow = true is not allowed; an attached sphere is filled",
            f"{field}.hollow",
        )
    try:
        world = planners.World.from_dict({"spheres": [], "obstacles": [dict(data)]})
    except planners.WorldFormatError as exc:
        where = "obstacles[0]"
        message, path = str(exc), exc.field
        message = field + message[len(where) :] if message.startswith(where) else message
        path = field + path[len(where) :] if path.startswith(where) else field
        raise InvalidAttachedShapeError(message, path) from exc
    solid = (world.spheres or world.solids)[0]
    geometry = solid.shape()
    if kind == "mesh":
        geometry = _hull(geometry, field)
    return robots.AttachedShape(geometry, solid.placement())


def collision_rules(
    attached: Sequence[AttachedObjectSpec] | None,
    allowed: Sequence[Sequence[str]] | None,
    key: str | None = None,
) -> robots.CollisionRules:
    """The rules of a request's ``attached_objects`` and ``allowed_collisions``.

    Args:
        attached: The request's attached objects.
        allowed: The request's allowed pairs.
        key: Their :func:`rules_key`, if known.

    Raises:
        InvalidAttachedShapeError: A shape the world format refuses, or one that is not a
            solid.
    """
    objects = tuple(
        robots.AttachedObject(
            id=o.id,
            link_name=o.link_name,
            shapes=tuple(
                attached_shape(shape, f"attached_objects[{i}].shapes[{k}]")
                for k, shape in enumerate(o.shapes)
            ),
            touch_links=tuple(o.touch_links),
        )
        for i, o in enumerate(attached or ())
    )
    pairs = tuple((str(a), str(b)) for a, b in allowed or ())
    return robots.CollisionRules(
        objects, pairs, key if key is not None else rules_key(attached, allowed)
    )


def obstacle_labels(world: planners.World) -> list[str]:
    """The names of a world's obstacles (:meth:`planners.World.label`), in its order."""
    return [world.label(i) for i in range(len(world.spheres) + len(world.solids))]


def check_names(robot: robots.Robot, world: planners.World) -> None:
    """Check that the allowed collisions of ``robot`` name obstacles of ``world``.

    Raises:
        robots.UnknownObjectNameError: A name that is no link, no attached object and no
            obstacle of ``world``.
    """
    if robot.collision_rules.allowed_collisions:
        robot.check_obstacle_names(obstacle_labels(world))
