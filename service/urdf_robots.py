"""URDF robots of plan requests: which files a service may load, and a small cache of them.

A request may name a URDF file instead of a registered robot only when the service was started
with ``armplan serve --allow-urdf DIR`` (repeatable). The file and every package folder of the
request are resolved first (symlinks and ``..``, as :func:`os.path.realpath` does), and the
result must lie inside one of the allowed folders, themselves resolved when the service starts;
so must every mesh the file names (:mod:`service.urdf_files`).
"""

from __future__ import annotations

import os
from collections import OrderedDict
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Final

import robots
from service.errors import ForbiddenError, InvalidUrdfError
from service.protocol import UrdfRobotSpec
from service.urdf_files import read_urdf

URDF_CACHE_SIZE: Final = 8
"""Most URDF robots a worker keeps loaded."""
ALLOW_OPTION: Final = "--allow-urdf"
"""The ``armplan serve`` option that allows URDF robots from a folder."""


def _real(path: str) -> Path:
    """``path`` with symlinks and ``..`` resolved.

    Raises:
        ValueError: The path holds a NUL byte.
    """
    return Path(os.path.realpath(path))


@dataclass(frozen=True)
class UrdfAccess:
    """The folders whose URDF files and packages requests may use.

    Attributes:
        folders: Allowed folders, resolved (no symlinks, no ``..``); empty: URDF robots are
            not allowed.
    """

    folders: tuple[Path, ...] = ()

    @classmethod
    def create(cls, folders: Sequence[str | Path]) -> UrdfAccess:
        """The access to ``folders``, each resolved.

        Raises:
            ValueError: A folder does not exist or is not a folder.
        """
        resolved: list[Path] = []
        for folder in folders:
            real = _real(str(folder))
            if not real.is_dir():
                raise ValueError(f"{ALLOW_OPTION} {folder}: no such folder")
            if real not in resolved:
                resolved.append(real)
        return cls(tuple(resolved))

    @property
    def enabled(self) -> bool:
        """Whether any URDF robot is allowed."""
        return bool(self.folders)

    def check(self, path: str, field: str) -> Path:
        """The resolved ``path``, if it lies inside an allowed folder.

        Args:
            path: A path from a request.
            field: Its dotted field path, for errors.

        Raises:
            ForbiddenError: URDF robots are not allowed, or the resolved path is outside
                every allowed folder.
            InvalidUrdfError: The path is not absolute or holds a NUL byte.
        """
        if not self.enabled:
            raise ForbiddenError(
                "URDF robots are not allowed by this service; start it with "
                f"`armplan serve {ALLOW_OPTION} DIR` (repeatable) to allow the URDF files "
                "under DIR, or ask for a robot by name",
                field,
            )
        if not Path(path).is_absolute():
            raise InvalidUrdfError(
                f"{field} = {path!r} is not an absolute path; give the file's absolute path "
                "on the service's host",
                field,
            )
        return self.confine(path, f"{field} = {path!r}", field)

    def confine(self, path: str, what: str, field: str = "robot.urdf") -> Path:
        """The resolved ``path``, if it lies inside an allowed folder.

        Args:
            path: An absolute path.
            what: What it is, for errors (e.g. ``mesh 'meshes/a.stl'``).
            field: The request field errors name.

        Raises:
            ForbiddenError: The resolved path is outside every allowed folder.
            InvalidUrdfError: The path holds a NUL byte.
        """
        try:
            real = _real(path)
        except ValueError as exc:
            raise InvalidUrdfError(f"{what} is not a path: {exc}", field) from exc
        if not any(real.is_relative_to(folder) for folder in self.folders):
            allowed = ", ".join(str(f) for f in self.folders)
            raise ForbiddenError(
                f"{what} resolves to {str(real)!r}, outside the folders this "
                f"service allows URDF files from ({allowed}); start it with another "
                f"`{ALLOW_OPTION} DIR` to allow that folder",
                field,
            )
        return real


