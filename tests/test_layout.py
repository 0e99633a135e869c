"""The top-level layout: which package may import which, and no folder holding most of the code.

Layers, from the bottom: ``robots`` ← ``armplan.goals`` ← ``planners`` ← ``armplan.ik`` and
``armplan.trajectories`` ← ``service`` ← ``clients`` ← ``armplan.cli`` ← ``armplan``;
``armplan.viewer`` and ``armplan.figures`` sit above ``planners`` and below ``armplan.cli``;
``armplan.moveit`` sits above ``planners`` and below ``service``. Each subpackage of ``armplan``
is a layer of its own. A layer imports only layers of its own level or below, and third-party
libraries. Every import counts: module
level, inside functions (lazy imports), under ``TYPE_CHECKING``, and relative imports.
"""

from __future__ import annotations

import ast
from collections.abc import Iterator
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent

ALLOWED: dict[str, frozenset[str]] = {
    "robots": frozenset({"robots"}),
    "armplan.goals": frozenset({"robots", "armplan.goals"}),
    "planners": frozenset({"robots", "armplan.goals", "planners"}),
    "armplan.ik": frozenset({"robots", "armplan.goals", "planners", "armplan.ik"}),
    "armplan.viewer": frozenset({"robots", "armplan.goals", "planners", "armplan.viewer"}),
    "armplan.figures": frozenset(
        {
            "robots",
            "armplan.goals",
            "planners",
            "armplan.ik",
            "armplan.trajectories",
            "armplan.rrt",
            "armplan.viewer",
            "armplan.figures",
        }
    ),
    "armplan.trajectories": frozenset(
        {"robots", "armplan.goals", "planners", "armplan.trajectories"}
    ),
    "armplan.moveit": frozenset({"robots", "armplan.goals", "planners", "armplan.moveit"}),
    "armplan.rrt": frozenset(
        {"robots", "armplan.goals", "planners", "armplan.ik", "armplan.trajectories", "armplan.rrt"}
    ),
    "armplan.selftest": frozenset({"robots", "armplan.goals", "planners", "armplan.selftest"}),
    "armplan.replay": frozenset(
        {
            "robots",
            "armplan.goals",
            "planners",
            "armplan.ik",
            "armplan.viewer",
            "armplan.trajectories",
            "armplan.rrt",
            "armplan.selftest",
            "service",
            "armplan.replay",
        }
    ),
    "service": frozenset(
        {
            "armplan.moveit",
            "robots",
            "armplan.goals",
            "planners",
            "armplan.ik",
            "armplan.viewer",
            "armplan.trajectories",
            "armplan.rrt",
            "armplan.selftest",
            "service",
        }
    ),
    "clients": frozenset(
        {
            "armplan.moveit",
            "robots",
            "armplan.goals",
            "planners",
            "armplan.ik",
            "armplan.viewer",
            "armplan.trajectories",
            "armplan.rrt",
            "armplan.selftest",
            "service",
            "clients",
        }
    ),
    "armplan.cli": frozenset(
        {
            "armplan.moveit",
            "robots",
            "armplan.goals",
            "planners",
            "armplan.ik",
            "armplan.viewer",
            "armplan.figures",
            "armplan.trajectories",
            "armplan.rrt",
            "armplan.selftest",
            "service",
            "armplan.replay",
            "clients",
            "armplan.cli",
        }
    ),
    "armplan": frozenset(
        {
            "armplan",
            "armplan.cli",
            "armplan.figures",
            "armplan.goals",
            "armplan.ik",
            "armplan.moveit",
            "armplan.replay",
            "armplan.rrt",
            "armplan.selftest",
            "armplan.trajectories",
            "armplan.viewer",
            "clients",
            "planners",
            "robots",
            "service",
        }
    ),
}
"""Project packages each layer may import (anything else is third-party): the top-level packages
and the subpackages of ``armplan``; ``armplan`` itself (its ``__init__`` and ``__main__``) sits on
top."""

PACKAGES = frozenset(ALLOWED)
BEYOND_TOP = "a module above the top level (a relative import climbing out of its package)"

CODE_SUFFIXES = frozenset({".py", ".cpp", ".hpp", ".h"})
"""Files counted as code."""
NOT_COUNTED = frozenset({"tests", "docs", "build", "dist", "out"})
"""Top-level folders left out of the count (with hidden folders and ``*.egg-info``)."""
MAX_SHARE = 1 / 3
"""Largest share of the project's code one top-level folder may hold."""


