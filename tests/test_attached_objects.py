"""Objects held by the robot and collision pairs that are never checked.

The Panda holds a bar below its hand (its fingers may touch it) and swings its base joint past a
post that the fingers clear but the bar does not. Paths, inverse kinematics and the safety filter
are judged by an independent check: the Panda's own URDF loaded here with Pinocchio, the bar
placed at the hand, coal's signed distances between convex shapes on densely interpolated paths.
The service's executor runs without a network; errors go through
:func:`service.errors.error_detail`, as on the wire.
"""

from __future__ import annotations

import itertools
import json
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass
from functools import cache
from typing import Any, Final

import coal
import numpy as np
import pinocchio as pin
import pytest
from numpy.typing import NDArray

import planners
import robots
from armplan.rrt.collision import CollisionChecker
from planners.protection import BodyProtection
from robots import erd
from service.errors import error_detail
from service.filtering import FilterEngine
from service.planning import VARIANT_CACHE_SIZE, PlanExecutor, goal_warnings, parse_request
from service.protocol import ErrorCode, ErrorDetail, PlanResponse
from service.worlds import WorldStore

FloatArray = NDArray[np.float64]

READY: Final = [0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785]
"""The Panda's ready configuration: the hand points down, its fingertips at z = 0.49 m."""
START: Final = [-0.9, *READY[1:]]
GOAL: Final = [0.9, *READY[1:]]
"""The ready configuration turned about the base: the hand sweeps an arc at constant height."""
POST_SIZE, POST_CENTER = (0.12, 0.12, 0.2), (0.307, 0.0, 0.3)
"""A post under the middle of the arc, its top at z = 0.4 m: 8 cm below the fingertips [m]."""
POST_WORLD: Final = {
    "spheres": [],
    "obstacles": [
        {"type": "box", "size": list(POST_SIZE), "position": list(POST_CENTER), "influence": 0.05}
    ],
}
POST: Final = "box 0"
"""The post's label: the name allowed pairs give it."""
BAR_SIZE: Final = (0.04, 0.04, 0.2)
BAR_OFFSET: Final = 0.2034
"""The bar hangs from the fingertips (the hand's tool point, 0.1034 m along its z axis) 0.2 m
down its z axis [m]: its lower end passes 11 cm into the post on the arc."""
FINGERS: Final = ["panda_leftfinger", "panda_rightfinger"]
BAR: Final = {
    "id": "bar",
    "link_name": "panda_hand",
    "touch_links": FINGERS,
    "shapes": [{"type": "box", "size": list(BAR_SIZE), "position": [0.0, 0.0, BAR_OFFSET]}],
}
SPARED: Final = ("panda_hand", *FINGERS)
"""The links whose bodies the bar is never checked against."""
DENSE_STEP: Final = 0.005
"""Largest joint motion between two checked configurations of a path [rad]."""
MARGIN: Final = 0.01
"""The Panda's default margin [m]."""
TOLERANCE: Final = 1e-6
"""How far below the margin an independent distance may read (GJK's tolerance) [m]."""


@dataclass(frozen=True)
class Part:
    """A convex shape fixed to a joint of the independent model.

    Attributes:
        name: Its name.
        link: The link it belongs to.
        joint: Its joint.
        placement: Its pose in the joint's frame.
        shape: Its coal shape (a mesh as its convex hull).
    """

    name: str
    link: str
    joint: int
    placement: pin.SE3
    shape: coal.CollisionGeometry


