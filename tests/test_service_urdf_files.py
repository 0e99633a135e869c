"""The files a URDF robot makes the service read: every mesh confined to the allowed folders.

In process, on real files (symlinks, a FIFO, a canary mesh outside); the same checks through a
running service are in ``test_service_urdf_fuzz.py``.
"""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest
from urdf_documents import ENTITIES, TOOL, Folders, escaping_meshes, make_folders, one_joint

import robots
from robots import erd
from service.errors import ForbiddenError, InvalidUrdfError, UrdfTooLargeError, error_detail
from service.protocol import ErrorCode, UrdfRobotSpec
from service.urdf_files import MAX_URDF_BYTES, MESH_FORMATS
from service.urdf_robots import UrdfAccess, UrdfRobots


@pytest.fixture(scope="module")
def folders(tmp_path_factory: pytest.TempPathFactory) -> Folders:
    return make_folders(tmp_path_factory.mktemp("confined"))


@pytest.fixture
def cache(folders: Folders) -> UrdfRobots:
    return UrdfRobots(UrdfAccess.create([folders.allowed]))


def _load(cache: UrdfRobots, folders: Folders, text: str, name: str) -> robots.Robot:
    """The robot of ``text``, written to ``name`` in the allowed folder."""
    path = folders.allowed / name
    path.write_text(text)
    return cache.get(UrdfRobotSpec(urdf=str(path), tool_frame=TOOL, task_dim=3))


def test_a_urdf_whose_meshes_stay_inside_loads_with_those_meshes(
    cache: UrdfRobots, folders: Folders
) -> None:
    names = ["meshes/link1.stl", f"{folders.allowed}/meshes/link1.stl", "file://meshes/link1.stl"]
    for i, name in enumerate(names):
        robot = _load(cache, folders, one_joint(f'<mesh filename="{name}"/>'), f"inside{i}.urdf")
        (geometry,) = robot.collision_model.geometryObjects
        assert geometry.meshPath == str((folders.allowed / "meshes" / "link1.stl").resolve())


def test_the_checked_document_builds_the_same_panda_as_its_file() -> None:
    panda = robots.load("panda")
    share = erd.share_dir()
    checked = UrdfRobots(UrdfAccess.create([share])).get(
        UrdfRobotSpec(urdf=str(panda.urdf), tool_frame=panda.tool_frame, task_dim=3)
    )
    plain = robots.load_urdf(panda.urdf, panda.tool_frame)
    q = pin.randomConfiguration(plain.model, -np.ones(9), np.ones(9))
    for robot in (checked, plain):
        pin.framesForwardKinematics(robot.model, robot.data, q)
        pin.updateGeometryPlacements(
            robot.model, robot.data, robot.collision_model, robot.collision_data
        )
    for ours, theirs, data in zip(
        checked.collision_model.geometryObjects,
        plain.collision_model.geometryObjects,
        zip(checked.collision_data.oMg, plain.collision_data.oMg, strict=True),
        strict=True,
    ):
        assert (ours.name, ours.meshPath) == (theirs.name, theirs.meshPath)
        np.testing.assert_allclose(data[0].homogeneous, data[1].homogeneous, atol=1e-12)
    assert [g.meshPath for g in checked.visual_model.geometryObjects] == [
        g.meshPath for g in plain.visual_model.geometryObjects
    ]


@pytest.mark.parametrize("how", list(escaping_meshes(Folders(Path("/a"), Path("/b")))))
def test_a_mesh_that_resolves_outside_is_forbidden_naming_it(
    cache: UrdfRobots, folders: Folders, how: str
) -> None:
    name = escaping_meshes(folders)[how]
    with pytest.raises(ForbiddenError) as caught:
        _load(cache, folders, one_joint(f'<mesh filename="{name}"/>'), "escape.urdf")
    assert f"mesh {name!r} resolves to {str(folders.canary.resolve())!r}" in str(caught.value)
    assert "--allow-urdf" in str(caught.value) and caught.value.field == "robot.urdf"


