"""What a world may hold, and the worlds that ship: read by the wire protocol without coal.

:mod:`planners.world` builds worlds within these caps.
"""

from importlib import resources
from typing import Final

DEFAULT_INFLUENCE: Final = 0.05
"""Distance below which an obstacle repels when its ``influence`` is omitted [m]."""
MAX_MESH_VERTICES: Final = 6_000
"""Most vertices of one mesh obstacle (three per triangle when no vertex is shared)."""
MAX_MESH_TRIANGLES: Final = 2_000
"""Most triangles of one mesh obstacle. A mesh's whole-body rows are one per body and flat
piece (:meth:`Solid.pieces`): a curved mesh of 1,500 triangles (800 pieces) gives the Panda
13,600 rows, a scene of 140 MB built in 0.7 s; the build grows faster than the square of the
pieces (Pinocchio adds one geometry object at a time)."""
MAX_WORLD_TRIANGLES: Final = 2_000
"""Most mesh triangles of one world, all its meshes together."""
MAX_NAME_LENGTH: Final = 128
"""Longest name of an obstacle [characters]."""


def shipped_worlds() -> list[str]:
    """Names of the worlds that ship with armplan, sorted."""
    folder = resources.files("planners") / "worlds"
    return sorted(p.name[: -len(".json")] for p in folder.iterdir() if p.name.endswith(".json"))