class Independent:
    """The Panda of its meshes URDF (fingers at 0) holding the bar, and a world's obstacles.

    Pinocchio kinematics and coal distances built here from the files, not from the project's
    robots.

    Args:
        obstacles: ``(shape, pose)`` of every obstacle of the world.
    """

    def __init__(self, obstacles: Sequence[tuple[coal.CollisionGeometry, pin.SE3]]) -> None:
        urdf = erd.urdf_path("panda_description", "panda.urdf")
        full, collision, visual = pin.buildModelsFromUrdf(
            str(urdf), package_dirs=[str(erd.share_dir())]
        )
        locked = [full.getJointId(j) for j in ("panda_finger_joint1", "panda_finger_joint2")]
        self.model, (geometry, _) = pin.buildReducedModel(
            full, [collision, visual], locked, pin.neutral(full)
        )
        self.data = self.model.createData()
        frames = self.model.frames
        self.arm = [
            Part(
                str(g.name),
                str(frames[g.parentFrame].name),
                int(g.parentJoint),
                g.placement,
                _convex(g.geometry),
            )
            for g in geometry.geometryObjects
        ]
        hand = frames[self.model.getFrameId("panda_hand")]
        offset = pin.SE3(np.eye(3), np.array([0.0, 0.0, BAR_OFFSET]))
        self.bar = Part(
            "bar", "panda_hand", int(hand.parentJoint), hand.placement * offset, coal.Box(*BAR_SIZE)
        )
        self.obstacles = [(s, coal.Transform3s(p.rotation, p.translation)) for s, p in obstacles]
        self.request = coal.DistanceRequest()
        self.request.enable_signed_distance = True
        self.request.gjk_tolerance = 1e-9
        self.request.epa_tolerance = 1e-9

    def _distance(
        self,
        a: coal.CollisionGeometry,
        ta: coal.Transform3s,
        b: coal.CollisionGeometry,
        tb: coal.Transform3s,
    ) -> float:
        result = coal.DistanceResult()
        return float(coal.distance(a, ta, b, tb, self.request, result))

    def _placed(self, part: Part) -> coal.Transform3s:
        pose = self.data.oMi[part.joint] * part.placement
        return coal.Transform3s(pose.rotation, pose.translation)

    def distances(self, q: FloatArray) -> dict[str, float]:
        """The smallest signed distances at ``q`` [m].

        Returns:
            ``bar/world``: the bar to every obstacle; ``bar/arm``: the bar to every body of
            another link than the hand and fingers; ``arm/world``: every body to every
            obstacle.
        """
        pin.forwardKinematics(self.model, self.data, np.asarray(q, dtype=float))
        bar = self._placed(self.bar)
        arm = [(p, self._placed(p)) for p in self.arm]
        return {
            "bar/world": min(self._distance(self.bar.shape, bar, s, t) for s, t in self.obstacles),
            "bar/arm": min(
                self._distance(self.bar.shape, bar, p.shape, tp)
                for p, tp in arm
                if p.link not in SPARED
            ),
            "arm/world": min(
                self._distance(p.shape, tp, s, t) for p, tp in arm for s, t in self.obstacles
            ),
        }

    def along(self, path: Sequence[Sequence[float | None]]) -> dict[str, float]:
        """The smallest of each of :meth:`distances` over ``path``, densely interpolated."""
        out: dict[str, float] = {}
        for q in dense(np.asarray(path, dtype=float)):
            for key, value in self.distances(q).items():
                out[key] = min(out.get(key, np.inf), value)
        return out


def _convex(geometry: coal.CollisionGeometry) -> coal.CollisionGeometry:
    """A mesh's convex hull (coal's signed distances need convex shapes), else the shape."""
    if not isinstance(geometry, coal.BVHModelBase):
        return geometry
    geometry.buildConvexHull(True, "Qt")
    hull: coal.CollisionGeometry = geometry.convex
    return hull


def dense(path: FloatArray) -> Iterator[FloatArray]:
    """The points of ``path`` and, between them, points at most :data:`DENSE_STEP` apart."""
    yield path[0]
    for a, b in itertools.pairwise(path):
        n = max(1, int(np.ceil(np.abs(b - a).max() / DENSE_STEP)))
        for k in range(1, n + 1):
            yield a + (b - a) * (k / n)


@cache
def post_check() -> Independent:
    """The independent check of the post's world."""
    return Independent([(coal.Box(*POST_SIZE), pin.SE3(np.eye(3), np.array(POST_CENTER)))])


@pytest.fixture(scope="module")
def executor() -> PlanExecutor:
    return PlanExecutor("test-attached-objects")


def payload(**fields: Any) -> bytes:
    return json.dumps(fields).encode()


