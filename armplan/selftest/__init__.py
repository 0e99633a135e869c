"""The checks that prove an installation's math, run on that installation in well under a second.

:func:`run_selftest` answers a :class:`SelfTestReport`: the two-link arm's Jacobian against its
closed form, a whole-body distance gradient against central differences, a CLF-CBF QP answer
against its KKT conditions (checked without OSQP) and one classic scenario against its known
result. The service answers it on ``<prefix>/selftest``; ``armplan selftest`` runs it here.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import lazy_loader

if TYPE_CHECKING:
    from armplan.selftest.checks import (
        CLASSIC_FINAL_DISTANCE,
        CLASSIC_STEPS,
        CheckResult,
        SelfTestReport,
        body_gradient,
        classic_scenario,
        clfcbf_kkt,
        run_selftest,
        two_link_jacobian,
    )
    from armplan.selftest.versions import DISTRIBUTIONS, installed_versions

__all__ = [
    "CLASSIC_FINAL_DISTANCE",
    "CLASSIC_STEPS",
    "DISTRIBUTIONS",
    "CheckResult",
    "SelfTestReport",
    "body_gradient",
    "classic_scenario",
    "clfcbf_kkt",
    "installed_versions",
    "run_selftest",
    "two_link_jacobian",
]

__getattr__, __dir__, _ = lazy_loader.attach(
    __name__,
    submodules=["checks", "versions"],
    submod_attrs={
        "checks": [
            "CLASSIC_FINAL_DISTANCE",
            "CLASSIC_STEPS",
            "CheckResult",
            "SelfTestReport",
            "body_gradient",
            "classic_scenario",
            "clfcbf_kkt",
            "run_selftest",
            "two_link_jacobian",
        ],
        "versions": ["DISTRIBUTIONS", "installed_versions"],
    },
)
"""Public names and submodules, imported when first read: importing the package imports none
of its modules."""
