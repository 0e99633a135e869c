"""Planners: worlds, potentials, the gradient and CLF-CBF planners, sweeps.

The descent loop has two controllers: the gradient of the potential, and the CLF-CBF QP (a
stack of row blocks solved by OSQP); their steps run in compiled code. The safety filter
solves the same rows, without the CLF, for a wanted velocity. Imports only
:mod:`robots` among the project's packages.
"""

from __future__ import annotations

from importlib import import_module
from importlib.util import find_spec
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from planners.cancel import CancelFlag
    from planners.clfcbf import ClfCbfPlanner
    from planners.exceptions import (
        InvalidParameterError,
        NoCollisionBodiesError,
        PlannerError,
        UnknownChoiceError,
        UnknownWorldError,
        WorldFormatError,
    )
    from planners.gradient import GradientPlanner
    from planners.osqp_backend import (
        DEFAULT_SCHEME,
        QpData,
        QpPattern,
        QpSolution,
        QpSolver,
        SolveScheme,
        invalid_data,
    )
    from planners.params import (
        CLFCBF_DEFAULTS,
        GRADIENT_DEFAULTS,
        SPATIAL_CLFCBF_DEFAULTS,
        SPATIAL_GOAL_TOLERANCE,
        SPATIAL_GRADIENT_DEFAULTS,
        SPATIAL_MARGIN,
        SPATIAL_SLACK_WEIGHT,
        ClfCbfParams,
        DescentParams,
        PotentialParams,
        Shape,
    )
    from planners.potentials import (
        Attractive,
        JointPotential,
        Potential,
        PotentialValue,
        Repulsive,
        Total,
        pull_back,
    )
    from planners.problem import Problem
    from planners.progress import ProgressProbe, ProgressSnapshot
    from planners.protection import SELF_INFLUENCE, Barrier, Protect
    from planners.qp import (
        BarrierRows,
        ClfRow,
        JointLimitRows,
        QpBlock,
        QpBuilder,
        QpInputs,
        QpLayout,
        VelocityRows,
        build_qp,
        clfcbf_layout,
    )
    from planners.registry import PLANNER_NAMES, PLANNERS
    from planners.result import PlanResult, Status
    from planners.safety_filter import (
        DEFAULT_CBF_RATE,
        FilterQp,
        FilterResult,
        FilterRow,
        FilterStatus,
        RowKind,
        SafetyFilter,
    )
    from planners.trace import SafetyTrace
    from planners.world import (
        Clearance,
        Solid,
        Sphere,
        World,
        load_world,
    )
    from planners.world_caps import DEFAULT_INFLUENCE, shipped_worlds

