"""Hypothesis strategies of plan request payloads: valid-ish requests, mutated and mangled.

A valid-ish request has the right fields for one robot with a small ``nb_steps`` and
``"fallback": "none"`` (so that the plans are quick: a short plan of a spatial arm would
otherwise be planned again by RRT-Connect), and then zero to three mutations: a field
dropped, a field added, a value replaced by one of another type, an infinite, NaN, huge or
negative number, a deeply nested array or object, or a lone surrogate escape. A few payloads
are then mangled as bytes: truncated, given bytes that are not UTF-8, padded above the size
cap, or replaced by other JSON or by random bytes."""

from __future__ import annotations

import json
import math
import re
from typing import Any, Final

from hypothesis import strategies as st

import robots
from service.protocol import MAX_OBSTACLES, MAX_REQUEST_BYTES

RAW_MARK: Final = "\x00raw:"
"""A string value starting with this is written as the raw JSON text that follows it."""
_RAW_VALUE = re.compile(r'"\\u0000raw:((?:[^"\\]|\\.)*)"')

ROBOT_NAMES: Final = ("point", "two_link", "panda", "ur5")
JOINT_RANGES: Final = {
    name: [(float(lo), float(hi)) for lo, hi in zip(r.lower_limits, r.upper_limits, strict=True)]
    for name, r in ((n, robots.load(n)) for n in ROBOT_NAMES)
}
"""Joint limits of the robots, one (lower, upper) pair per joint."""
URDF_TWO_LINK: Final = "urdf:two_link"
"""Stands for the two-link arm given by its URDF file in the allowed folder."""
JOINT_RANGES[URDF_TWO_LINK] = JOINT_RANGES["two_link"]
TASK_DIMS: Final = {"point": 2, "two_link": 2, "panda": 3, "ur5": 3, URDF_TWO_LINK: 2}
NEVER_ADDED: Final = frozenset({"visualize"})
"""Fields never added by a mutation (drawing a plan starts a meshcat server)."""
ALLOWED: Final = "@ALLOWED@"
"""Stands for the folder the service allows URDF files from (the test fills it in)."""
OUTSIDE: Final = "@OUTSIDE@"
"""Stands for a folder outside it that holds the same files."""


def raw(text: str) -> str:
    """A value written as the raw JSON ``text`` (e.g. ``1e400``, which JSON has no float for)."""
    return RAW_MARK + text


def render(data: Any) -> bytes:
    """``data`` as JSON text, with :func:`raw` values written as they are."""
    text = json.dumps(data, allow_nan=True)
    return _RAW_VALUE.sub(lambda m: str(json.loads(f'"{m.group(1)}"')), text).encode()


SPECIAL_NUMBERS: Final = (
    0,
    -0.0,
    5e-324,
    -1.0,
    -7,
    1e308,
    -1e308,
    10**30,
    -(10**30),
    2**63,
    math.nan,
    math.inf,
    -math.inf,
    raw("1e400"),
    raw("-1e400"),
    raw("1e-400"),
    raw("1" + "0" * 400),
    raw("-" + "9" * 5000),
)
"""Numbers at the edges: zero, subnormal, huge, integers beyond the float range, non-finite."""

numbers = st.one_of(
    st.floats(-12.0, 12.0),
    st.integers(-20, 20),
    st.sampled_from(SPECIAL_NUMBERS),
)
json_leaves = st.one_of(st.none(), st.booleans(), st.integers(), st.floats(), st.text(max_size=12))
json_values = st.recursive(
    json_leaves,
    lambda inner: (
        st.lists(inner, max_size=3) | st.dictionaries(st.text(max_size=6), inner, max_size=3)
    ),
    max_leaves=8,
)
deeply_nested = st.integers(2, 3000).flatmap(
    lambda n: st.sampled_from(
        [raw("[" * n + "]" * n), raw('{"a":' * n + "1" + "}" * n), raw("[" * n)]
    )
)
lone_surrogates = st.sampled_from(
    [raw('"\\ud800"'), raw('"robot \\udfff"'), raw('{"\\udbff": 1}'), raw('["\\ud83d"]')]
)
weird_values = st.one_of(
    json_values,
    st.sampled_from(SPECIAL_NUMBERS),
    deeply_nested,
    lone_surrogates,
    st.text(min_size=60, max_size=400),
)

