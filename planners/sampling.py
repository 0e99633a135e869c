"""Evenly spread samples of a path: the key frames of animations and figures."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray


def frame_indices(n: int, max_frames: int) -> NDArray[np.int64]:
    """Indices of at most ``max_frames`` points spread evenly over ``n``, first and last kept.

    Args:
        n: Number of points of the path.
        max_frames: Largest number of indices wanted.

    Raises:
        ValueError: ``n`` or ``max_frames`` is below 1.
    """
    if n < 1 or max_frames < 1:
        raise ValueError(f"need n >= 1 and max_frames >= 1, got {n} and {max_frames}")
    return np.unique(np.linspace(0, n - 1, min(n, max_frames)).round().astype(np.int64))


def arclength_indices(path: NDArray[np.float64], max_frames: int) -> NDArray[np.int64]:
    """Indices of at most ``max_frames`` points spread evenly along a path's arc length.

    Descent paths move fast at first and crawl near the goal; sampling by distance travelled
    rather than by step shows the motion evenly. First and last points are always kept; a path
    that does not move falls back to :func:`frame_indices`.

    Args:
        path: Points of the path, shape (N, d) (configurations or positions).
        max_frames: Largest number of indices wanted.

    Raises:
        ValueError: An empty path or ``max_frames`` below 1.
    """
    pts = np.asarray(path, dtype=float).reshape(len(path), -1)
    n = len(pts)
    if n < 1 or max_frames < 1:
        raise ValueError(f"need a non-empty path and max_frames >= 1, got {n} and {max_frames}")
    along = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(pts, axis=0), axis=1))])
    if not along[-1] > 0.0:
        return frame_indices(n, max_frames)
    targets = np.linspace(0.0, along[-1], min(n, max_frames))
    right = np.searchsorted(along, targets).clip(1, n - 1)
    left = right - 1
    nearest = np.where(targets - along[left] <= along[right] - targets, left, right)
    nearest[0], nearest[-1] = 0, n - 1
    return np.unique(nearest.astype(np.int64))