def python_files(layer: str) -> list[Path]:
    """Every .py file of a layer, caches left out (``armplan``: its own modules only)."""
    if layer == "armplan":
        return sorted((ROOT / "armplan").glob("*.py"))
    folder = ROOT.joinpath(*layer.split("."))
    return sorted(p for p in folder.rglob("*.py") if "__pycache__" not in p.parts)


def layer_of(module: str) -> str | None:
    """The layer a dotted module name belongs to; ``None`` for third-party modules."""
    parts = module.split(".")
    if parts[0] != "armplan":
        return parts[0] if parts[0] in PACKAGES else None
    sub = ".".join(parts[:2])
    return sub if sub in PACKAGES else "armplan"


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
            if node.level == 0 and node.module == "armplan":
                # from armplan import goals: each name may be a subpackage of its own layer
                for alias in node.names:
                    yield node.lineno, statement, f"armplan.{alias.name}"
                continue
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


def found_layers() -> set[str]:
    """The top-level packages and the subpackages of ``armplan`` on disk."""
    top = {p.parent.name for p in ROOT.glob("*/__init__.py")}
    subs = {f"armplan.{p.parent.name}" for p in (ROOT / "armplan").glob("*/__init__.py")}
    return top | subs


def test_every_package_has_a_layer() -> None:
    found = found_layers()
    missing = sorted(found - PACKAGES)
    assert not missing, f"packages without a layer in tests/test_layout.py: {missing}"
    absent = sorted(PACKAGES - found)
    assert not absent, f"packages of the layout missing from {ROOT}: {absent}"


def test_at_most_five_top_level_import_names() -> None:
    top = sorted(p.parent.name for p in ROOT.glob("*/__init__.py"))
    assert top == ["armplan", "clients", "planners", "robots", "service"], top


def test_packages_import_only_their_layer_and_below() -> None:
    violations = []
    checked = 0
    for layer, allowed in ALLOWED.items():
        for path in python_files(layer):
            checked += 1
            for line, statement, module in sorted(imported_modules(path)):
                target = layer_of(module)
                if (target is not None and target not in allowed) or module == BEYOND_TOP:
                    violations.append(
                        f"{path.relative_to(ROOT)}:{line}: `{statement}` imports {module}; "
                        f"{layer} may import only {sorted(allowed)} and third-party libraries"
                    )
    assert checked > 0, "no module found to check"
    assert not violations, "imports against the layout:\n" + "\n".join(violations)


def code_lines(path: Path) -> int:
    """Non-blank lines of a file."""
    text = path.read_text(encoding="utf-8", errors="replace")
    return sum(1 for line in text.splitlines() if line.strip())


def counted_folders() -> list[Path]:
    """Top-level folders whose code is counted, ``armplan``'s subpackages each on its own."""
    folders = [
        p
        for p in ROOT.iterdir()
        if p.is_dir()
        and not p.name.startswith(".")
        and not p.name.endswith(".egg-info")
        and p.name not in NOT_COUNTED
    ]
    subpackages = [p.parent for p in (ROOT / "armplan").glob("*/__init__.py")]
    return sorted([p for p in folders if p.name != "armplan"] + subpackages)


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
    counts = {str(folder.relative_to(ROOT)): folder_lines(folder) for folder in counted_folders()}
    total = sum(counts.values())
    assert total > 0, "no code found"
    table = ", ".join(f"{name}/ {n}" for name, n in sorted(counts.items(), key=lambda kv: -kv[1]))
    too_big = sorted(name for name, n in counts.items() if n > MAX_SHARE * total)
    assert not too_big, (
        f"{too_big} hold more than a third of the {total} non-blank code lines "
        f"(limit {MAX_SHARE * total:.0f}): {table}"
    )


def test_no_package_exports_a_name_of_one_of_its_modules() -> None:
    """A lazy package's public name equal to a submodule's would read back as the module."""
    clashes = []
    for layer in PACKAGES - {"armplan"}:
        folder = ROOT.joinpath(*layer.split("."))
        tree = ast.parse((folder / "__init__.py").read_text(encoding="utf-8"))
        exported = {
            elt.value
            for node in tree.body
            if isinstance(node, ast.Assign)
            and any(isinstance(t, ast.Name) and t.id == "__all__" for t in node.targets)
            and isinstance(node.value, ast.List)
            for elt in node.value.elts
            if isinstance(elt, ast.Constant) and isinstance(elt.value, str)
        }
        modules = {p.stem for p in folder.glob("*.py")} | {
            p.parent.name for p in folder.glob("*/__init__.py")
        }
        clashes += [f"{layer}.{name}" for name in sorted(exported & modules)]
    assert not clashes, f"public names that are also module names: {clashes}"