SPHERE: Final = {"center": [0.0, 9.0], "radius": 0.2, "influence": 0.5}
coordinates = st.floats(-9.0, 9.0)
sizes = st.floats(0.05, 2.0)
influences = st.floats(0.1, 2.0)
spheres = st.fixed_dictionaries(
    {
        "center": st.lists(coordinates, min_size=2, max_size=3),
        "radius": sizes | st.floats(-12.0, -9.0),
        "influence": influences,
    }
)
rotations: dict[str, st.SearchStrategy[Any]] = {
    "position": st.lists(coordinates, min_size=2, max_size=3),
    "rpy": st.lists(st.floats(-3.2, 3.2), min_size=3, max_size=3),
}
obstacles = st.one_of(
    st.fixed_dictionaries(
        {"type": st.just("box"), "size": st.lists(sizes, min_size=3, max_size=3)},
        optional={**rotations, "orientation": st.just([0.0, 0.0, 0.0, 1.0])},
    ),
    st.fixed_dictionaries(
        {"type": st.sampled_from(["capsule", "cylinder"]), "radius": sizes, "length": sizes},
        optional=rotations,
    ),
    st.fixed_dictionaries(
        {"type": st.just("sphere"), "radius": sizes},
        optional={**rotations, "hollow": st.booleans()},
    ),
).flatmap(lambda o: influences.map(lambda d: {**o, "influence": d}))
worlds = st.one_of(
    st.just("sphereworld"),
    st.fixed_dictionaries(
        {"spheres": st.lists(spheres, max_size=3)},
        optional={"obstacles": st.lists(obstacles, max_size=2)},
    ),
)
small_nb_steps = st.integers(1, 12)
"""``nb_steps`` of the valid-ish requests: every plan of the fuzz stays quick."""
BAD_NB_STEPS: Final = (0, -1, 20_001, 10**30, 1.5, "5", True, None, math.nan, raw("1e400"))
"""``nb_steps`` values that are invalid (a plan of one of them would not be quick)."""
BAD_TIME_LIMITS: Final = (0, -1, 30.0001, 1e9, "1", True, math.nan, raw("1e400"))
BAD_NAMES: Final = ("r2d2", "", "Point", "point ", "mars", "SPHEREWORLD", "rrt", "cubic")
"""Strings that name no robot, world, planner or shape."""

urdf_robots = st.fixed_dictionaries(
    {
        "urdf": st.sampled_from(
            [
                f"{ALLOWED}/two_link.urdf",
                f"{ALLOWED}/two_link.urdf",
                f"{ALLOWED}/escape.urdf",
                f"{ALLOWED}/../outside/two_link.urdf",
                f"{ALLOWED}/missing.urdf",
                f"{ALLOWED}/not_a_urdf.urdf",
                f"{ALLOWED}/meshes",
                f"{ALLOWED}/two_link.urdf\x00.txt",
                f"{OUTSIDE}/two_link.urdf",
                "/etc/passwd",
                "two_link.urdf",
                "",
            ]
        ),
        "tool_frame": st.sampled_from(["tool", "tool", "base", "no_such_frame", ""]),
    },
    optional={
        "package_dirs": st.lists(
            st.sampled_from([ALLOWED, f"{ALLOWED}/meshes", OUTSIDE, f"{ALLOWED}/..", "/", ""]),
            max_size=3,
        ),
        "task_dim": st.sampled_from([2, 2, 3, 4, "2"]),
    },
)
"""URDF robots: the two-link arm's file inside the allowed folder, and files it must refuse."""


@st.composite
def valid_ish(draw: st.DrawFn) -> dict[str, Any]:
    """A request with the right fields for one robot and plausible values of the right types."""
    name = draw(st.sampled_from([*ROBOT_NAMES, URDF_TWO_LINK]))
    robot: str | dict[str, Any] = name
    if name == URDF_TWO_LINK:
        robot = {"urdf": f"{ALLOWED}/two_link.urdf", "tool_frame": "tool", "task_dim": 2}
    dim = TASK_DIMS[name]
    start = st.tuples(*(st.floats(lo, hi) for lo, hi in JOINT_RANGES[name])).map(list)
    request = draw(
        st.fixed_dictionaries(
            {
                "robot": st.just(robot),
                "planner": st.sampled_from(["potential", "clfcbf"]),
                "start": start,
                "goal": st.lists(coordinates, min_size=dim, max_size=dim),
                "nb_steps": small_nb_steps,
                "fallback": st.just("none"),
            },
            optional={
                "version": st.just(1),
                "seed": st.integers(0, 1000),
                "id": st.text(max_size=20),
                "world": worlds,
                "potential": st.fixed_dictionaries(
                    {},
                    optional={
                        "shape": st.sampled_from(["conic", "quadratic"]),
                        "repulsive_weight": st.floats(0.0, 10.0),
                    },
                ),
                "epsilon": st.floats(1e-4, 1.0),
                "time_limit": st.floats(1.0, 30.0),
                "tolerance": st.floats(0.0, 0.1),
                "goal_tolerance": st.floats(1e-3, 1.0),
                "c_v": st.floats(0.1, 10.0),
                "c_h": st.floats(0.1, 10.0),
                "m": st.floats(0.1, 1e4),
                "velocity_bound": st.floats(0.1, 10.0),
                "joint_limits": st.booleans(),
                "protect": st.sampled_from(["tool", "body"]),
            },
        )
    )
    return request


