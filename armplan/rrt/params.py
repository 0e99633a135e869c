"""Parameters of the sampling-based planner."""

from __future__ import annotations

import math
from dataclasses import dataclass

from armplan.rrt.exceptions import InvalidRrtParameterError

TIME_LIMIT = 5.0
"""Default wall-time budget of a sampling-based plan, goal configurations included [s]."""
GOAL_CONFIGURATIONS = 4
"""Inverse-kinematics solutions sought as goals of a position or pose goal [-]."""
IK_SHARE = 0.3
"""Share of the budget the inverse kinematics of the goals may use at most [-]."""
STEP = 0.05
"""Largest joint step of a returned path, between its certified waypoints [rad] or [m]."""


@dataclass(frozen=True)
class RrtParams:
    """How the sampling-based planner searches.

    Attributes:
        seed: Seed of the search and of the inverse kinematics' random seeds (≥ 0; the same
            seed gives the same path when the search ends before its budget).
        time_limit: Wall-time budget of the whole plan [s] (> 0).
        goal_configurations: Inverse-kinematics solutions sought as goals (≥ 1).
        range: Longest tree extension [rad] (> 0), or 0 for OMPL's default (a fifth of the
            diagonal of the joint-limit box).
        step: Largest joint step of the returned path [rad] (> 0): the certified waypoints
            are joined by straight segments sampled this finely.

    Raises:
        InvalidRrtParameterError: A field outside its range (the error names it).
    """

    seed: int = 0
    time_limit: float = TIME_LIMIT
    goal_configurations: int = GOAL_CONFIGURATIONS
    range: float = 0.0
    step: float = STEP

    def __post_init__(self) -> None:
        if not (isinstance(self.seed, int) and self.seed >= 0):
            raise InvalidRrtParameterError("seed", self.seed, "an integer >= 0")
        for name in ("time_limit", "step"):
            value = getattr(self, name)
            if not (isinstance(value, int | float) and math.isfinite(value) and value > 0):
                raise InvalidRrtParameterError(name, value, "a finite number > 0")
        if not (isinstance(self.goal_configurations, int) and self.goal_configurations >= 1):
            raise InvalidRrtParameterError(
                "goal_configurations", self.goal_configurations, "an integer >= 1"
            )
        if not (math.isfinite(self.range) and self.range >= 0):
            raise InvalidRrtParameterError("range", self.range, "a finite number >= 0 [rad]")
