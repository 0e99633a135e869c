"""Link outlines of the planar two-link arm and the meshes built from them.

The outlines are given in each link's own frame [m]; each polygon is closed by mirroring its
points across the x axis. The collision and visual meshes are prisms extruded from a convex
decomposition of each outline, so that coal can compute signed distances against them.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from numpy.typing import NDArray

LINK1_HALF: tuple[tuple[float, float], ...] = ((0.0, -1.11), (5.0, -0.511))
LINK2_HALF: tuple[tuple[float, float], ...] = (
    (0.0, -0.47),
    (3.97, -0.5),
    (4.17, -0.75),
    (5.38, -0.97),
    (5.61, -0.5),
    (4.5, -0.313),
)
THICKNESS = 0.2
"""Extrusion thickness of the link prisms along z [m]."""


def closed_outline(half: tuple[tuple[float, float], ...]) -> NDArray[np.float64]:
    """Close a half outline by mirroring it across the x axis.

    Args:
        half: Points of the lower half, in order [m].

    Returns:
        The closed polygon as an (n, 2) array, counter-clockwise.
    """
    lower = np.asarray(half, dtype=float)
    upper = lower[::-1] * np.array([1.0, -1.0])
    return np.vstack([lower, upper])


def link1_outline() -> NDArray[np.float64]:
    """Closed outline of link 1 in its own frame [m]."""
    return closed_outline(LINK1_HALF)


def link2_outline() -> NDArray[np.float64]:
    """Closed outline of link 2 in its own frame [m]."""
    return closed_outline(LINK2_HALF)


def convex_pieces() -> dict[str, NDArray[np.float64]]:
    """Convex decomposition of both outlines, keyed by mesh name.

    Link 1 is convex. Link 2 is a shaft, a palm and two jaws.
    """
    p = np.asarray(LINK2_HALF)
    m = p * np.array([1.0, -1.0])
    return {
        "link1": link1_outline(),
        "link2_shaft": np.array([p[0], p[1], m[1], m[0]]),
        "link2_palm": np.array([p[1], p[2], p[5], m[5], m[2], m[1]]),
        "link2_jaw_lower": np.array([p[2], p[3], p[4], p[5]]),
        "link2_jaw_upper": np.array([m[5], m[4], m[3], m[2]]),
    }


def is_convex_ccw(polygon: NDArray[np.float64]) -> bool:
    """Whether a polygon is convex with its points in counter-clockwise order."""
    edges = np.roll(polygon, -1, axis=0) - polygon
    nxt = np.roll(edges, -1, axis=0)
    cross = edges[:, 0] * nxt[:, 1] - edges[:, 1] * nxt[:, 0]
    return bool(np.all(cross > 0.0))


def prism_triangles(polygon: NDArray[np.float64], thickness: float) -> NDArray[np.float64]:
    """Triangles of a convex prism extruded symmetrically along z.

    Args:
        polygon: Convex polygon, counter-clockwise, (n, 2) [m].
        thickness: Extent along z [m].

    Returns:
        An (m, 3, 3) array of outward-facing triangles [m].
    """
    h = thickness / 2.0
    n = len(polygon)
    bottom = np.column_stack([polygon, np.full(n, -h)])
    top = np.column_stack([polygon, np.full(n, h)])
    tris = []
    for i in range(1, n - 1):
        tris.append([top[0], top[i], top[i + 1]])
        tris.append([bottom[0], bottom[i + 1], bottom[i]])
    for i in range(n):
        j = (i + 1) % n
        tris.append([bottom[i], bottom[j], top[j]])
        tris.append([bottom[i], top[j], top[i]])
    return np.asarray(tris)


def stl_text(name: str, triangles: NDArray[np.float64]) -> str:
    """ASCII STL of a triangle soup."""
    lines = [f"solid {name}"]
    for tri in triangles:
        normal = np.cross(tri[1] - tri[0], tri[2] - tri[0])
        normal = normal / np.linalg.norm(normal)
        lines.append(f"  facet normal {normal[0]:.6g} {normal[1]:.6g} {normal[2]:.6g}")
        lines.append("    outer loop")
        lines.extend(f"      vertex {v[0]:.6g} {v[1]:.6g} {v[2]:.6g}" for v in tri)
        lines.append("    endloop")
        lines.append("  endfacet")
    lines.append(f"endsolid {name}")
    return "\n".join(lines) + "\n"


def write_meshes(folder: Path) -> list[Path]:
    """Write one STL prism per convex piece into a folder.

    Args:
        folder: Destination folder, created if missing.

    Returns:
        The paths written.
    """
    folder.mkdir(parents=True, exist_ok=True)
    paths = []
    for name, polygon in convex_pieces().items():
        path = folder / f"{name}.stl"
        path.write_text(stl_text(name, prism_triangles(polygon, THICKNESS)))
        paths.append(path)
    return paths


if __name__ == "__main__":
    for written in write_meshes(Path(__file__).parent / "urdf" / "meshes"):
        print(written)
