"""The planners by their request name: the one list the service and the sweep read."""

from __future__ import annotations

from planners.clfcbf import ClfCbfPlanner
from planners.gradient import GradientPlanner

PlannerClass = type[GradientPlanner] | type[ClfCbfPlanner]
"""A planner class: ``configured(descent, clfcbf)``, ``default_descent(robot)``, ``plan``."""

PLANNERS: dict[str, PlannerClass] = {
    GradientPlanner.name: GradientPlanner,
    ClfCbfPlanner.name: ClfCbfPlanner,
}
"""Planner classes by their request name."""

PLANNER_NAMES: tuple[str, ...] = tuple(PLANNERS)
"""The request names, in the order listings show them."""