def swing(**extra: Any) -> dict[str, Any]:
    """The request of the swing past the post, from START to GOAL."""
    return {
        "robot": "panda",
        "start": START,
        "goal": {"configuration": GOAL},
        "world": POST_WORLD,
        "seed": 1,
        **extra,
    }


def refused(call: Callable[[bytes], object], data: bytes) -> ErrorDetail:
    """The error detail of a request that ``call`` refuses."""
    with pytest.raises(Exception) as caught:
        call(data)
    return error_detail(caught.value)


def test_the_swing_without_the_bar_clears_the_fingers_and_would_drive_the_bar_through() -> None:
    check = post_check()
    for q in (START, GOAL):
        assert check.distances(np.array(q))["bar/world"] > 0.1
    middle = check.distances(np.array(READY))
    assert middle["arm/world"] > 0.05
    assert middle["bar/world"] < -0.05


@pytest.mark.parametrize("planner", ["rrtconnect", "clfcbf"])
def test_a_held_bar_is_kept_clear_of_the_post_and_the_arm(
    executor: PlanExecutor, planner: str
) -> None:
    reply = executor.plan(payload(**swing(planner=planner, attached_objects=[BAR])))
    assert reply.status == "converged", reply.reason
    assert reply.margin == pytest.approx(MARGIN) and reply.self_collision
    assert np.allclose(np.array(reply.path[-1], dtype=float), GOAL, atol=1e-3)
    clear = post_check().along(reply.path)
    assert clear["bar/world"] >= MARGIN - TOLERANCE, clear
    assert clear["bar/arm"] >= MARGIN - TOLERANCE, clear
    assert clear["arm/world"] >= MARGIN - TOLERANCE, clear
    assert reply.min_clearance == pytest.approx(min(clear.values()), abs=5e-3)


@pytest.mark.parametrize("planner", ["rrtconnect", "clfcbf"])
def test_without_the_bar_the_same_request_drives_it_through_the_post(
    executor: PlanExecutor, planner: str
) -> None:
    reply = executor.plan(payload(**swing(planner=planner)))
    assert reply.status == "converged", reply.reason
    clear = post_check().along(reply.path)
    assert clear["arm/world"] >= MARGIN - TOLERANCE
    assert clear["bar/world"] < -0.05


def test_the_bar_is_a_body_of_the_hand_checked_against_the_other_links(
    executor: PlanExecutor,
) -> None:
    default = executor.robot("panda")
    robot = executor.robot_of(
        parse_request(payload(**swing(planner="clfcbf", attached_objects=[BAR])))
    )
    assert robot is not default and robot.base is default
    bodies = robot.collision_model.geometryObjects
    n = default.collision_model.ngeoms
    assert [g.name for g in bodies] == [
        *(g.name for g in default.collision_model.geometryObjects),
        "bar_0",
    ]
    hand = robot.model.frames[robot.model.getFrameId("panda_hand")]
    bar = bodies[n]
    assert bar.parentJoint == hand.parentJoint and isinstance(bar.geometry, coal.Box)
    expected = hand.placement * pin.SE3(np.eye(3), np.array([0.0, 0.0, BAR_OFFSET]))
    np.testing.assert_allclose(bar.placement.homogeneous, expected.homogeneous, atol=1e-12)
    np.testing.assert_allclose(bar.geometry.halfSide, np.array(BAR_SIZE) / 2)
    link = [str(robot.model.frames[g.parentFrame].name) for g in bodies]
    gained = set(robot.self_pairs) - set(default.self_pairs)
    assert gained == {(b, n) for b in range(n) if link[b] not in SPARED}
    assert set(default.self_pairs) <= set(robot.self_pairs)
    assert default.variant.collisions == "" and robot.variant.collisions
    assert robot.variant == default.variant_for(None, None, robot.collision_rules)
    # Its rows: one per obstacle, and the self pairs; the robot without the bar is untouched.
    world = planners.World.from_dict(POST_WORLD)
    scene = BodyProtection(robot, world, MARGIN, self_collision=True).scene
    assert scene.n_bodies == n + 1 and scene.pair_name(n) == "bar_0 / box 0"
    assert scene.unchecked_rows.size == 0
    assert default.collision_model.ngeoms == n


