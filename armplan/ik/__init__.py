"""Inverse kinematics: a configuration that reaches a goal, clear of obstacles and of itself.

Each attempt is a CLF-CBF descent (:class:`planners.ClfCbfPlanner`) from one seed, polished by
damped Gauss-Newton steps under the same barrier rows, and verified independently before it is
returned; a position beyond the sum of the frame's links (:func:`reach`) is refused at once.
:func:`cartesian_path` moves a link along straight segments through poses, one damped Newton
solve per step (:mod:`ik.cartesian`). Imports only :mod:`robots`, :mod:`goals` and
:mod:`planners` among the project's packages.
"""

from __future__ import annotations

from importlib import import_module
from importlib.util import find_spec
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from armplan.ik.cartesian import (
        CartesianParams,
        CartesianPath,
        CartesianStatus,
        PathChecker,
        absolute_jump,
        cartesian_path,
        link_frame,
        links,
        relative_jump,
    )
    from armplan.ik.exceptions import (
        CartesianParameterError,
        IkError,
        PathTooLongError,
        UnknownLinkError,
    )
    from armplan.ik.solver import IkAttempt, IkParams, IkResult, IkStatus, Reach, reach, solve_ik

_EXPORTS: dict[str, str] = {
    "CartesianParams": "armplan.ik.cartesian",
    "CartesianPath": "armplan.ik.cartesian",
    "CartesianStatus": "armplan.ik.cartesian",
    "PathChecker": "armplan.ik.cartesian",
    "absolute_jump": "armplan.ik.cartesian",
    "cartesian_path": "armplan.ik.cartesian",
    "link_frame": "armplan.ik.cartesian",
    "links": "armplan.ik.cartesian",
    "relative_jump": "armplan.ik.cartesian",
    "CartesianParameterError": "armplan.ik.exceptions",
    "IkError": "armplan.ik.exceptions",
    "PathTooLongError": "armplan.ik.exceptions",
    "UnknownLinkError": "armplan.ik.exceptions",
    "IkAttempt": "armplan.ik.solver",
    "IkParams": "armplan.ik.solver",
    "IkResult": "armplan.ik.solver",
    "IkStatus": "armplan.ik.solver",
    "Reach": "armplan.ik.solver",
    "reach": "armplan.ik.solver",
    "solve_ik": "armplan.ik.solver",
}
"""Public name → the module that defines it, imported when first read: importing the package
imports none of its modules."""

__all__ = [
    "CartesianParameterError",
    "CartesianParams",
    "CartesianPath",
    "CartesianStatus",
    "IkAttempt",
    "IkError",
    "IkParams",
    "IkResult",
    "IkStatus",
    "PathChecker",
    "PathTooLongError",
    "Reach",
    "UnknownLinkError",
    "absolute_jump",
    "cartesian_path",
    "link_frame",
    "links",
    "reach",
    "relative_jump",
    "solve_ik",
]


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