@dataclass(frozen=True)
class _Key:
    """What identifies a loaded URDF robot: the file as it is now and how it was loaded."""

    urdf: Path
    mtime_ns: int
    tool_frame: str
    package_dirs: tuple[Path, ...]
    task_dim: int
    locked_joints: tuple[str, ...]
    fixed_joints: tuple[tuple[str, float], ...]
    collision_model: str | None


class UrdfRobots:
    """The URDF robots of one worker, loaded on demand and kept for the next requests.

    At most ``size`` robots are kept, the least recently used dropped first. A robot is
    loaded again when its file's modification time changes. Not thread-safe (one planning
    thread per worker).

    Args:
        access: The folders requests may use.
        size: Most robots kept loaded.
    """

    def __init__(self, access: UrdfAccess, size: int = URDF_CACHE_SIZE) -> None:
        if size < 1:
            raise ValueError(f"size = {size!r} is not allowed; size must be >= 1")
        self.access = access
        self.size = size
        self._robots: OrderedDict[_Key, robots.Robot] = OrderedDict()

    def __len__(self) -> int:
        return len(self._robots)

    def get(
        self,
        spec: UrdfRobotSpec,
        collision_model: str | None = None,
        fixed_joints: Mapping[str, float] | None = None,
    ) -> robots.Robot:
        """The robot of a request's ``robot`` object, loaded or from the cache.

        Args:
            spec: The request's ``robot``.
            collision_model: The request's ``collision_model``: the file's own
                (:data:`robots.URDF_COLLISION_MODEL`) if ``None``.
            fixed_joints: The request's ``fixed_joints``: values of ``spec.locked_joints``.

        Raises:
            ForbiddenError: URDF robots are not allowed, or a path (the file, a package
                folder, a mesh) lies outside the allowed folders (field ``robot.urdf`` or
                ``robot.package_dirs[i]``).
            InvalidUrdfError: The file, a package folder or a mesh does not exist, a path is
                not absolute, the file is not well-formed XML or holds a DTD or an entity, or
                a mesh's format is not supported.
            UrdfTooLargeError: The file or its meshes are above the caps of
                :mod:`service.urdf_files`.
            robots.RobotDataError: The file is not a valid URDF, a mesh cannot be loaded, or a
                collision mesh is flat or unbounded.
            robots.UnknownFrameError: The tool frame or a locked joint is not in the model
                (``known`` lists the frames or joints).
            robots.UnknownCollisionModelError: ``collision_model`` is not the file's own.
            robots.FixedJointError: A joint of ``fixed_joints`` is not locked, or a value is
                outside its joint's limits.
        """
        urdf = self.access.check(spec.urdf, "robot.urdf")
        dirs = tuple(
            self.access.check(d, f"robot.package_dirs[{i}]")
            for i, d in enumerate(spec.package_dirs)
        )
        if not urdf.is_file():
            raise InvalidUrdfError(f"robot.urdf = {spec.urdf!r}: no such file", "robot.urdf")
        for i, folder in enumerate(dirs):
            if not folder.is_dir():
                field = f"robot.package_dirs[{i}]"
                raise InvalidUrdfError(f"{field} = {spec.package_dirs[i]!r}: no such folder", field)
        fixed = tuple(sorted((fixed_joints or {}).items()))
        key = _Key(
            urdf,
            urdf.stat().st_mtime_ns,
            spec.tool_frame,
            dirs,
            spec.task_dim,
            tuple(spec.locked_joints),
            fixed,
            collision_model,
        )
        robot = self._robots.get(key)
        if robot is not None:
            self._robots.move_to_end(key)
            return robot
        document = read_urdf(urdf, (*dirs, *self.access.folders), self.access.confine)
        robot = robots.load_urdf(
            urdf,
            spec.tool_frame,
            dirs,
            locked_joints=spec.locked_joints,
            fixed_joints=dict(fixed),
            collision_model=collision_model,
            task_dim=spec.task_dim,
            name=spec.name,
            text=document.text,
        )
        document.check_loaded(robot.collision_model.ngeoms, robot.visual_model.ngeoms)
        robot.convex_geometries()  # a flat or unbounded collision mesh is refused here, once
        self._robots[key] = robot
        while len(self._robots) > self.size:
            self._robots.popitem(last=False)
        return robot
