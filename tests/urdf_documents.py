"""URDF documents for the confinement tests: a folder the service allows, one it does not, and
documents whose meshes point anywhere.

The layout (:func:`make_folders`)::

    root/allowed/meshes/link1.stl       a mesh inside
    root/allowed/meshes/fifo.stl        a FIFO (opening it for reading would block)
    root/allowed/meshes/folder.stl/     a folder named like a mesh
    root/allowed/escape -> root/outside a symlink out
    root/allowed/meshes/materials_out.obj  an OBJ whose material library is the canary
    root/allowed/meshes/image_out.dae   a COLLADA file whose image is the canary
    root/outside/canary.stl             a mesh the service must never open
"""

from __future__ import annotations

import os
import shutil
from dataclasses import dataclass
from pathlib import Path
from typing import Final

import robots

MESH: Final = robots.URDF_DIR / "meshes" / "link1.stl"
"""A small mesh of the project's two-link arm."""
TOOL: Final = "tool"
"""The tool link of :func:`one_joint`."""


LAUGHS: Final = '<!ENTITY a "aaaaaaaaaa"> ' + " ".join(
    f'<!ENTITY {c} "{("&" + p + ";") * 10}">' for p, c in zip("abcdefgh", "bcdefghi", strict=True)
)
"""A billion laughs: ``&i;`` expands to 10⁹ characters."""
ENTITIES: Final = {
    "internal entity": '<!ENTITY e "x">',
    "external entity": '<!ENTITY e SYSTEM "file://{canary}">',
    "billion laughs": LAUGHS + ' <!ENTITY e "&i;">',
}
"""Entity declarations that define ``&e;`` (``{canary}``: the canary's path, to fill in)."""


@dataclass(frozen=True)
class Folders:
    """The folders of a confinement test.

    Attributes:
        allowed: The folder the service allows.
        outside: A folder it does not allow, holding :attr:`canary`.
        canary: A mesh outside that the service must never open.
    """

    allowed: Path
    outside: Path

    @property
    def canary(self) -> Path:
        """The mesh outside."""
        return self.outside / "canary.stl"


def make_folders(root: Path) -> Folders:
    """Create the layout of the module docstring under ``root``."""
    folders = Folders(root / "allowed", root / "outside")
    (folders.allowed / "meshes").mkdir(parents=True)
    folders.outside.mkdir()
    shutil.copy(MESH, folders.allowed / "meshes" / "link1.stl")
    shutil.copy(MESH, folders.canary)
    os.mkfifo(folders.allowed / "meshes" / "fifo.stl")
    (folders.allowed / "meshes" / "folder.stl").mkdir()
    (folders.allowed / "escape").symlink_to(folders.outside, target_is_directory=True)
    obj = "mtllib ../../outside/canary.stl\nv 0 0 0\nv 1 0 0\nv 0 1 0\nv 0 0 1\nf 1 2 3\n"
    (folders.allowed / "meshes" / "materials_out.obj").write_text(obj)
    image = (
        f"<library_images><image><init_from>{folders.canary}</init_from></image></library_images>"
    )
    (folders.allowed / "meshes" / "image_out.dae").write_text(f"<COLLADA>{image}</COLLADA>")
    return folders


def escaping_meshes(folders: Folders) -> dict[str, str]:
    """Mesh filenames that all resolve to the canary, by how they escape."""
    canary = folders.canary
    return {
        "dot-dot": "../outside/canary.stl",
        "absolute": str(canary),
        "file URI": f"file://{canary}",
        "package dot-dot": "package://../outside/canary.stl",
        "symlinked folder": "escape/canary.stl",
        "dot-dot after a folder": "meshes/../../outside/canary.stl",
    }


def one_joint(collision: str = '<mesh filename="meshes/link1.stl"/>', name: str = "fuzz") -> str:
    """A revolute arm of one link and a tool, with ``collision`` as the link's geometry."""
    return f"""<robot name="{name}">
  <link name="base"/>
  <link name="arm">
    <inertial><mass value="1"/><inertia ixx="1" ixy="0" ixz="0" iyy="1" iyz="0" izz="1"/></inertial>
    <collision><geometry>{collision}</geometry></collision>
  </link>
  <link name="{TOOL}"/>
  <joint name="j1" type="revolute">
    <parent link="base"/><child link="arm"/><axis xyz="0 0 1"/>
    <limit lower="-3" upper="3" effort="1" velocity="1"/>
  </joint>
  <joint name="j_tool" type="fixed">
    <parent link="arm"/><child link="{TOOL}"/><origin xyz="0.5 0 0"/>
  </joint>
</robot>
"""
