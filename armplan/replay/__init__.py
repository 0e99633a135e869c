"""Replay bundles: a plan request with its reply, versions and file hashes, planned again.

:func:`save_bundle` writes what ``armplan plan --save FILE`` keeps;
:func:`replay.compare.replay` (its own module: it loads the planners) plans the request again
in this process (with the bundle's world, edited or not) and says whether the answer is
identical, equal within a tolerance (and where it first differs) or different, and which
versions and file hashes changed.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import lazy_loader

if TYPE_CHECKING:
    from armplan.replay.bundle import BUNDLE_FORMAT, Bundle, BundleError, load_bundle, save_bundle

__all__ = ["BUNDLE_FORMAT", "Bundle", "BundleError", "load_bundle", "save_bundle"]

__getattr__, __dir__, _ = lazy_loader.attach(
    __name__,
    submodules=["bundle", "compare"],
    submod_attrs={
        "bundle": ["BUNDLE_FORMAT", "Bundle", "BundleError", "load_bundle", "save_bundle"],
    },
)
"""Public names and submodules, imported when first read: importing the package imports none
of its modules."""
