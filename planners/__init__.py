"""Planners: sphere worlds, potentials, the gradient planner and the CLF-CBF planner."""

from planners.clfcbf import ClfCbfPlanner, QpData, QpSolution, QpSolver, build_qp
from planners.exceptions import (
    InvalidParameterError,
    PlannerError,
    UnknownChoiceError,
    UnknownWorldError,
    WorldFormatError,
)
from planners.gradient import GradientPlanner
from planners.params import (
    CLFCBF_DEFAULTS,
    GRADIENT_DEFAULTS,
    SPATIAL_CLFCBF_DEFAULTS,
    SPATIAL_SLACK_WEIGHT,
    ClfCbfParams,
    DescentParams,
    PotentialParams,
)
from planners.potentials import (
    Attractive,
    JointPotential,
    Potential,
    PotentialValue,
    Repulsive,
    Shape,
    Total,
    pull_back,
)
from planners.problem import Problem
from planners.protection import Barrier, Protect
from planners.result import PlanResult, Status
from planners.world import Clearance, Solid, Sphere, World, load_world, shipped_worlds

PLANNERS: dict[str, type[GradientPlanner] | type[ClfCbfPlanner]] = {
    GradientPlanner.name: GradientPlanner,
    ClfCbfPlanner.name: ClfCbfPlanner,
}
"""Planner classes by their request name."""

__all__ = [
    "CLFCBF_DEFAULTS",
    "GRADIENT_DEFAULTS",
    "PLANNERS",
    "SPATIAL_CLFCBF_DEFAULTS",
    "SPATIAL_SLACK_WEIGHT",
    "Attractive",
    "Barrier",
    "Clearance",
    "ClfCbfParams",
    "ClfCbfPlanner",
    "DescentParams",
    "GradientPlanner",
    "InvalidParameterError",
    "JointPotential",
    "PlanResult",
    "PlannerError",
    "Potential",
    "PotentialParams",
    "PotentialValue",
    "Problem",
    "Protect",
    "QpData",
    "QpSolution",
    "QpSolver",
    "Repulsive",
    "Shape",
    "Solid",
    "Sphere",
    "Status",
    "Total",
    "UnknownChoiceError",
    "UnknownWorldError",
    "World",
    "WorldFormatError",
    "build_qp",
    "load_world",
    "pull_back",
    "shipped_worlds",
]
