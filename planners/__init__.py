"""Planners: worlds, potentials, the gradient and CLF-CBF planners, sweeps.

The descent loop has two controllers: the gradient of the potential, and the CLF-CBF QP (a
stack of row blocks solved by OSQP); their steps run in compiled code. The safety filter
solves the same rows, without the CLF, for a wanted velocity. Imports only
:mod:`robots` among the project's packages.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import lazy_loader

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

__getattr__, __dir__, _ = lazy_loader.attach(
    __name__,
    submodules=[
        "cancel",
        "classic",
        "clfcbf",
        "compiled",
        "descent",
        "escape",
        "exceptions",
        "gradient",
        "no_progress",
        "osqp_backend",
        "params",
        "potentials",
        "problem",
        "progress",
        "protection",
        "qp",
        "registry",
        "result",
        "safety_filter",
        "sampling",
        "sweep",
        "trace",
        "world",
        "world_caps",
    ],
    submod_attrs={
        "cancel": ["CancelFlag"],
        "clfcbf": ["ClfCbfPlanner"],
        "exceptions": [
            "InvalidParameterError",
            "NoCollisionBodiesError",
            "PlannerError",
            "UnknownChoiceError",
            "UnknownWorldError",
            "WorldFormatError",
        ],
        "gradient": ["GradientPlanner"],
        "osqp_backend": [
            "DEFAULT_SCHEME",
            "QpData",
            "QpPattern",
            "QpSolution",
            "QpSolver",
            "SolveScheme",
            "invalid_data",
        ],
        "params": [
            "CLFCBF_DEFAULTS",
            "GRADIENT_DEFAULTS",
            "SPATIAL_CLFCBF_DEFAULTS",
            "SPATIAL_GOAL_TOLERANCE",
            "SPATIAL_GRADIENT_DEFAULTS",
            "SPATIAL_MARGIN",
            "SPATIAL_SLACK_WEIGHT",
            "ClfCbfParams",
            "DescentParams",
            "PotentialParams",
            "Shape",
            "DEFAULT_CBF_RATE",
        ],
        "potentials": [
            "Attractive",
            "JointPotential",
            "Potential",
            "PotentialValue",
            "Repulsive",
            "Total",
            "pull_back",
        ],
        "problem": ["Problem"],
        "progress": ["ProgressProbe", "ProgressSnapshot"],
        "protection": ["SELF_INFLUENCE", "Barrier", "Protect"],
        "qp": [
            "BarrierRows",
            "ClfRow",
            "JointLimitRows",
            "QpBlock",
            "QpBuilder",
            "QpInputs",
            "QpLayout",
            "VelocityRows",
            "build_qp",
            "clfcbf_layout",
        ],
        "registry": ["PLANNER_NAMES", "PLANNERS"],
        "result": ["PlanResult", "Status"],
        "safety_filter": [
            "FilterQp",
            "FilterResult",
            "FilterRow",
            "FilterStatus",
            "RowKind",
            "SafetyFilter",
        ],
        "trace": ["SafetyTrace"],
        "world_caps": ["DEFAULT_INFLUENCE", "shipped_worlds"],
        "world": ["Clearance", "Solid", "Sphere", "World", "load_world"],
    },
)
"""Public names and submodules, imported when first read: importing the package imports none
of its modules."""