MUTATIONS: Final = (
    "drop",
    "add",
    "retype",
    "edge",
    "name",
    "element",
    "limits",
    "dimension",
    "urdf",
    "steps",
    "deadline",
    "crowd",
)


def _mutate(draw: st.DrawFn, request: dict[str, Any], mutation: str) -> None:
    """Apply one mutation to ``request`` in place."""
    keys = sorted(k for k in request if k != "nb_steps")
    if mutation == "drop" and keys:
        del request[draw(st.sampled_from([k for k in keys if k != "fallback"]))]
    elif mutation == "add":
        name = draw(st.text(min_size=1, max_size=12) | st.sampled_from(["alpha", "Robot", "steps"]))
        if name not in request and name not in NEVER_ADDED:
            request[name] = draw(json_values)
    elif mutation == "retype" and keys:
        request[draw(st.sampled_from(keys))] = draw(weird_values)
    elif mutation == "edge" and keys:
        request[draw(st.sampled_from(keys))] = draw(st.sampled_from(SPECIAL_NUMBERS))
    elif mutation == "name":
        field = draw(st.sampled_from(["robot", "planner", "world"]))
        request[field] = draw(st.sampled_from(BAD_NAMES))
    elif mutation == "element":
        field = draw(st.sampled_from(["start", "goal"]))
        values = request.get(field)
        if isinstance(values, list) and values:
            values[draw(st.integers(0, len(values) - 1))] = draw(numbers | weird_values)
    elif mutation == "limits" and isinstance(request.get("robot"), str | dict):
        ranges = JOINT_RANGES.get(str(request["robot"]), JOINT_RANGES["two_link"])
        joint = draw(st.integers(0, len(ranges) - 1))
        lower, upper = ranges[joint]
        request["start"] = [lower + 0.1] * len(ranges)
        request["start"][joint] = draw(st.sampled_from([lower - 0.5, upper + 0.5, upper * 10 + 1]))
    elif mutation == "dimension":
        field = draw(st.sampled_from(["start", "goal"]))
        values = request.get(field)
        if isinstance(values, list) and values:
            request[field] = values[:-1] if draw(st.booleans()) else [*values, 0.0]
    elif mutation == "urdf":
        request["robot"] = draw(urdf_robots)
    elif mutation == "steps":
        request["nb_steps"] = draw(st.sampled_from(BAD_NB_STEPS))
    elif mutation == "deadline":
        request["time_limit"] = draw(st.sampled_from(BAD_TIME_LIMITS))
    elif mutation == "crowd":
        request["world"] = {
            "spheres": [SPHERE] * draw(st.integers(MAX_OBSTACLES - 1, MAX_OBSTACLES + 2))
        }


@st.composite
def mutated(draw: st.DrawFn) -> dict[str, Any]:
    """A valid-ish request with zero to three mutations (none for about a third)."""
    request = draw(valid_ish())
    count = draw(st.sampled_from([0, 0, 0, 1, 1, 1, 2, 2, 3]))
    for mutation in draw(st.lists(st.sampled_from(MUTATIONS), min_size=count, max_size=count)):
        _mutate(draw, request, mutation)
    return request


@st.composite
def payloads(draw: st.DrawFn) -> tuple[str, bytes]:
    """A plan request payload and the kind of damage done to it."""
    kind = draw(
        st.sampled_from(
            ["mutated"] * 12
            + ["truncated", "not_utf8", "oversized", "other_json", "random_bytes", "blank"]
        )
    )
    if kind == "other_json":
        return kind, render(draw(st.one_of(json_values, deeply_nested, lone_surrogates)))
    if kind == "random_bytes":
        return kind, draw(st.binary(max_size=64))
    if kind == "blank":
        return kind, draw(st.sampled_from([b"", b" ", b"\n\t ", b"\x00"]))
    body = render(draw(mutated()))
    if kind == "truncated":
        return kind, body[: draw(st.integers(0, max(0, len(body) - 1)))]
    if kind == "not_utf8":
        where = draw(st.integers(0, len(body)))
        bad = draw(
            st.sampled_from([b"\xff", b"\xc3\x28", b"\xed\xa0\x80", b"\x80\x80", b"\xf4\x90"])
        )
        return kind, body[:where] + bad + body[where:]
    if kind == "oversized":
        extra = draw(st.integers(1, MAX_REQUEST_BYTES))
        return kind, body + b" " * (MAX_REQUEST_BYTES - len(body) + extra)
    return kind, body
