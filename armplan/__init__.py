"""armplan: a planning service for robot arms and point robots.

``import armplan`` gives what a user reaches for, loaded on first use (importing the package
loads none of the planning stack, so a client stays light):

- robots: :func:`load_robot`, :func:`robot_names`, :class:`Robot`;
- worlds: :func:`load_world`, :func:`shipped_worlds`, :class:`World`;
- goals: :class:`Goal`, :func:`rotation_from_rpy`, :func:`rotation_from_quaternion`;
- planners: :class:`Problem`, :class:`GradientPlanner`, :class:`ClfCbfPlanner`,
  :class:`RrtConnectPlanner`, :class:`PotentialParams`, :class:`DescentParams`,
  :class:`ClfCbfParams`, :class:`RrtParams`, :class:`Shape`, :class:`Status`;
- the service's client: :class:`PlanClient`, :class:`FilterStream`, :class:`PlanError`.

The subpackages (``armplan.goals``, ``armplan.ik``, ``armplan.trajectories``, ``armplan.rrt``,
``armplan.moveit``, ``armplan.viewer``, ``armplan.figures``, ``armplan.selftest``,
``armplan.replay``, ``armplan.cli``) and the packages ``robots``, ``planners``, ``service`` and
``clients`` hold the rest; ``python -m armplan`` is the command line.
"""

from __future__ import annotations

from importlib import import_module
from importlib.util import find_spec
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from armplan.goals import Goal, rotation_from_quaternion, rotation_from_rpy
    from armplan.rrt import RrtConnectPlanner, RrtParams
    from clients import FilterStream, PlanClient, PlanError
    from planners import (
        ClfCbfParams,
        ClfCbfPlanner,
        DescentParams,
        GradientPlanner,
        PotentialParams,
        Problem,
        Shape,
        Status,
        World,
        load_world,
        shipped_worlds,
    )
    from robots import Robot
    from robots import load as load_robot
    from robots import names as robot_names

_EXPORTS: dict[str, tuple[str, str]] = {
    "load_robot": ("robots", "load"),
    "robot_names": ("robots", "names"),
    "Robot": ("robots", "Robot"),
    "load_world": ("planners", "load_world"),
    "shipped_worlds": ("planners", "shipped_worlds"),
    "World": ("planners", "World"),
    "Goal": ("armplan.goals", "Goal"),
    "rotation_from_rpy": ("armplan.goals", "rotation_from_rpy"),
    "rotation_from_quaternion": ("armplan.goals", "rotation_from_quaternion"),
    "Problem": ("planners", "Problem"),
    "GradientPlanner": ("planners", "GradientPlanner"),
    "ClfCbfPlanner": ("planners", "ClfCbfPlanner"),
    "PotentialParams": ("planners", "PotentialParams"),
    "DescentParams": ("planners", "DescentParams"),
    "ClfCbfParams": ("planners", "ClfCbfParams"),
    "Shape": ("planners", "Shape"),
    "Status": ("planners", "Status"),
    "RrtConnectPlanner": ("armplan.rrt", "RrtConnectPlanner"),
    "RrtParams": ("armplan.rrt", "RrtParams"),
    "PlanClient": ("clients", "PlanClient"),
    "FilterStream": ("clients", "FilterStream"),
    "PlanError": ("clients", "PlanError"),
}
"""Public name → (module, attribute), imported when first read."""

__all__ = [
    "ClfCbfParams",
    "ClfCbfPlanner",
    "DescentParams",
    "FilterStream",
    "Goal",
    "GradientPlanner",
    "PlanClient",
    "PlanError",
    "PotentialParams",
    "Problem",
    "Robot",
    "RrtConnectPlanner",
    "RrtParams",
    "Shape",
    "Status",
    "World",
    "load_robot",
    "load_world",
    "robot_names",
    "rotation_from_quaternion",
    "rotation_from_rpy",
    "shipped_worlds",
]


def __getattr__(name: str) -> Any:
    """Import a public name, or a subpackage, on first use (PEP 562)."""
    try:
        module, attribute = _EXPORTS[name]
    except KeyError:
        if find_spec(f"armplan.{name}") is None:
            raise AttributeError(f"module 'armplan' has no attribute {name!r}") from None
        return import_module(f"armplan.{name}")  # a subpackage: armplan.ik, armplan.rrt, ...
    value = getattr(import_module(module), attribute)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted({*globals(), *_EXPORTS})
