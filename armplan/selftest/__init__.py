"""The checks that prove an installation's math, run on that installation in well under a second.

:func:`run_selftest` answers a :class:`SelfTestReport`: the two-link arm's Jacobian against its
closed form, a whole-body distance gradient against central differences, a CLF-CBF QP answer
against its KKT conditions (checked without OSQP) and one classic scenario against its known
result. The service answers it on ``<prefix>/selftest``; ``armplan selftest`` runs it here.
"""

from __future__ import annotations

from importlib import import_module
from importlib.util import find_spec
from typing import TYPE_CHECKING, Any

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

_EXPORTS: dict[str, str] = {
    "CLASSIC_FINAL_DISTANCE": "armplan.selftest.checks",
    "CLASSIC_STEPS": "armplan.selftest.checks",
    "CheckResult": "armplan.selftest.checks",
    "SelfTestReport": "armplan.selftest.checks",
    "body_gradient": "armplan.selftest.checks",
    "classic_scenario": "armplan.selftest.checks",
    "clfcbf_kkt": "armplan.selftest.checks",
    "run_selftest": "armplan.selftest.checks",
    "two_link_jacobian": "armplan.selftest.checks",
    "DISTRIBUTIONS": "armplan.selftest.versions",
    "installed_versions": "armplan.selftest.versions",
}
"""Public name → the module that defines it, imported when first read: importing the package
imports none of its modules."""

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
