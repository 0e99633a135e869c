"""The files one URDF document makes the service read, checked before Pinocchio reads any.

A URDF names mesh files in ``<mesh filename="...">`` as a path relative to the URDF's folder,
an absolute path, a ``file://`` URI or a ``package://<package>/<path>`` URI. Each is resolved
here the way Pinocchio would (a package is looked up in the request's package folders, then in
the allowed folders), symlinks and ``..`` included, and must lie inside the folders the service
allows, be a regular file of a supported format and not be too large. Pinocchio then parses the
checked document with every mesh path replaced by its resolved absolute path, so it reads
exactly the files checked here and no search path of its own (``ROS_PACKAGE_PATH``) applies.

The files a mesh itself names are checked the same way: an OBJ's material libraries
(``mtllib``, and ``<name>.mtl`` beside it, which the mesh loader opens) and a COLLADA file's
images (``<init_from>``, which the viewer embeds into its pages). The document and every COLLADA
file are read with :mod:`defusedxml`: DTDs, entities and external references are refused, so no
entity can expand or name a file.
"""

from __future__ import annotations

import stat
import xml.etree.ElementTree as ET
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Final
from urllib.parse import unquote

from defusedxml import DefusedXmlException
from defusedxml.ElementTree import fromstring

from service.errors import InvalidUrdfError, UrdfTooLargeError

MAX_URDF_BYTES: Final = 4 * 1024 * 1024
"""Largest URDF file a request may name [bytes]."""
MAX_MESH_BYTES: Final = 64 * 1024 * 1024
"""Largest mesh file a URDF may name [bytes]."""
MAX_MESH_TOTAL_BYTES: Final = 256 * 1024 * 1024
"""Largest sum of the sizes of the distinct mesh files of one URDF [bytes]."""
MAX_MESHES: Final = 2000
"""Most ``<mesh>`` elements in one URDF."""
MESH_FORMATS: Final = (".dae", ".obj", ".ply", ".stl")
"""Mesh file extensions the service loads (lower case)."""
FIELD: Final = "robot.urdf"
"""The request field every error of a URDF's contents names."""

Confine = Callable[[str, str], Path]
"""Resolves a path and checks it lies inside the allowed folders: ``(path, what) -> real``.

Raises :class:`service.errors.ForbiddenError` naming ``what`` when the path is outside."""


@dataclass(frozen=True)
class UrdfDocument:
    """A URDF file whose every referenced file was checked.

    Attributes:
        path: The URDF file, resolved.
        text: The document Pinocchio parses: the file's XML with every mesh path replaced by
            the resolved absolute path.
        meshes: The distinct mesh files it reads, resolved.
        collisions: Its links' ``<collision>`` elements.
        visuals: Its links' ``<visual>`` elements.
    """

    path: Path
    text: str
    meshes: tuple[Path, ...]
    collisions: int
    visuals: int

    def check_loaded(self, collisions: int, visuals: int) -> None:
        """Check that a model built from :attr:`text` kept every geometry.

        Pinocchio's URDF parser leaves out, with a line on standard error only, a
        ``<collision>`` or ``<visual>`` element whose values do not parse (e.g. ``nan`` in a
        size): a robot without them would be planned as if those bodies did not exist.

        Args:
            collisions: The collision geometries of the model.
            visuals: Its visual geometries.

        Raises:
            InvalidUrdfError: Fewer geometries than elements.
        """
        for kind, elements, loaded in (
            ("collision", self.collisions, collisions),
            ("visual", self.visuals, visuals),
        ):
            if loaded < elements:
                raise InvalidUrdfError(
                    f"{FIELD} = {str(self.path)!r}: {elements - loaded} of its {elements} "
                    f"<{kind}> elements could not be read (a value that is not a finite number, "
                    "or a geometry other than box, cylinder, sphere or mesh?)",
                    FIELD,
                )


def _regular_size(path: Path, what: str) -> int:
    """The size of ``path`` [bytes], if it is an existing regular file.

    Raises:
        InvalidUrdfError: It does not exist or is not a regular file (a folder, a FIFO, a
            device).
    """
    try:
        info = path.stat()
    except OSError as exc:
        raise InvalidUrdfError(f"{what}: no such file ({exc.strerror})", FIELD) from exc
    if not stat.S_ISREG(info.st_mode):
        raise InvalidUrdfError(f"{what}: not a regular file", FIELD)
    return info.st_size


