"""MoveIt planning groups as armplan robots: which robot a ``group_name`` plans."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from types import MappingProxyType
from typing import Final

from armplan.moveit.exceptions import InvalidGroupError


@dataclass(frozen=True)
class PlanningGroup:
    """A planning group of a MoveIt configuration and the robot that plans it.

    Attributes:
        name: The group's name (``group_name``).
        robot: The armplan robot whose joints are the group's.
        model: The robot model's name in MoveIt (``robot_model_name``).
    """

    name: str
    robot: str
    model: str


GROUPS: Final[Mapping[str, PlanningGroup]] = MappingProxyType(
    {
        g.name: g
        for g in (
            PlanningGroup("panda_arm", "panda", "panda"),
            PlanningGroup("panda_manipulator", "panda", "panda"),
            PlanningGroup("manipulator", "ur5", "ur5"),
        )
    }
)
"""The groups of the shipped arms' MoveIt configurations (the Panda's arm with and without
its hand's tool point: the fingers are the Panda's lockable joints, never planned; the UR5's
manipulator)."""


def resolve_group(group_name: str, robot_model_name: str, robots: Sequence[str]) -> PlanningGroup:
    """The planning group of a request.

    ``group_name`` is one of :data:`GROUPS` or the name of one of ``robots`` (a group of all
    its joints, e.g. ``two_link`` or a URDF robot's ``urdf:<stem>``); a non-empty
    ``robot_model_name`` (a planning scene's) must be the group's robot model.

    Args:
        group_name: The motion plan request's ``group_name``.
        robot_model_name: The planning scene's ``robot_model_name`` ("" when not given).
        robots: The robots the service can plan.

    Raises:
        InvalidGroupError: An unknown group, or one of another robot model.
    """
    known = {n: g for n, g in GROUPS.items() if g.robot in robots}
    for name in robots:
        known.setdefault(name, PlanningGroup(name, name, name))
    group = known.get(group_name)
    if group is None:
        raise InvalidGroupError("group_name", group_name, sorted(known))
    if robot_model_name and robot_model_name != group.model:
        models = sorted({g.model for g in known.values()})
        raise InvalidGroupError("robot_model_name", robot_model_name, models)
    return group
