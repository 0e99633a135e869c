"""The exception base of the viewer package."""

from __future__ import annotations


class ViewerError(RuntimeError):
    """Base class of the errors raised by the viewer package."""