_EXPORTS: dict[str, str] = {
    "CancelFlag": "planners.cancel",
    "ClfCbfPlanner": "planners.clfcbf",
    "InvalidParameterError": "planners.exceptions",
    "NoCollisionBodiesError": "planners.exceptions",
    "PlannerError": "planners.exceptions",
    "UnknownChoiceError": "planners.exceptions",
    "UnknownWorldError": "planners.exceptions",
    "WorldFormatError": "planners.exceptions",
    "GradientPlanner": "planners.gradient",
    "DEFAULT_SCHEME": "planners.osqp_backend",
    "QpData": "planners.osqp_backend",
    "QpPattern": "planners.osqp_backend",
    "QpSolution": "planners.osqp_backend",
    "QpSolver": "planners.osqp_backend",
    "SolveScheme": "planners.osqp_backend",
    "invalid_data": "planners.osqp_backend",
    "CLFCBF_DEFAULTS": "planners.params",
    "GRADIENT_DEFAULTS": "planners.params",
    "SPATIAL_CLFCBF_DEFAULTS": "planners.params",
    "SPATIAL_GOAL_TOLERANCE": "planners.params",
    "SPATIAL_GRADIENT_DEFAULTS": "planners.params",
    "SPATIAL_MARGIN": "planners.params",
    "SPATIAL_SLACK_WEIGHT": "planners.params",
    "ClfCbfParams": "planners.params",
    "DescentParams": "planners.params",
    "PotentialParams": "planners.params",
    "Attractive": "planners.potentials",
    "JointPotential": "planners.potentials",
    "Potential": "planners.potentials",
    "PotentialValue": "planners.potentials",
    "Repulsive": "planners.potentials",
    "Shape": "planners.params",
    "Total": "planners.potentials",
    "pull_back": "planners.potentials",
    "Problem": "planners.problem",
    "ProgressProbe": "planners.progress",
    "ProgressSnapshot": "planners.progress",
    "SELF_INFLUENCE": "planners.protection",
    "Barrier": "planners.protection",
    "Protect": "planners.protection",
    "BarrierRows": "planners.qp",
    "ClfRow": "planners.qp",
    "JointLimitRows": "planners.qp",
    "QpBlock": "planners.qp",
    "QpBuilder": "planners.qp",
    "QpInputs": "planners.qp",
    "QpLayout": "planners.qp",
    "VelocityRows": "planners.qp",
    "build_qp": "planners.qp",
    "clfcbf_layout": "planners.qp",
    "PLANNER_NAMES": "planners.registry",
    "PLANNERS": "planners.registry",
    "PlanResult": "planners.result",
    "Status": "planners.result",
    "DEFAULT_CBF_RATE": "planners.params",
    "FilterQp": "planners.safety_filter",
    "FilterResult": "planners.safety_filter",
    "FilterRow": "planners.safety_filter",
    "FilterStatus": "planners.safety_filter",
    "RowKind": "planners.safety_filter",
    "SafetyFilter": "planners.safety_filter",
    "SafetyTrace": "planners.trace",
    "DEFAULT_INFLUENCE": "planners.world_caps",
    "Clearance": "planners.world",
    "Solid": "planners.world",
    "Sphere": "planners.world",
    "World": "planners.world",
    "load_world": "planners.world",
    "shipped_worlds": "planners.world_caps",
}
"""Public name → the module that defines it, imported when first read: importing the package
imports none of its modules."""

__all__ = [
    "CLFCBF_DEFAULTS",
    "DEFAULT_CBF_RATE",
    "DEFAULT_INFLUENCE",
    "DEFAULT_SCHEME",
    "GRADIENT_DEFAULTS",
    "PLANNERS",
    "PLANNER_NAMES",
    "SELF_INFLUENCE",
    "SPATIAL_CLFCBF_DEFAULTS",
    "SPATIAL_GOAL_TOLERANCE",
    "SPATIAL_GRADIENT_DEFAULTS",
    "SPATIAL_MARGIN",
    "SPATIAL_SLACK_WEIGHT",
    "Attractive",
    "Barrier",
    "BarrierRows",
    "CancelFlag",
    "Clearance",
    "ClfCbfParams",
    "ClfCbfPlanner",
    "ClfRow",
    "DescentParams",
    "FilterQp",
    "FilterResult",
    "FilterRow",
    "FilterStatus",
    "GradientPlanner",
    "InvalidParameterError",
    "JointLimitRows",
    "JointPotential",
    "NoCollisionBodiesError",
    "PlanResult",
    "PlannerError",
    "Potential",
    "PotentialParams",
    "PotentialValue",
    "Problem",
    "ProgressProbe",
    "ProgressSnapshot",
    "Protect",
    "QpBlock",
    "QpBuilder",
    "QpData",
    "QpInputs",
    "QpLayout",
    "QpPattern",
    "QpSolution",
    "QpSolver",
    "Repulsive",
    "RowKind",
    "SafetyFilter",
    "SafetyTrace",
    "Shape",
    "Solid",
    "SolveScheme",
    "Sphere",
    "Status",
    "Total",
    "UnknownChoiceError",
    "UnknownWorldError",
    "VelocityRows",
    "World",
    "WorldFormatError",
    "build_qp",
    "clfcbf_layout",
    "invalid_data",
    "load_world",
    "pull_back",
    "shipped_worlds",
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
