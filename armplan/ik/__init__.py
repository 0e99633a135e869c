"""Inverse kinematics: a configuration that reaches a goal, clear of obstacles and of itself.

Each attempt is a CLF-CBF descent (:class:`planners.ClfCbfPlanner`) from one seed, polished by
damped Gauss-Newton steps under the same barrier rows, and verified independently before it is
returned; a position beyond the sum of the frame's links (:func:`reach`) is refused at once.
:func:`cartesian_path` moves a link along straight segments through poses, one damped Newton
solve per step (:mod:`ik.cartesian`). Imports only :mod:`robots`, :mod:`goals` and
:mod:`planners` among the project's packages.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import lazy_loader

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

__getattr__, __dir__, _ = lazy_loader.attach(
    __name__,
    submodules=["cartesian", "cartesian_status", "exceptions", "solver"],
    submod_attrs={
        "cartesian": [
            "CartesianParams",
            "CartesianPath",
            "CartesianStatus",
            "PathChecker",
            "absolute_jump",
            "cartesian_path",
            "link_frame",
            "links",
            "relative_jump",
        ],
        "exceptions": [
            "CartesianParameterError",
            "IkError",
            "PathTooLongError",
            "UnknownLinkError",
        ],
        "solver": ["IkAttempt", "IkParams", "IkResult", "IkStatus", "Reach", "reach", "solve_ik"],
    },
)
"""Public names and submodules, imported when first read: importing the package imports none
of its modules."""
