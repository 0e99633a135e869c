"""Plan a bundle's request again and say how the answer compares, and what changed."""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from enum import StrEnum
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from armplan.replay.bundle import Bundle
from armplan.selftest.versions import installed_versions
from service.planning import PlanExecutor
from service.protocol import PlanResponse
from service.provenance import canonical_sha256, sha256_file

TOLERANCE = 1e-9
"""Largest joint difference of two paths that are equal within the tolerance [rad] or [m]."""
VOLATILE: dict[str, Any] = {
    "worker": True,
    "planning_time_s": True,
    "viewer_url": True,
    "viewer_ttl_s": True,
    "provenance": True,
    "trajectory": {"timing_s"},
}
"""Fields of a reply that differ between two computations of the same plan."""


class Verdict(StrEnum):
    """How the replayed answer compares with the bundle's."""

    IDENTICAL = "identical"
    """Every field equal (wall times, worker and provenance left out)."""
    WITHIN_TOLERANCE = "within_tolerance"
    """The same status and steps, every path point within the tolerance."""
    DIFFERENT = "different"
    """Another status or number of steps, or a path point beyond the tolerance."""


@dataclass(frozen=True)
class ReplayReport:
    """The outcome of :func:`replay`.

    Attributes:
        verdict: How the answers compare.
        reason: One sentence on it, with the numbers.
        first_difference: Index of the first path point that differs (beyond the tolerance
            when different), or ``None`` if none does.
        largest_difference: Largest joint difference over the common path points [rad].
        changed_versions: Distribution → (bundle's version, installed version), where they
            differ.
        changed_files: One line per file whose hash differs or that is gone.
        world_changed: Whether the bundle's world is not the world it was planned in.
        reply: The replayed reply.
    """

    verdict: Verdict
    reason: str
    first_difference: int | None
    largest_difference: float
    changed_versions: dict[str, tuple[str, str]]
    changed_files: tuple[str, ...]
    world_changed: bool
    reply: PlanResponse


def _path(reply: PlanResponse) -> NDArray[np.float64]:
    return np.array([[math.nan if v is None else v for v in p] for p in reply.path], dtype=float)


def _point_differences(a: NDArray[np.float64], b: NDArray[np.float64]) -> NDArray[np.float64]:
    """Largest joint difference of each common point of two paths (``inf`` where not finite)."""
    n = min(len(a), len(b))
    out: NDArray[np.float64] = np.nan_to_num(np.abs(a[:n] - b[:n]), nan=math.inf).max(
        axis=1, initial=0.0
    )
    return out


def _first_beyond(diff: NDArray[np.float64], lengths_differ: bool, limit: float) -> int | None:
    """The first point whose difference is above ``limit``.

    Past the common points if none is but the lengths differ; ``None`` if neither.
    """
    beyond = np.flatnonzero(diff > limit)
    if beyond.size:
        return int(beyond[0])
    return diff.size if lengths_differ else None


def replay(
    bundle: Bundle, *, tolerance: float = TOLERANCE, executor: PlanExecutor | None = None
) -> ReplayReport:
    """Plan ``bundle``'s request again here, with the bundle's world, and compare.

    Args:
        bundle: The bundle.
        tolerance: Largest joint difference of paths equal within the tolerance [rad].
        executor: The executor that plans (a fresh one if ``None``).

    Raises:
        Exception: The request is refused now (:func:`service.errors.error_detail` gives the
            code), e.g. a robot no longer installed.
    """
    saved = bundle.provenance
    old = bundle.response
    request = {**bundle.request, "world": saved.world, "provenance": True, "visualize": False}
    planner = executor if executor is not None else PlanExecutor("replay")
    new = planner.plan(json.dumps(request).encode())
    now = installed_versions()
    changed_versions = {
        name: (saved.versions.get(name, "absent"), now.get(name, "absent"))
        for name in sorted({*saved.versions, *now})
        if saved.versions.get(name, "absent") != now.get(name, "absent")
    }
    current = {} if new.provenance is None else {(f.role, f.path): f for f in new.provenance.files}
    changed_files = []
    for f in saved.files:
        if f.role == "world":
            path = Path(f.path)
            digest = sha256_file(path) if path.is_file() else None
        else:
            found = current.get((f.role, f.path))
            digest = None if found is None else found.sha256
        if digest is None:
            changed_files.append(f"{f.role} {f.path}: not read now")
        elif digest != f.sha256:
            changed_files.append(f"{f.role} {f.path}: {f.sha256[:12]} → {digest[:12]}")
    world_changed = canonical_sha256(saved.world) != saved.world_sha256
    if world_changed:
        changed_files.append(
            f"the bundle's world: {saved.world_sha256[:12]} → {canonical_sha256(saved.world)[:12]}"
        )
    a, b = _path(old), _path(new)
    diff, lengths_differ = _point_differences(a, b), len(a) != len(b)
    largest = float(diff.max(initial=0.0))
    if old.model_dump(exclude=VOLATILE) == new.model_dump(exclude=VOLATILE):
        verdict, first = Verdict.IDENTICAL, None
        reason = f"identical: {new.status} in {new.steps} steps"
    elif old.status == new.status and old.steps == new.steps and largest <= tolerance:
        verdict, first = Verdict.WITHIN_TOLERANCE, _first_beyond(diff, lengths_differ, 0.0)
        reason = (
            f"equal within {tolerance:g}: {new.status} in {new.steps} steps, the paths first "
            f"differ at point {first} (largest difference {largest:.3g})"
        )
    else:
        verdict, first = Verdict.DIFFERENT, _first_beyond(diff, lengths_differ, tolerance)
        where = "" if first is None else f", the paths first differ at point {first}"
        reason = (
            f"different: {old.status} in {old.steps} steps before, {new.status} in "
            f"{new.steps} steps now{where} (largest difference {largest:.3g})"
        )
    return ReplayReport(
        verdict, reason, first, largest, changed_versions, tuple(changed_files), world_changed, new
    )
