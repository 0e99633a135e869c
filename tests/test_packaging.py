"""The distribution: five import names, an editable install without setuptools' warning.

The editable wheel is built by setuptools' own PEP 660 hook (the build system's version range,
installed with the test tools) from the project's pyproject.toml, in a copy of the project's
layout (its packages' folders, no compiled extensions), as ``pip install -e .`` builds it.
"""

from __future__ import annotations

import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
TOP = ("armplan", "clients", "planners", "robots", "service")

BUILD = """
import sys, warnings
warnings.simplefilter("always")
from setuptools import build_meta
print(build_meta.build_editable(sys.argv[1]))
"""


def test_the_editable_install_is_a_plain_path_entry_without_a_warning(tmp_path: Path) -> None:
    tree = tmp_path / "tree"
    tree.mkdir()
    shutil.copy(ROOT / "pyproject.toml", tree)
    shutil.copy(ROOT / "README.md", tree)
    (tree / "setup.py").write_text("from setuptools import setup\n\nsetup()\n")
    for name in TOP:
        (tree / name).mkdir()
        (tree / name / "__init__.py").write_text("")
    for name in ("tests", "benchmarks", "docs"):  # folders that are no packages
        (tree / name).mkdir()
    (tree / "planners" / "worlds").mkdir()
    (tree / "robots" / "urdf").mkdir()
    out = tmp_path / "dist"
    done = subprocess.run(
        [sys.executable, "-c", BUILD, str(out)],
        cwd=tree,
        capture_output=True,
        text=True,
        timeout=300,
        check=False,
    )
    assert done.returncode == 0, done.stderr
    said = done.stdout + done.stderr
    assert "same name as your package" not in said, said
    assert "meta path finder" not in said, said
    wheel = out / done.stdout.strip().splitlines()[-1]
    with zipfile.ZipFile(wheel) as archive:
        pth = [n for n in archive.namelist() if n.endswith(".pth")]
        assert len(pth) == 1, archive.namelist()
        assert archive.read(pth[0]).decode().strip() == str(tree)
        top_level = [n for n in archive.namelist() if n.endswith("top_level.txt")]
        names = sorted(archive.read(top_level[0]).decode().split()) if top_level else []
    assert names in ([], list(TOP)), names