def _parse(path: Path, data: bytes, what: str = "", root_tag: str | None = "robot") -> ET.Element:
    """The root element of an XML file's bytes.

    Args:
        path: The file.
        data: Its bytes.
        what: What it is, for errors (``robot.urdf = '<path>'`` if empty).
        root_tag: The root element it must have, if any.

    Raises:
        InvalidUrdfError: The bytes are not well-formed XML, hold a DTD, an entity or an
            external reference, or the root element is not ``root_tag``.
    """
    what = what or f"{FIELD} = {str(path)!r}"
    try:
        root: ET.Element = fromstring(data, forbid_dtd=True)
    except DefusedXmlException as exc:
        raise InvalidUrdfError(
            f"{what} is refused: DTDs, entities and external references are not allowed "
            f"in a URDF or its meshes ({type(exc).__name__})",
            FIELD,
        ) from exc
    except ET.ParseError as exc:
        raise InvalidUrdfError(f"{what} is not well-formed XML: {exc}", FIELD) from exc
    except (ValueError, LookupError) as exc:  # an encoding Python cannot decode, or unknown
        raise InvalidUrdfError(f"{what} is not readable XML: {exc}", FIELD) from exc
    if root_tag is not None and root.tag != root_tag:
        raise InvalidUrdfError(
            f"{what}: the root element is <{root.tag}>; a URDF's root element must be <{root_tag}>",
            FIELD,
        )
    return root


def _obj_libraries(data: bytes) -> list[str]:
    """The material libraries an OBJ file names (``mtllib``), each whole and word by word."""
    names: list[str] = []
    for line in data.splitlines():
        words = line.strip().split()
        if words and words[0] == b"mtllib":
            rest = [w.decode("utf-8", "replace") for w in words[1:]]
            names += [" ".join(rest), *rest] if len(rest) > 1 else rest
    return names


def _dae_images(mesh: Path, what: str) -> list[str]:
    """The image files a COLLADA file names (``<init_from>``, URIs unquoted).

    Raises:
        InvalidUrdfError: The file is not well-formed XML, or holds a DTD or an entity.
    """
    root = _parse(mesh, mesh.read_bytes(), what=what, root_tag=None)
    names = []
    for element in root.iter():
        if element.tag.rsplit("}", 1)[-1] == "init_from":
            text = "".join(element.itertext()).strip()
            if text:
                names.append(unquote(text))
    return names


