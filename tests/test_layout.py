"""The top-level layout: which package may import which, and no folder holding most of the code.

Layers, from the bottom: ``robots`` ← ``goals`` ← ``planners`` ← ``ik`` and ``trajectories``
← ``service`` ← ``clients`` ← ``cli``; ``viewer`` and ``figures`` sit above ``planners`` and
below ``cli``; ``moveit`` sits above ``planners`` and below ``service``. A package imports only
packages of its own layer or below, and third-party libraries. Every import counts: module
level, inside functions (lazy imports), under ``TYPE_CHECKING``, and relative imports.
"""

from __future__ import annotations

import ast
from collections.abc import Iterator
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent

ALLOWED: dict[str, frozenset[str]] = {
    "robots": frozenset({"robots"}),
    "goals": frozenset({"robots", "goals"}),
    "planners": frozenset({"robots", "goals", "planners"}),
    "ik": frozenset({"robots", "goals", "planners", "ik"}),
    "viewer": frozenset({"robots", "goals", "planners", "viewer"}),
    "figures": frozenset(
        {"robots", "goals", "planners", "ik", "trajectories", "rrt", "viewer", "figures"}
    ),
    "trajectories": frozenset({"robots", "goals", "planners", "trajectories"}),
    "moveit": frozenset({"robots", "goals", "planners", "moveit"}),
    "rrt": frozenset({"robots", "goals", "planners", "ik", "trajectories", "rrt"}),
    "selftest": frozenset({"robots", "goals", "planners", "selftest"}),
    "replay": frozenset(
        {
            "robots",
            "goals",
            "planners",
            "ik",
            "viewer",
            "trajectories",
            "rrt",
            "selftest",
            "service",
            "replay",
        }
    ),
    "service": frozenset(
        {
            "moveit",
            "robots",
            "goals",
            "planners",
            "ik",
            "viewer",
            "trajectories",
            "rrt",
            "selftest",
            "service",
        }
    ),
    "clients": frozenset(
        {
            "moveit",
            "robots",
            "goals",
            "planners",
            "ik",
            "viewer",
            "trajectories",
            "rrt",
            "selftest",
            "service",
            "clients",
        }
    ),
    "cli": frozenset(
        {
            "moveit",
            "robots",
            "goals",
            "planners",
            "ik",
            "viewer",
            "figures",
            "trajectories",
            "rrt",
            "selftest",
            "service",
            "replay",
            "clients",
            "cli",
        }
    ),
}
"""Project packages each top-level package may import (anything else is third-party)."""

PACKAGES = frozenset(ALLOWED)
BEYOND_TOP = "a module above the top level (a relative import climbing out of its package)"

CODE_SUFFIXES = frozenset({".py", ".cpp", ".hpp", ".h"})
"""Files counted as code."""
NOT_COUNTED = frozenset({"tests", "docs", "build", "dist", "out"})
"""Top-level folders left out of the count (with hidden folders and ``*.egg-info``)."""
MAX_SHARE = 1 / 3
"""Largest share of the project's code one top-level folder may hold."""


def python_files(package: str) -> list[Path]:
    """Every .py file under a top-level package, caches left out."""
    return sorted(p for p in (ROOT / package).rglob("*.py") if "__pycache__" not in p.parts)


def module_name(path: Path) -> list[str]:
    """Dotted name of a module, as parts (a package's ``__init__`` is the package)."""
    parts = list(path.relative_to(ROOT).with_suffix("").parts)
    return parts[:-1] if parts[-1] == "__init__" else parts


def imported_modules(path: Path) -> Iterator[tuple[int, str, str]]:
    """(line, statement, absolute module) of every import of a file, relative ones resolved."""
    tree = ast.parse(path.read_text(encoding="utf-8"), filename=str(path))
    name = module_name(path)
    package = name if path.name == "__init__.py" else name[:-1]
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            for alias in node.names:
                yield node.lineno, ast.unparse(node), alias.name
        elif isinstance(node, ast.ImportFrom):
            statement = ast.unparse(node)
            if node.level == 0:
                yield node.lineno, statement, node.module or ""
                continue
            if node.level > len(package):
                yield node.lineno, statement, BEYOND_TOP
                continue
            base = package[: len(package) - node.level + 1]
            if node.module:
                yield node.lineno, statement, ".".join([*base, node.module])
            else:  # from . import a, b: each name may be a module of the package
                for alias in node.names:
                    yield node.lineno, statement, ".".join([*base, alias.name])


def test_every_top_level_package_has_a_layer() -> None:
    packages = {p.parent.name for p in ROOT.glob("*/__init__.py")}
    missing = sorted(packages - PACKAGES)
    assert not missing, f"top-level packages without a layer in tests/test_layout.py: {missing}"
    absent = sorted(PACKAGES - packages)
    assert not absent, f"packages of the layout missing from {ROOT}: {absent}"


def test_packages_import_only_their_layer_and_below() -> None:
    violations = []
    checked = 0
    for package, allowed in ALLOWED.items():
        for path in python_files(package):
            checked += 1
            for line, statement, module in sorted(imported_modules(path)):
                top = module.split(".")[0]
                if (top in PACKAGES and top not in allowed) or module == BEYOND_TOP:
                    violations.append(
                        f"{path.relative_to(ROOT)}:{line}: `{statement}` imports {module}; "
                        f"{package}/ may import only {sorted(allowed)} and third-party libraries"
                    )
    assert checked > 0, "no module found to check"
    assert not violations, "imports against the layout:\n" + "\n".join(violations)


def code_lines(path: Path) -> int:
    """Non-blank lines of a file."""
    text = path.read_text(encoding="utf-8", errors="replace")
    return sum(1 for line in text.splitlines() if line.strip())


def counted_folders() -> list[Path]:
    """Top-level folders whose code is counted."""
    return sorted(
        p
        for p in ROOT.iterdir()
        if p.is_dir()
        and not p.name.startswith(".")
        and not p.name.endswith(".egg-info")
        and p.name not in NOT_COUNTED
    )


def folder_lines(folder: Path) -> int:
    """Non-blank lines of the code files under a folder, hidden folders and caches left out."""
    return sum(
        code_lines(p)
        for p in folder.rglob("*")
        if p.suffix in CODE_SUFFIXES
        and p.is_file()
        and not any(
            part.startswith(".") or part == "__pycache__" for part in p.relative_to(ROOT).parts
        )
    )


def test_no_top_level_folder_holds_more_than_a_third_of_the_code() -> None:
    counts = {folder.name: folder_lines(folder) for folder in counted_folders()}
    total = sum(counts.values())
    assert total > 0, "no code found"
    table = ", ".join(f"{name}/ {n}" for name, n in sorted(counts.items(), key=lambda kv: -kv[1]))
    too_big = sorted(name for name, n in counts.items() if n > MAX_SHARE * total)
    assert not too_big, (
        f"{too_big} hold more than a third of the {total} non-blank code lines "
        f"(limit {MAX_SHARE * total:.0f}): {table}"
    )
