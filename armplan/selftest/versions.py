"""Versions of armplan and of the libraries its answers depend on, as installed."""

from __future__ import annotations

import functools
import importlib.metadata

DISTRIBUTIONS = (
    "armplan",
    "pin",
    "coal",
    "osqp",
    "eclipse-zenoh",
    "numpy",
    "scipy",
    "toppra",
    "ompl",
    "example-robot-data",
)
"""The distributions whose versions are reported."""


@functools.cache
def _versions() -> tuple[tuple[str, str], ...]:
    """Read once per process: the versions of what this process has loaded."""
    out = []
    for name in DISTRIBUTIONS:
        try:
            out.append((name, importlib.metadata.version(name)))
        except importlib.metadata.PackageNotFoundError:
            out.append((name, "absent"))
    return tuple(out)


def installed_versions() -> dict[str, str]:
    """Each of :data:`DISTRIBUTIONS` with its installed version (``absent`` if it is not)."""
    return dict(_versions())