def test_robots_with_rules_are_kept_by_their_rules(executor: PlanExecutor) -> None:
    default = executor.robot("panda")
    assert executor.robot("panda", None, None, None, None) is default
    assert executor.robot("panda", None, None, [], []) is default
    assert default.with_collisions(robots.CollisionRules()) is default
    first = executor.robot_of(
        parse_request(payload(**swing(planner="clfcbf", attached_objects=[BAR])))
    )
    reordered = json.dumps(swing(planner="clfcbf", attached_objects=[dict(reversed(BAR.items()))]))
    assert executor.robot_of(parse_request(reordered.encode())) is first
    lower = {**BAR, "shapes": [{"type": "box", "size": list(BAR_SIZE), "position": [0, 0, 0.3]}]}
    second = executor.robot(
        "panda",
        attached_objects=parse_request(
            payload(**swing(planner="clfcbf", attached_objects=[lower]))
        ).attached_objects,
    )
    assert second is not first and second.variant != first.variant
    for k in range(VARIANT_CACHE_SIZE):
        executor.robot("panda", allowed_collisions=[["panda_link0", f"sphere {k}"]])
    again = executor.robot_of(
        parse_request(payload(**swing(planner="clfcbf", attached_objects=[BAR])))
    )
    assert again is not first and again.variant == first.variant


FINGER_SPHERE: Final = {
    "spheres": [{"center": [0.307, -0.024, 0.49], "radius": 0.01, "influence": 0.02}]
}
"""A ball against the outer face of the left finger at the ready configuration."""


def test_a_start_whose_finger_touches_an_obstacle_plans_with_the_pair_allowed(
    executor: PlanExecutor,
) -> None:
    check = Independent([(coal.Sphere(0.01), pin.SE3(np.eye(3), np.array([0.307, -0.024, 0.49])))])
    assert check.distances(np.array(READY))["arm/world"] < 0.0
    request = {
        "robot": "panda",
        "planner": "rrtconnect",
        "start": READY,
        "goal": {"configuration": [0.5, *READY[1:]]},
        "world": FINGER_SPHERE,
    }
    detail = refused(executor.plan, payload(**request))
    assert detail.code is ErrorCode.START_IN_COLLISION
    assert "panda_leftfinger_" in detail.message and "/ sphere 0" in detail.message
    for pair in (["panda_leftfinger", "sphere 0"], ["sphere 0", "panda_leftfinger"]):
        reply = executor.plan(payload(**request, allowed_collisions=[pair]))
        assert reply.status == "converged", reply.reason
        assert reply.min_clearance is not None and reply.min_clearance > MARGIN
    # The other finger is still checked: allowed alone, it does not clear the start.
    detail = refused(
        executor.plan, payload(**request, allowed_collisions=[["panda_rightfinger", "sphere 0"]])
    )
    assert detail.code is ErrorCode.START_IN_COLLISION


def test_a_goal_inside_an_obstacle_the_fingers_may_touch_gets_no_warning(
    executor: PlanExecutor,
) -> None:
    request = {
        "robot": "panda",
        "planner": "clfcbf",
        "start": START,
        "goal": [0.307, -0.024, 0.49],
        "world": FINGER_SPHERE,
    }
    warned = goal_warnings(executor.problem(parse_request(payload(**request))))
    assert warned == [
        "goal [0.307, -0.024, 0.49] is inside sphere 0 (d = -0.01 m): no plan can reach it"
    ]
    allowed = parse_request(
        payload(**request, allowed_collisions=[["panda_leftfinger", "sphere 0"]])
    )
    assert goal_warnings(executor.problem(allowed)) == []
    elsewhere = parse_request(payload(**request, allowed_collisions=[["panda_link0", "sphere 0"]]))
    assert goal_warnings(executor.problem(elsewhere)) == warned


FOLD_START: Final = [0.0, -0.6, 0.0, -2.2, 0.0, 1.6, 0.8]
"""The self-fold's start (tests/test_arms_self_fold.py): joint 6 at its lower limit folds the
capsule model's fingers onto link 5."""
LINK5_FINGERS: Final = [["panda_link5", "panda_leftfinger"], ["panda_rightfinger", "panda_link5"]]


