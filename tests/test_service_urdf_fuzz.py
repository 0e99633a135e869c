"""Hostile URDF documents against a running worker with ``--allow-urdf``.

Hypothesis writes at least :data:`EXAMPLES` documents into the allowed folder — broken XML,
entities, absurd numbers, meshes that escape by every route, missing tool frames, zero masses,
cyclic or disconnected trees — and plans with each. Every reply must be a plan or a documented
error code other than ``internal``; inotify watches a canary mesh outside the folder (and the
folder it lies in), which no document may make the worker open; the worker is the same process
and plans afterwards.
"""

from __future__ import annotations

import itertools
from collections import Counter
from collections.abc import Iterator
from pathlib import Path
from typing import Any, Final

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from inotify_simple import INotify, flags
from urdf_documents import ENTITIES, TOOL, Folders, escaping_meshes, make_folders, one_joint
from zenoh_fixtures import RunningProcess, serving

from clients import PlanClient, PlanError
from service.protocol import ErrorCode, PlanResponse

EXAMPLES: Final = 300
"""Documents sent."""
WATCHED: Final = flags.OPEN | flags.ACCESS
"""What inotify reports of the canary: any open or read."""
NUMBERS: Final = st.sampled_from(
    ["0", "1", "-1", "0.5", "3", "1e308", "-1e308", "1e400", "nan", "inf", "-0", "abc", "", "1 2"]
)
"""Values of numeric attributes, absurd ones included."""
NAMES: Final = st.sampled_from(["base", "arm", "forearm", TOOL, "missing"])
"""Link names: repeated, missing from the document, or the tool."""
TOOL_FRAMES: Final = st.sampled_from([TOOL, TOOL, TOOL, "gripper"])
"""The tool frame of a request: mostly one the documents have."""
MESHES: Final = st.sampled_from(
    [
        "meshes/link1.stl",
        "{allowed}/meshes/link1.stl",
        "file://meshes/link1.stl",
        "meshes/none.stl",
        "meshes/fifo.stl",
        "meshes/folder.stl",
        "meshes/link1.txt",
        "http://127.0.0.1:1/a.stl",
        "package://nowhere/a.stl",
        "/dev/zero.stl",
        "meshes/materials_out.obj",
        "meshes/image_out.dae",
        *["{escape}"] * 4,
    ]
)
"""Mesh filenames; ``{escape}`` (often) stands for one of :func:`escaping_meshes`."""


def _vector(n: int) -> st.SearchStrategy[str]:
    return st.lists(NUMBERS, min_size=n, max_size=n).map(" ".join)


def _geometry() -> st.SearchStrategy[str]:
    return st.one_of(
        st.just(""),
        _vector(3).map(lambda v: f'<box size="{v}"/>'),
        NUMBERS.map(lambda r: f'<sphere radius="{r}"/>'),
        st.tuples(NUMBERS, NUMBERS).map(lambda t: f'<cylinder radius="{t[0]}" length="{t[1]}"/>'),
        st.tuples(MESHES, _vector(3)).map(lambda t: f'<mesh filename="{t[0]}" scale="{t[1]}"/>'),
        MESHES.map(lambda m: f'<mesh filename="{m}"/>'),
    )


@st.composite
def _link(draw: st.DrawFn) -> str:
    name = draw(NAMES)
    mass = draw(NUMBERS)
    inertial = f'<inertial><mass value="{mass}"/><inertia ixx="{draw(NUMBERS)}" ixy="0" ' + (
        'ixz="0" iyy="1" iyz="0" izz="1"/></inertial>'
    )
    body = "".join(
        f'<{kind}><origin xyz="{draw(_vector(3))}"/>'
        f"<geometry>{draw(_geometry())}</geometry></{kind}>"
        for kind in draw(st.lists(st.sampled_from(["visual", "collision"]), max_size=2))
    )
    return f'<link name="{name}">{inertial if draw(st.booleans()) else ""}{body}</link>'


@st.composite
def _joint(draw: st.DrawFn) -> str:
    kind = draw(
        st.sampled_from(["revolute", "continuous", "prismatic", "fixed", "floating", "odd"])
    )
    limit = (
        f'<limit lower="{draw(NUMBERS)}" upper="{draw(NUMBERS)}" effort="1" '
        f'velocity="{draw(NUMBERS)}"/>'
    )
    return (
        f'<joint name="{draw(st.sampled_from(["j1", "j2", "j3"]))}" type="{kind}">'
        f'<parent link="{draw(NAMES)}"/><child link="{draw(NAMES)}"/>'
        f'<origin xyz="{draw(_vector(3))}" rpy="{draw(_vector(3))}"/>'
        f'<axis xyz="{draw(_vector(3))}"/>{limit if draw(st.booleans()) else ""}</joint>'
    )