class _Meshes:
    """Resolves and checks the mesh paths of one URDF.

    Args:
        folder: The URDF's folder, resolved (relative mesh paths start there).
        package_dirs: Folders searched for ``package://`` packages, in order.
        confine: The access check of every resolved path.
    """

    def __init__(self, folder: Path, package_dirs: Sequence[Path], confine: Confine) -> None:
        self.folder = folder
        self.package_dirs = tuple(package_dirs)
        self.confine = confine
        self.sizes: dict[Path, int] = {}
        self.total = 0

    def resolve(self, name: str) -> Path:
        """The checked, resolved file of a mesh ``filename``.

        Raises:
            ForbiddenError: It resolves outside the allowed folders.
            InvalidUrdfError: Its scheme or format is not supported, or it is missing.
            UrdfTooLargeError: It, or all meshes together, are above the caps.
        """
        what = f"mesh {name!r}"
        if name.startswith("package://"):
            candidate = self._package(name, what)
        elif name.startswith("file://"):
            candidate = str(self.folder / name.removeprefix("file://"))
        elif "://" in name:
            scheme = name.split("://", 1)[0]
            raise InvalidUrdfError(
                f"{what}: the scheme {scheme}:// is not supported; a mesh is a path relative "
                "to the URDF's folder, an absolute path, file:// or package://",
                FIELD,
            )
        else:
            candidate = str(self.folder / name)
        if Path(name).suffix.lower() not in MESH_FORMATS:
            raise InvalidUrdfError(
                f"{what}: the format {Path(name).suffix or '(no extension)'!r} is not supported; "
                f"the supported mesh formats are {', '.join(MESH_FORMATS)}",
                FIELD,
                allowed=MESH_FORMATS,
            )
        real = self.confine(candidate, what)
        if real.suffix.lower() not in MESH_FORMATS:
            raise InvalidUrdfError(
                f"{what} resolves to {str(real)!r}, whose format {real.suffix!r} is not "
                f"supported; the supported mesh formats are {', '.join(MESH_FORMATS)}",
                FIELD,
                allowed=MESH_FORMATS,
            )
        size = self.sizes.get(real)
        if size is None:
            size = _regular_size(real, what)
            if size > MAX_MESH_BYTES:
                raise UrdfTooLargeError(f"{what} has {size} bytes", f"{MAX_MESH_BYTES} bytes")
            self.sizes[real] = size
            self._check_references(real, what)
        self.total += size
        if self.total > MAX_MESH_TOTAL_BYTES:
            raise UrdfTooLargeError(
                f"the URDF's <mesh> elements load {self.total} bytes or more",
                f"{MAX_MESH_TOTAL_BYTES} bytes",
            )
        return real

    def _check_references(self, mesh: Path, what: str) -> None:
        """Check the files a mesh itself names: an OBJ's material libraries, a DAE's images.

        Pinocchio's mesh loader opens an OBJ's ``mtllib`` files (and ``<name>.mtl`` beside
        it); the viewer embeds the images a DAE's ``<init_from>`` names into its pages. Each
        must lie inside the allowed folders and, if it exists, be a regular file.

        Raises:
            ForbiddenError: A named file resolves outside the allowed folders.
            InvalidUrdfError: A named file is not a regular file, or a DAE is not well-formed
                XML or holds a DTD or an entity.
        """
        suffix = mesh.suffix.lower()
        if suffix == ".obj":
            names = [*_obj_libraries(mesh.read_bytes()), mesh.with_suffix(".mtl").name]
        elif suffix == ".dae":
            names = _dae_images(mesh, what)
        else:
            return
        for name in names:
            named = f"{name!r}, named by {what},"
            real = self.confine(str(mesh.parent / name.removeprefix("file://")), named)
            if real.exists():
                _regular_size(real, f"{name!r}, named by {what}")

    def _package(self, name: str, what: str) -> str:
        """The path of a ``package://`` mesh in the first package folder that holds it.

        Raises:
            ForbiddenError: The path found resolves outside the allowed folders.
            InvalidUrdfError: No package folder holds it.
        """
        rest = name.removeprefix("package://")
        for folder in self.package_dirs:
            candidate = folder / rest
            real = self.confine(str(candidate), what)
            if real.exists():
                return str(candidate)
        searched = ", ".join(str(f) for f in self.package_dirs)
        raise InvalidUrdfError(
            f"{what}: not found in the package folders ({searched}); give the folder that "
            "holds the package in robot.package_dirs",
            FIELD,
        )


def read_urdf(path: Path, package_dirs: Sequence[Path], confine: Confine) -> UrdfDocument:
    """The checked document of a URDF file.

    Args:
        path: The URDF file, resolved and allowed.
        package_dirs: Folders searched for ``package://`` meshes, in order.
        confine: The access check of every resolved path.

    Raises:
        ForbiddenError: A mesh resolves outside the allowed folders (the message names it).
        InvalidUrdfError: The file is missing, not well-formed XML, holds a DTD or an entity,
            or a mesh is missing, of an unsupported format or scheme (field ``robot.urdf``).
        UrdfTooLargeError: The file, a mesh, all meshes or their number are above the caps.
    """
    size = _regular_size(path, f"{FIELD} = {str(path)!r}")
    if size > MAX_URDF_BYTES:
        raise UrdfTooLargeError(
            f"{FIELD} = {str(path)!r} has {size} bytes", f"{MAX_URDF_BYTES} bytes"
        )
    root = _parse(path, path.read_bytes())
    elements = root.findall(".//mesh")
    if len(elements) > MAX_MESHES:
        raise UrdfTooLargeError(
            f"{FIELD} has {len(elements)} <mesh> elements", f"{MAX_MESHES} meshes"
        )
    meshes = _Meshes(path.parent, package_dirs, confine)
    for element in elements:
        name = element.get("filename")
        if name is None:
            raise InvalidUrdfError("a <mesh> element has no filename attribute", FIELD)
        element.set("filename", str(meshes.resolve(name)))
    text = ET.tostring(root, encoding="unicode")
    return UrdfDocument(
        path,
        text,
        tuple(meshes.sizes),
        collisions=len(root.findall("./link/collision")),
        visuals=len(root.findall("./link/visual")),
    )