def test_an_allowed_self_pair_leaves_the_self_rows(executor: PlanExecutor) -> None:
    default = executor.robot("panda", "capsules")
    fold = [*FOLD_START[:5], float(default.lower_limits[5]), FOLD_START[6]]
    robot = executor.robot("panda", "capsules", allowed_collisions=LINK5_FINGERS)
    link = [
        str(default.model.frames[g.parentFrame].name)
        for g in default.collision_model.geometryObjects
    ]
    left = {
        (a, b)
        for a, b in default.self_pairs
        if {link[a], link[b]}
        in ({"panda_link5", "panda_leftfinger"}, {"panda_link5", "panda_rightfinger"})
    }
    assert left and set(robot.self_pairs) == set(default.self_pairs) - left
    assert robot.collision_model.ngeoms == default.collision_model.ngeoms
    request = {
        "robot": "panda",
        "collision_model": "capsules",
        "planner": "clfcbf",
        "start": FOLD_START,
        "goal": {"configuration": fold},
        "world": {"spheres": []},
        "fallback": "none",
    }
    blocked = executor.plan(payload(**request))
    assert blocked.status != "converged"
    assert any("panda_link5_" in w and "finger" in w for w in blocked.warnings)
    folded = executor.plan(payload(**request, allowed_collisions=LINK5_FINGERS))
    assert folded.status == "converged", folded.reason
    assert folded.warnings == []


def test_allowed_obstacle_rows_read_the_unchecked_distance_everywhere(
    executor: PlanExecutor,
) -> None:
    allowed = [["bar", POST], [POST, "panda_hand"]]
    held = executor.robot(
        "panda",
        attached_objects=parse_request(
            payload(**swing(planner="clfcbf", attached_objects=[BAR]))
        ).attached_objects,
    )
    robot = executor.robot_of(
        parse_request(
            payload(**swing(planner="clfcbf", attached_objects=[BAR], allowed_collisions=allowed))
        )
    )
    world = planners.World.from_dict(POST_WORLD)
    scene = BodyProtection(robot, world, MARGIN, self_collision=True).scene
    reference = BodyProtection(held, world, MARGIN, self_collision=True).scene
    names = [str(g.name) for g in robot.collision_model.geometryObjects]
    bodies = sorted(
        i for i, name in enumerate(names) if name == "bar_0" or name.startswith("panda_hand_")
    )
    np.testing.assert_array_equal(scene.unchecked_rows, bodies)
    assert scene.n_pairs == reference.n_pairs
    q = np.array(READY)  # the bar inside the post
    got, want = scene.at(q), reference.at(q)
    kept = np.setdiff1d(np.arange(scene.n_pairs), bodies)
    np.testing.assert_array_equal(got.distance[bodies], robots.UNCHECKED_DISTANCE)
    np.testing.assert_array_equal(got.gradient[bodies], 0.0)
    np.testing.assert_array_equal(got.distance[kept], want.distance[kept])
    np.testing.assert_array_equal(got.gradient[kept], want.gradient[kept])
    assert want.distance[names.index("bar_0")] < 0.0
    problem = executor.problem(
        parse_request(
            payload(**swing(planner="clfcbf", attached_objects=[BAR], allowed_collisions=allowed))
        )
    )
    checker = CollisionChecker.of(problem)
    np.testing.assert_allclose(checker.distances(q), got.distance, atol=1e-9)
    nearest = checker.nearest(q)
    assert nearest.row is not None and nearest.row not in bodies
    assert nearest.distance == pytest.approx(got.distance.min(), abs=1e-9)
    assert checker.valid(q) == (got.distance.min() > MARGIN + checker.resolution)
    # The swing plans straight through: the bar is allowed in the post, still kept off the arm.
    reply = executor.plan(
        payload(**swing(planner="clfcbf", attached_objects=[BAR], allowed_collisions=allowed))
    )
    assert reply.status == "converged", reply.reason
    clear = post_check().along(reply.path)
    assert clear["bar/world"] < -0.05 and clear["bar/arm"] >= MARGIN - TOLERANCE