BAD_MESHES = {
    "missing": ("meshes/none.stl", "mesh 'meshes/none.stl': no such file"),
    "a FIFO": ("meshes/fifo.stl", "mesh 'meshes/fifo.stl': not a regular file"),
    "a folder": ("meshes/folder.stl", "mesh 'meshes/folder.stl': not a regular file"),
    "a format": ("meshes/link1.txt", "the format '.txt' is not supported"),
    "no extension": ("meshes/link1", "the format '(no extension)' is not supported"),
    "a scheme": ("http://example.com/a.stl", "the scheme http:// is not supported"),
    "package not found": ("package://nowhere/a.stl", "not found in the package folders"),
}


@pytest.mark.parametrize("case", list(BAD_MESHES))
def test_a_mesh_that_cannot_be_used_is_an_invalid_request_naming_it(
    cache: UrdfRobots, folders: Folders, case: str
) -> None:
    name, message = BAD_MESHES[case]
    with pytest.raises(InvalidUrdfError, match=re.escape(message)) as caught:
        _load(cache, folders, one_joint(f'<mesh filename="{name}"/>'), "bad_mesh.urdf")
    detail = error_detail(caught.value)
    assert (detail.code, detail.field) == (ErrorCode.INVALID_REQUEST, "robot.urdf")
    if case.startswith("a format") or case == "no extension":
        assert detail.allowed == list(MESH_FORMATS)


def _doctype(folders: Folders, entity: str) -> str:
    return f'<?xml version="1.0"?>\n<!DOCTYPE robot [ {entity} ]>\n' + one_joint(
        '<mesh filename="meshes/link1.stl"/>', "&e;"
    )


@pytest.mark.parametrize("case", [*ENTITIES, "DTD only"])
def test_entities_and_dtds_are_refused(cache: UrdfRobots, folders: Folders, case: str) -> None:
    if case == "DTD only":
        text = '<!DOCTYPE robot SYSTEM "http://example.com/r.dtd">' + one_joint()
    else:
        entity = ENTITIES[case].format(canary=folders.canary)
        text = f"<!DOCTYPE robot [ {entity} ]>\n" + one_joint(name="&e;")
    with pytest.raises(InvalidUrdfError, match="DTDs, entities and external references"):
        _load(cache, folders, text, "entity.urdf")


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("<robot name='x'><link name='a'>", "is not well-formed XML"),
        ("<model name='x'/>", "the root element is <model>"),
        (one_joint("<box size='1 nan 1'/>"), "1 of its 1 <collision> elements could not be read"),
        (one_joint("<capsule radius='1' length='1'/>"), "<collision> elements could not be read"),
    ],
)
def test_a_malformed_document_is_an_invalid_request(
    cache: UrdfRobots, folders: Folders, text: str, message: str
) -> None:
    with pytest.raises(InvalidUrdfError, match=message):
        _load(cache, folders, text, "malformed.urdf")


def test_a_huge_file_is_too_large_before_it_is_parsed(cache: UrdfRobots, folders: Folders) -> None:
    text = one_joint().replace("<robot", "<!--" + "x" * MAX_URDF_BYTES + "--><robot", 1)
    with pytest.raises(UrdfTooLargeError, match=f"above the cap of {MAX_URDF_BYTES} bytes") as e:
        _load(cache, folders, text, "huge.urdf")
    assert error_detail(e.value).code == ErrorCode.TOO_LARGE


@pytest.mark.parametrize("scale", ["0 0 0", "1 1 0", "1e300 1e300 1e300"])
def test_a_flat_or_unbounded_collision_mesh_is_refused_before_its_hull_is_built(
    cache: UrdfRobots, folders: Folders, scale: str
) -> None:
    mesh = f'<mesh filename="meshes/link1.stl" scale="{scale}"/>'
    robot = _load(cache, folders, one_joint(mesh), "flat.urdf")
    with pytest.raises(robots.RobotDataError, match=r"is flat|not a finite number") as caught:
        robot.convex_geometries()
    detail = error_detail(caught.value)
    assert (detail.code, detail.field) == (ErrorCode.INVALID_REQUEST, "robot.urdf")
    assert detail.message.startswith("robot.urdf: collision mesh 'arm_0'")
