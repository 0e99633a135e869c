"""Replay bundles: a plan request with its reply, versions and file hashes, planned again.

:func:`save_bundle` writes what ``armplan plan --save FILE`` keeps;
:func:`replay.compare.replay` (its own module: it loads the planners) plans the request again
in this process (with the bundle's world, edited or not) and says whether the answer is
identical, equal within a tolerance (and where it first differs) or different, and which
versions and file hashes changed.
"""

from __future__ import annotations

from importlib import import_module
from importlib.util import find_spec
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from armplan.replay.bundle import BUNDLE_FORMAT, Bundle, BundleError, load_bundle, save_bundle

_EXPORTS: dict[str, str] = {
    "BUNDLE_FORMAT": "armplan.replay.bundle",
    "Bundle": "armplan.replay.bundle",
    "BundleError": "armplan.replay.bundle",
    "load_bundle": "armplan.replay.bundle",
    "save_bundle": "armplan.replay.bundle",
}
"""Public name → the module that defines it, imported when first read: importing the package
imports none of its modules."""

__all__ = ["BUNDLE_FORMAT", "Bundle", "BundleError", "load_bundle", "save_bundle"]


def __getattr__(name: str) -> Any:
    """Import a public name, or a submodule, on first use (PEP 562)."""
    module = _EXPORTS.get(name)
    if module is None:
        if find_spec(f"{__name__}.{name}") is None:
            raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
        return import_module(f"{__name__}.{name}")
    value = getattr(import_module(module), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted({*globals(), *_EXPORTS})