def test_named_obstacles_are_allowed_by_their_name() -> None:
    world = planners.World.from_dict(
        {"spheres": [], "obstacles": [{**POST_WORLD["obstacles"][0], "name": "post"}]}
    )
    assert world.label(0) == "post"
    panda = robots.load("panda")
    rules = robots.CollisionRules(allowed_collisions=(("panda_hand", "post"),))
    robot = panda.with_collisions(rules)
    robot.check_obstacle_names(["post"])
    scene = BodyProtection(robot, world, MARGIN).scene
    hand = [
        i
        for i, g in enumerate(robot.collision_model.geometryObjects)
        if g.name.startswith("panda_hand_")
    ]
    np.testing.assert_array_equal(scene.unchecked_rows, hand)
    with pytest.raises(robots.UnknownObjectNameError) as caught:
        robot.check_obstacle_names(["box 0"])
    assert str(caught.value).startswith(
        "allowed_collisions[0][1] = 'post' is not a link of panda, an attached object or an "
        "obstacle of the world; choose one of: panda_link0, "
    )
    assert caught.value.field == "allowed_collisions[0][1]"


def test_inverse_kinematics_keeps_a_held_bar_clear(executor: PlanExecutor) -> None:
    ik = {"robot": "panda", "goal": [0.307, 0.0, 0.45], "world": POST_WORLD, "attempts": 4}
    held = executor.ik(payload(**ik, attached_objects=[BAR]))
    assert held.found, held.reason
    assert held.configuration is not None and held.min_clearance is not None
    distances = post_check().distances(np.array(held.configuration))
    assert min(distances.values()) >= MARGIN - TOLERANCE, distances
    assert held.min_clearance == pytest.approx(min(distances.values()), abs=1e-6)
    bare = executor.ik(payload(**ik))
    assert bare.found and bare.configuration is not None
    assert post_check().distances(np.array(bare.configuration))["bar/world"] < 0.0


def test_the_safety_filter_slows_a_held_bar_before_the_post() -> None:
    engine = FilterEngine("test-attached-filter", WorldStore.create())
    q = [-0.35, *READY[1:]]
    query = {"robot": "panda", "world": POST_WORLD, "q": q, "qdot_ref": [1.0, 0, 0, 0, 0, 0, 0]}
    bare = engine.answer(payload(**query))
    assert bare.status == "ok" and bare.qdot == [1.0, 0, 0, 0, 0, 0, 0]
    held = engine.answer(payload(**query, attached_objects=[BAR]))
    distance = post_check().distances(np.array(q))["bar/world"]
    assert 0.0 < distance - MARGIN < 0.05
    assert held.status == "modified" and held.closest == "bar_0 / box 0"
    assert held.h_min == pytest.approx(distance - MARGIN, abs=1e-6)
    assert 0.0 < held.qdot[0] < 1.0


