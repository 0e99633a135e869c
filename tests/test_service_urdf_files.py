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
from service import urdf_files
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
def test_a_flat_or_unbounded_collision_mesh_is_refused_when_loaded(
    cache: UrdfRobots, folders: Folders, scale: str
) -> None:
    mesh = f'<mesh filename="meshes/link1.stl" scale="{scale}"/>'
    with pytest.raises(robots.RobotDataError, match=r"is flat|not a finite number") as caught:
        _load(cache, folders, one_joint(mesh), "flat.urdf")
    assert len(cache) == 0
    detail = error_detail(caught.value)
    assert (detail.code, detail.field) == (ErrorCode.INVALID_REQUEST, "robot.urdf")
    assert detail.message.startswith("robot.urdf: collision mesh 'arm_0'")


TETRAHEDRON = "v 0 0 0\nv 0.1 0 0\nv 0 0.1 0\nv 0 0 0.1\nf 1 2 3\nf 1 2 4\nf 1 3 4\nf 2 3 4\n"
"""A small closed OBJ mesh."""


def _obj(folders: Folders, name: str, mtllib: str | None) -> str:
    """An OBJ tetrahedron ``name`` in the allowed folder that names ``mtllib``; its URDF."""
    header = "" if mtllib is None else f"mtllib {mtllib}\n"
    (folders.allowed / name).write_text(header + TETRAHEDRON)
    return one_joint(f'<mesh filename="{name}"/>')


def test_an_obj_whose_materials_stay_inside_loads(cache: UrdfRobots, folders: Folders) -> None:
    (folders.allowed / "inside.mtl").write_text("newmtl grey\nKd 0.5 0.5 0.5\n")
    robot = _load(cache, folders, _obj(folders, "inside.obj", "inside.mtl"), "obj_in.urdf")
    assert robot.collision_model.geometryObjects[0].meshPath.endswith("inside.obj")


def test_an_obj_naming_materials_outside_is_forbidden(cache: UrdfRobots, folders: Folders) -> None:
    escape = f"../outside/{folders.canary.name}"
    with pytest.raises(ForbiddenError, match=re.escape(f"{escape!r}, named by mesh 'out.obj'")):
        _load(cache, folders, _obj(folders, "out.obj", escape), "obj_out.urdf")
    (folders.allowed / "beside.mtl").symlink_to(folders.canary)
    with pytest.raises(ForbiddenError, match=re.escape("'beside.mtl', named by mesh 'beside.obj'")):
        _load(cache, folders, _obj(folders, "beside.obj", None), "obj_beside.urdf")


def test_an_obj_naming_a_fifo_is_refused_without_opening_it(
    cache: UrdfRobots, folders: Folders
) -> None:
    with pytest.raises(InvalidUrdfError, match="not a regular file"):
        _load(cache, folders, _obj(folders, "fifo.obj", "meshes/fifo.stl"), "obj_fifo.urdf")


def _dae(folders: Folders, name: str, body: str) -> str:
    """A COLLADA file ``name`` in the allowed folder holding ``body``; its URDF (visual)."""
    (folders.allowed / name).write_text(
        '<?xml version="1.0"?><COLLADA xmlns="http://www.collada.org/2005/11/COLLADASchema" '
        f'version="1.4.1">{body}</COLLADA>'
    )
    return _with_visual(name)


def _with_visual(name: str) -> str:
    """The URDF of :func:`one_joint` whose base link shows the mesh ``name``."""
    visual = f'<visual><geometry><mesh filename="{name}"/></geometry></visual>'
    return one_joint().replace('<link name="base"/>', f'<link name="base">{visual}</link>')


def test_a_dae_naming_an_image_outside_is_forbidden(cache: UrdfRobots, folders: Folders) -> None:
    image = f"file://{folders.canary}"
    body = f"<library_images><image id='i'><init_from>{image}</init_from></image></library_images>"
    with pytest.raises(ForbiddenError, match=re.escape("named by mesh 'image.dae'")):
        _load(cache, folders, _dae(folders, "image.dae", body), "dae_out.urdf")
    body = body.replace(image, "../outside/canary%2Estl")
    with pytest.raises(ForbiddenError, match="resolves to"):
        _load(cache, folders, _dae(folders, "quoted.dae", body), "dae_quoted.urdf")


def test_a_dae_with_an_entity_is_refused(cache: UrdfRobots, folders: Folders) -> None:
    path = folders.allowed / "entity.dae"
    entity = ENTITIES["external entity"].format(canary=folders.canary)
    path.write_text(f"<!DOCTYPE COLLADA [ {entity} ]><COLLADA>&e;</COLLADA>")
    text = _with_visual("entity.dae")
    with pytest.raises(InvalidUrdfError, match="DTDs, entities and external references"):
        _load(cache, folders, text, "dae_entity.urdf")


@pytest.mark.parametrize("encoding", ["bogus", "rot13", "hex"])
def test_an_unknown_encoding_is_an_invalid_request(
    cache: UrdfRobots, folders: Folders, encoding: str
) -> None:
    text = f'<?xml version="1.0" encoding="{encoding}"?>' + one_joint()
    with pytest.raises(InvalidUrdfError, match="is not readable XML") as caught:
        _load(cache, folders, text, "encoding.urdf")
    assert error_detail(caught.value).code == ErrorCode.INVALID_REQUEST


def test_the_mesh_cap_counts_every_element(
    cache: UrdfRobots, folders: Folders, monkeypatch: pytest.MonkeyPatch
) -> None:
    size = (folders.allowed / "meshes" / "link1.stl").stat().st_size
    monkeypatch.setattr(urdf_files, "MAX_MESH_TOTAL_BYTES", 3 * size)
    three = one_joint().replace(
        "</link>\n  <link name",
        "<collision><geometry><mesh filename='meshes/link1.stl'/>"
        "</geometry></collision>" * 2 + "</link>\n  <link name",
        1,
    )
    assert three.count("meshes/link1.stl") == 3
    _load(cache, folders, three, "three.urdf")
    extra = "<collision><geometry><mesh filename='meshes/link1.stl'/></geometry></collision>"
    four = three.replace("<collision>", extra + "<collision>", 1)
    with pytest.raises(UrdfTooLargeError, match=f"load {4 * size} bytes"):
        _load(cache, folders, four, "four.urdf")


def test_a_mesh_whose_file_has_another_format_is_refused(
    cache: UrdfRobots, folders: Folders
) -> None:
    (folders.allowed / "blob.gltf").write_text("{}")
    (folders.allowed / "alias.stl").symlink_to(folders.allowed / "blob.gltf")
    with pytest.raises(InvalidUrdfError, match=re.escape("whose format '.gltf' is not supported")):
        _load(cache, folders, one_joint('<mesh filename="alias.stl"/>'), "alias.urdf")