@st.composite
def documents(draw: st.DrawFn) -> str:
    """A URDF document (with ``{allowed}``, ``{escape}`` and ``{canary}`` to fill in)."""
    parts = draw(st.lists(st.one_of(_link(), _joint()), min_size=1, max_size=7))
    mesh = draw(MESHES.map(lambda m: f'<mesh filename="{m}"/>'))
    one = one_joint(draw(st.one_of(st.just(mesh), _geometry())))
    text = draw(st.sampled_from([one, one, f'<robot name="fuzz">{"".join(parts)}</robot>']))
    mutation = draw(
        st.sampled_from(["none"] * 4 + ["truncate", "entity", "root", "junk", "encoding"])
    )
    if mutation == "truncate":
        text = text[: draw(st.integers(0, max(0, len(text) - 1)))]
    elif mutation == "entity":
        entity = draw(st.sampled_from(list(ENTITIES.values())))
        text = f"<!DOCTYPE robot [ {entity} ]>" + text.replace('name="fuzz"', 'name="&e;"')
    elif mutation == "root":
        text = text.replace("<robot", "<model", 1).replace("</robot>", "</model>")
    elif mutation == "encoding":
        name = draw(st.sampled_from(["utf-8", "latin-1", "utf-16", "bogus", "rot13", "hex"]))
        text = f'<?xml version="1.0" encoding="{name}"?>' + text
    elif mutation == "junk":
        at = draw(st.integers(0, len(text)))
        text = (
            text[:at]
            + draw(st.sampled_from(["<", "&", "\x01", "]]>", "<!--", "\u00e9"]))
            + text[at:]
        )
    return text


@pytest.fixture(scope="module")
def folders(tmp_path_factory: pytest.TempPathFactory) -> Folders:
    return make_folders(tmp_path_factory.mktemp("fuzz"))


@pytest.fixture(scope="module")
def service(
    folders: Folders, tmp_path_factory: pytest.TempPathFactory
) -> Iterator[tuple[RunningProcess, PlanClient]]:
    log = tmp_path_factory.mktemp("fuzz-logs") / "serve.log"
    with serving(log, "--allow-urdf", str(folders.allowed)) as running:
        yield running


@pytest.fixture(scope="module")
def canary(folders: Folders) -> Iterator[INotify]:
    """inotify watches of the canary and of the folder outside, set before any request."""
    with INotify() as watch:
        watch.add_watch(folders.outside, WATCHED)
        watch.add_watch(folders.canary, WATCHED)
        yield watch


def _request(path: Path, tool: str, dofs: int, planner: str) -> dict[str, Any]:
    """A short plan with the URDF robot of ``path``."""
    return {
        "robot": {"urdf": str(path), "tool_frame": tool, "task_dim": 3},
        "planner": planner,
        "start": [0.0] * dofs,
        "goal": [0.3, 0.1, 0.2],
        "world": {"obstacles": []},
        "nb_steps": 5,
    }


def _plan(client: PlanClient, request: dict[str, Any]) -> str:
    """``plan``, or the error reply's code.

    Raises:
        AssertionError: The reply is not a plan or a documented error other than ``internal``.
    """
    try:
        reply = client.plan(request)
    except PlanError as exc:
        assert exc.code in set(ErrorCode) and exc.code is not ErrorCode.INTERNAL, str(exc)
        assert exc.detail.message, "an error reply without a message"
        return exc.code.value
    assert isinstance(reply, PlanResponse) and reply.reason, reply
    return "plan"


def test_hostile_urdfs_get_documented_replies_and_nothing_outside_is_read(
    service: tuple[RunningProcess, PlanClient], folders: Folders, canary: INotify
) -> None:
    proc, client = service
    seen: Counter[str] = Counter()
    number = itertools.count()

    @settings(
        max_examples=EXAMPLES,
        deadline=None,
        derandomize=True,
        database=None,
        suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large],
    )
    @given(documents(), st.sampled_from([1, 1, 1, 0, 2]), TOOL_FRAMES, st.data())
    def one(document: str, dofs: int, tool: str, data: st.DataObject) -> None:
        escape = data.draw(st.sampled_from(list(escaping_meshes(folders).values())))
        text = document.format_map(
            {"allowed": folders.allowed, "escape": escape, "canary": folders.canary}
        )
        path = folders.allowed / f"doc{next(number)}.urdf"
        path.write_text(text)
        planner = data.draw(st.sampled_from(["potential", "clfcbf"]))
        seen[_plan(client, _request(path, tool, dofs, planner))] += 1

    one()
    assert sum(seen.values()) >= EXAMPLES, seen
    assert {"plan", "forbidden", "invalid_request", "wrong_dimension"} <= set(seen), seen
    assert canary.read(timeout=0) == [], "a file outside the allowed folder was opened"
    (health,) = client.health()
    assert health.pid in proc.children()
    path = folders.allowed / "after.urdf"
    path.write_text(one_joint())
    reachable = {"goal": [0.3, 0.4, 0.0], "nb_steps": 300}
    assert client.plan({**_request(path, TOOL, 1, "potential"), **reachable}).goal_reached
    folders.canary.read_bytes()  # the watch does see an open
    assert canary.read(timeout=1000) != []
