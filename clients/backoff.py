"""How long a client waits before it sends a request again: exponential, capped, with jitter."""

from __future__ import annotations

import random
from dataclasses import dataclass, field
from typing import Final

BACKOFF_BASE_S: Final = 0.05
"""Longest wait before the first retry [s]; it doubles with each further one."""
BACKOFF_MAX_S: Final = 2.0
"""Longest wait before any retry [s]."""


@dataclass(frozen=True)
class Backoff:
    """Waits before retries: up to ``base_s × 2^(n−1)``, at most ``max_s``, in its upper half.

    Each wait is drawn uniformly in ``[ceiling / 2, ceiling]`` ("equal jitter"): never
    shorter than half the ceiling, so that retries thin out, and spread, so that the clients
    a restarted router or a full worker turned away at the same moment do not all come back at
    the same moment.

    Attributes:
        base_s: Ceiling of the first wait [s].
        max_s: Largest ceiling [s].
        rng: The random numbers of the jitter (the client's own, never the global generator).
    """

    base_s: float = BACKOFF_BASE_S
    max_s: float = BACKOFF_MAX_S
    rng: random.Random = field(default_factory=random.Random)

    def ceiling(self, retry: int) -> float:
        """Longest wait before retry number ``retry`` (1 for the first) [s]."""
        return min(self.max_s, self.base_s * 2.0 ** max(0, retry - 1))

    def delay(self, retry: int) -> float:
        """The wait before retry number ``retry`` (1 for the first) [s], jittered."""
        ceiling = self.ceiling(retry)
        return self.rng.uniform(ceiling / 2.0, ceiling)
