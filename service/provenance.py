"""What answered a plan: the versions installed and a SHA-256 of every file the plan read.

Asked with ``"provenance": true``: the robot's URDF, SRDF and meshes (collision and visual),
the shipped world file if the request named one, and the world as planned (in the inline
form, so that a replay can plan it again, edited or not) with the hash of its canonical JSON.
"""

from __future__ import annotations

import hashlib
import json
from importlib import resources
from pathlib import Path
from typing import Any, Literal

from pydantic import ConfigDict, Field

import planners
import robots
from armplan.selftest.versions import installed_versions
from service.wire import WireModel

FileRole = Literal["urdf", "srdf", "mesh", "world"]
"""What a file is to the plan."""


class FileHash(WireModel):
    """One file a plan read."""

    model_config = ConfigDict(frozen=True)

    role: FileRole = Field(description="urdf, srdf, mesh or world.")
    path: str = Field(description="The file, as the worker read it.")
    sha256: str = Field(description="SHA-256 of its bytes, hex.")


class Provenance(WireModel):
    """Versions, file hashes and the world of a plan."""

    model_config = ConfigDict(frozen=True)

    versions: dict[str, str] = Field(description="Installed versions of armplan and its libraries.")
    files: list[FileHash] = Field(description="Every file the plan read, with its hash.")
    world: dict[str, Any] = Field(description="The world as planned, in the inline form.")
    world_sha256: str = Field(description="SHA-256 of the world's canonical JSON, hex.")


def sha256_file(path: Path) -> str:
    """SHA-256 of a file's bytes, hex."""
    digest = hashlib.sha256()
    with path.open("rb") as handle:
        for block in iter(lambda: handle.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


def canonical_sha256(value: Any) -> str:
    """SHA-256 of ``value``'s canonical JSON (sorted keys, no spaces), hex."""
    text = json.dumps(value, sort_keys=True, separators=(",", ":"), allow_nan=False)
    return hashlib.sha256(text.encode()).hexdigest()


def inline_world(world: planners.World) -> dict[str, Any]:
    """``world``'s obstacles in the inline form of a request (spheres, then obstacles)."""
    full = world.to_dict(dim=3)
    return {"spheres": full["spheres"], "obstacles": full.get("obstacles", [])}


def robot_files(robot: robots.Robot) -> list[FileHash]:
    """The robot's URDF, SRDF and mesh files, each once, with their hashes."""
    out = [FileHash(role="urdf", path=str(robot.urdf), sha256=sha256_file(Path(robot.urdf)))]
    if robot.srdf is not None:
        out.append(FileHash(role="srdf", path=str(robot.srdf), sha256=sha256_file(robot.srdf)))
    meshes = {
        str(g.meshPath)
        for model in (robot.collision_model, robot.visual_model)
        for g in model.geometryObjects
    }
    for path in sorted(m for m in meshes if Path(m).is_file()):
        out.append(FileHash(role="mesh", path=path, sha256=sha256_file(Path(path))))
    return out


def provenance(robot: robots.Robot, world: planners.World, world_name: str | None) -> Provenance:
    """The provenance of a plan of ``robot`` in ``world`` (``world_name`` if it was shipped)."""
    files = robot_files(robot)
    if world_name is not None:
        shipped = resources.files("planners") / "worlds" / f"{world_name}.json"
        digest = hashlib.sha256(shipped.read_bytes()).hexdigest()
        files.append(FileHash(role="world", path=str(shipped), sha256=digest))
    planned = inline_world(world)
    return Provenance(
        versions=installed_versions(),
        files=files,
        world=planned,
        world_sha256=canonical_sha256(planned),
    )