def test_unknown_names_and_duplicate_ids_name_the_field(executor: PlanExecutor) -> None:
    links = (
        "panda_link0, panda_link1, panda_link2, panda_link3, panda_link4, panda_link5, "
        "panda_link6, panda_link7, panda_link8, panda_hand, panda_leftfinger, "
        "panda_rightfinger, panda_hand_tcp"
    )

    def plan(**extra: Any) -> ErrorDetail:
        return refused(executor.plan, payload(**swing(planner="clfcbf", **extra)))

    detail = plan(attached_objects=[{**BAR, "link_name": "panda_palm"}])
    assert (detail.code, detail.field) == (
        ErrorCode.INVALID_REQUEST,
        "attached_objects[0].link_name",
    )
    assert detail.message == (
        "attached_objects[0].link_name = 'panda_palm' is not a link of panda; choose one of: "
        + links
    )
    assert detail.allowed is not None and "panda_hand" in detail.allowed
    detail = plan(attached_objects=[{**BAR, "touch_links": ["panda_leftfinger", "fingers"]}])
    assert detail.field == "attached_objects[0].touch_links[1]"
    assert detail.message == (
        f"attached_objects[0].touch_links[1] = 'fingers' is not a link of panda; choose one of: "
        f"{links}"
    )
    detail = plan(attached_objects=[BAR], allowed_collisions=[["bar", POST], ["bar", "table"]])
    assert detail.field == "allowed_collisions[1][1]"
    assert detail.message == (
        "allowed_collisions[1][1] = 'table' is not a link of panda, an attached object or an "
        f"obstacle of the world; choose one of: {links}, bar, box 0"
    )
    detail = plan(attached_objects=[BAR, {**BAR, "link_name": "panda_link7"}])
    assert detail.field == "attached_objects[1].id"
    assert detail.message == (
        "attached_objects[1].id = 'bar' is the id of attached_objects[0]; give every attached "
        "object its own id"
    )
    detail = plan(attached_objects=[{**BAR, "id": "panda_hand"}])
    assert detail.message == (
        "attached_objects[0].id = 'panda_hand' is the name of a link of panda; an attached "
        "object's id must differ from every link name"
    )
    detail = plan(
        attached_objects=[{**BAR, "shapes": [{"type": "plane", "coefficients": [0, 0, 1, 0]}]}]
    )
    assert detail.field == "attached_objects[0].shapes[0].type"
    detail = plan(attached_objects=[{**BAR, "shapes": [{"type": "box", "size": [0.1, -1, 0.1]}]}])
    assert (detail.field, detail.message) == (
        "attached_objects[0].shapes[0].size",
        "attached_objects[0].shapes[0].size = -1.0 is not allowed; size must be a finite "
        "number > 0",
    )
    shape = {"type": "box", "size": list(BAR_SIZE), "position": [0.0, 0.0, BAR_OFFSET]}
    many = [{**BAR, "id": f"bar{k}", "shapes": [shape] * 5} for k in range(13)]
    detail = plan(attached_objects=many)
    assert detail.code is ErrorCode.TOO_LARGE and detail.field == "attached_objects"
    # The IK and the filter name the same fields.
    ik = {"robot": "panda", "goal": [0.4, 0.0, 0.5], "world": POST_WORLD}
    detail = refused(executor.ik, payload(**ik, attached_objects=[{**BAR, "link_name": "hand"}]))
    assert detail.field == "attached_objects[0].link_name"
    engine = FilterEngine("test-attached-errors", WorldStore.create())
    query = {"robot": "panda", "world": POST_WORLD, "q": READY, "qdot_ref": [0.0] * 7}
    detail = refused(engine.answer, payload(**query, allowed_collisions=[["panda_hand", "post"]]))
    assert detail.field == "allowed_collisions[0][1]"


def test_a_held_mesh_and_cone_become_convex_bodies(executor: PlanExecutor) -> None:
    cube = [[x, y, z] for x in (-0.02, 0.02) for y in (-0.02, 0.02) for z in (0.1, 0.14)]
    triangles = [[0, 1, 2], [1, 3, 2], [4, 6, 5], [5, 6, 7], [0, 4, 1], [1, 4, 5],
                 [2, 3, 6], [3, 7, 6], [0, 2, 4], [2, 6, 4], [1, 5, 3], [3, 5, 7]]  # fmt: skip
    mesh = {"type": "mesh", "vertices": cube, "triangles": triangles}
    cone = {"type": "cone", "radius": 0.02, "length": 0.05, "position": [0, 0, 0.2]}
    spec = {"id": "kit", "link_name": "panda_hand", "touch_links": FINGERS, "shapes": [mesh, cone]}
    robot = executor.robot(
        "panda",
        attached_objects=parse_request(
            payload(**swing(planner="clfcbf", attached_objects=[spec]))
        ).attached_objects,
    )
    names = [g.name for g in robot.collision_model.geometryObjects]
    assert names[-2:] == ["kit_0", "kit_1"]
    shapes = robot.convex_geometries()[-2:]
    assert isinstance(shapes[0], coal.ConvexBase) and isinstance(shapes[1], coal.Cone)
    np.testing.assert_allclose(
        np.sort(np.asarray(shapes[0].points()), axis=0), np.sort(np.array(cube), axis=0), atol=1e-12
    )
    reply: PlanResponse = executor.plan(
        payload(**swing(planner="rrtconnect", attached_objects=[spec]))
    )
    assert reply.status == "converged", reply.reason
