"""Cancelling a plan in progress from another thread."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

DEFAULT_REASON = "the plan was cancelled"


class CancelFlag:
    """Asks a plan to stop at its next step, from any thread.

    The descent loops read it once per step, where they read the compute deadline: the Python
    loop through :attr:`is_set`, the compiled loops the value of :attr:`array` directly (no
    lock, no GIL). A plan that sees it set ends ``cancelled`` with its path so far.

    Attributes:
        array: One int64 value, non-zero once set (what the compiled loops read).
        reason: Why the plan was cancelled (set with the flag).
    """

    __slots__ = ("array", "reason")

    def __init__(self) -> None:
        self.array: NDArray[np.int64] = np.zeros(1, dtype=np.int64)
        self.reason = DEFAULT_REASON

    def set(self, reason: str = DEFAULT_REASON) -> None:
        """Ask the plan to stop.

        Args:
            reason: Why, in a few words (the plan's reason quotes it).
        """
        self.reason = reason
        self.array[0] = 1

    @property
    def is_set(self) -> bool:
        """Whether the plan was asked to stop."""
        return bool(self.array[0])
