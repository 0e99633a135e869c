"""Meshcat views of plans: the robot, its sphere world, the goal, the tool path and the motion.

The robot is drawn from its URDF by Pinocchio's ``MeshcatVisualizer``; the motion is a meshcat
``Animation`` (play, pause and scrub it from the viewer's *Animations* controls), so a page
exported with :func:`export_html` plays by itself from ``file://``.

Typical use::

    with MeshcatServer() as server:
        draw_plan(server.visualizer, robot, world, goal, result)
        print(server.url)
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import meshcat.geometry as mg
import numpy as np
import pinocchio as pin
from meshcat.animation import Animation
from numpy.typing import ArrayLike, NDArray
from pinocchio.visualize import MeshcatVisualizer

from armplan.viewer.meshcat_server import MeshcatServer
from armplan.viewer.motion import FRAME_RATE, TimedMotion
from planners.result import PlanResult
from planners.sampling import arclength_indices
from planners.world import Solid, World
from robots import Robot

FloatArray = NDArray[np.float64]

ROOT = "armplan"
"""Scene node under which everything of a plan is drawn."""
BACKGROUND = (0.96, 0.96, 0.96)
"""Background color (top and bottom of the gradient), RGB in [0, 1]."""
OBSTACLE_COLOR = 0x7A7A7A
"""Filled spheres."""
OBSTACLE_OPACITY = 0.55
BOUNDARY_COLOR = 0x9AA5B1
"""Hollow spheres: a see-through shell and a ring in the plane z = 0."""
BOUNDARY_OPACITY = 0.12
GOAL_COLOR = 0x1F9E3A
GOAL_RADIUS = 0.3
"""Radius of the goal marker in the 10 m sphere world [m]; scaled with the scene."""
PATH_COLOR = 0xD6246E
CAMERA_POSITION = (0.0, -7.0, 17.0)
"""Camera position for the 10 m sphere world [m]; the camera looks at the origin."""
SPHERE_WORLD_EXTENT = 10.0
"""Extent of the scene that ``CAMERA_POSITION`` and ``GOAL_RADIUS`` are made for [m]."""
SPATIAL_CAMERA = (1.0, -1.0, 1.6)
"""Direction from the framed centre to the camera for 3-D arms: an oblique view from 48.5°
above the floor, so that the floor grid is seen from above, not edge-on."""
CAMERA_DISTANCE_PER_RADIUS = float(np.linalg.norm(CAMERA_POSITION)) / SPHERE_WORLD_EXTENT
"""Camera distance per radius of the framed region (1.84): the planar view's ratio of its
camera distance to the sphere world's extent, which fits the region in meshcat's 75° field."""
FRAME_KEY_POSES = 12
"""Configurations of the path whose link positions the spatial framing includes."""
FRAME_REACH = 2.0
"""The spatial framing includes the obstacles that come within this many radii of the
robot's own region (its links along the path, the tool path and the goal)."""
CYLINDER_TO_Z = np.array([[1.0, 0, 0, 0], [0, 0, -1.0, 0], [0, 1.0, 0, 0], [0, 0, 0, 1.0]])
"""Rotation taking meshcat's cylinder axis (y) to the solids' axis (z)."""
RING_POINTS = 181
"""Points of each hollow sphere's ring."""
PLANE_EXTENT = 5.0
"""Side of the square that shows a plane, centred on the foot of the world origin on it [m]."""
PLANE_THICKNESS = 0.002
"""Thickness of that square [m] (a plane is thin)."""
PLANE_OPACITY = 0.25
"""Opacity of that square: fainter than the other obstacles, so that the robot shows through."""


@dataclass(frozen=True)
class PlanArrays:
    """The arrays of a plan that a view needs.

    Attributes:
        path: Configurations, shape (N, nq).
        tool_path: Tool positions, shape (N, 3) [m].
    """

    path: FloatArray
    tool_path: FloatArray

    @classmethod
    def create(
        cls, robot: Robot, plan: PlanResult | ArrayLike, tool_path: ArrayLike | None = None
    ) -> PlanArrays:
        """Validated plan arrays, the tool path computed from the robot when not given.

        Args:
            robot: The robot that follows the plan.
            plan: A plan result, or its configurations as an (N, nq) array.
            tool_path: Tool positions, (N, task_dim) or (N, 3) [m]; ``plan``'s or computed.

        Raises:
            ValueError: Empty path, wrong shapes, or non-finite values.
        """
        if isinstance(plan, PlanResult):
            path = np.asarray(plan.path, dtype=float)
            tool_path = plan.tool_path if tool_path is None else tool_path
        else:
            path = np.asarray(plan, dtype=float)
        path = np.atleast_2d(path)
        if path.shape[0] == 0 or path.shape[1] != robot.nq:
            raise ValueError(f"path must have shape (N >= 1, {robot.nq}), got {path.shape}")
        if not np.all(np.isfinite(path)):
            raise ValueError("path has non-finite configurations")
        if tool_path is None:
            tools = np.array([robot.tool_position(q) for q in path])
        else:
            raw = np.atleast_2d(np.asarray(tool_path, dtype=float))
            if raw.shape[0] != path.shape[0] or raw.shape[1] not in (2, 3):
                raise ValueError(
                    f"tool_path must have shape ({path.shape[0]}, 2 or 3), got {raw.shape}"
                )
            tools = np.zeros((raw.shape[0], 3))
            tools[:, : raw.shape[1]] = raw
        if not np.all(np.isfinite(tools)):
            raise ValueError("tool_path has non-finite positions")
        return cls(path, tools)


def finite_prefix(path: ArrayLike, tool_path: ArrayLike) -> tuple[FloatArray, FloatArray]:
    """The leading points of a plan whose configuration and tool position are all finite.

    A diverged plan ends with non-finite points (``null`` in a service reply); its view shows
    the motion up to them.

    Args:
        path: Configurations, shape (N, nq).
        tool_path: Tool positions, shape (N, 2 or 3) [m].

    Returns:
        The first K rows of both, K the number of leading finite points.

    Raises:
        ValueError: The shapes disagree, or the first point is not finite.
    """
    configs = np.atleast_2d(np.asarray(path, dtype=float))
    tools = np.atleast_2d(np.asarray(tool_path, dtype=float))
    if configs.shape[0] != tools.shape[0]:
        raise ValueError(
            f"path and tool_path must have as many points, got {configs.shape[0]} and "
            f"{tools.shape[0]}"
        )
    finite = np.all(np.isfinite(configs), axis=1) & np.all(np.isfinite(tools), axis=1)
    count = int(np.argmin(finite)) if not finite.all() else finite.size
    if count == 0:
        raise ValueError("the plan has no finite point to show")
    return configs[:count], tools[:count]


def camera_property(position: ArrayLike) -> list[float]:
    """A world-frame camera position [m] as meshcat's rotated camera node wants it."""
    x, y, z = np.asarray(position, dtype=float).reshape(3)
    return [float(x), float(z), float(-y)]


def _point3(values: ArrayLike) -> FloatArray:
    arr = np.asarray(values, dtype=float).reshape(-1)
    if arr.size not in (2, 3) or not np.all(np.isfinite(arr)):
        raise ValueError(f"expected 2 or 3 finite coordinates, got {arr.tolist()}")
    out = np.zeros(3)
    out[: arr.size] = arr
    return out


def _translation(p: FloatArray) -> FloatArray:
    tf = np.eye(4)
    tf[:3, 3] = p
    return tf


def solid_ball(solid: Solid) -> tuple[FloatArray, float] | None:
    """A ball holding a solid, its center in the world [m] and radius [m]; ``None`` for a plane.

    A box's, capsule's, cylinder's and cone's is centred on its position (a cylinder's as
    large as the capsule of its radius and length); a mesh's on the middle of its vertices'
    bounding box, through the farthest vertex.
    """
    if solid.kind == "plane":
        return None
    if solid.kind == "box":
        return np.asarray(solid.position, dtype=float), 0.5 * float(np.linalg.norm(solid.size))
    if solid.kind == "mesh" and solid.vertices is not None:
        points = np.asarray(solid.vertices) @ np.asarray(solid.rotation).T + solid.position
        center = (points.min(axis=0) + points.max(axis=0)) / 2.0
        return center, float(np.max(np.linalg.norm(points - center, axis=1)))
    radius, length = solid.size
    cap = 0.0 if solid.kind == "cone" else radius
    return np.asarray(solid.position, dtype=float), float(np.hypot(radius, length / 2.0 + cap))


@dataclass(frozen=True)
class CameraFrame:
    """Where the camera of a view looks from and at, in the world frame [m].

    Meshcat's camera always orbits the scene origin, so a view whose ``target`` is not the
    origin shifts the drawn scene (and the floor grid) by ``-target``: the target is then at
    the origin of the page, the camera at ``position - target``.

    Attributes:
        target: The point looked at, shape (3,).
        position: The camera, shape (3,).
        radius: Radius of the framed region around ``target``.
    """

    target: FloatArray
    position: FloatArray
    radius: float

    @classmethod
    def around(cls, centers: ArrayLike, radii: ArrayLike) -> CameraFrame:
        """The oblique view (:data:`SPATIAL_CAMERA`) that frames balls of ``radii`` [m].

        The target is the centre of the balls' bounding box; the camera stands
        :data:`CAMERA_DISTANCE_PER_RADIUS` times the radius of the region away from it.

        Args:
            centers: Ball centres, shape (N, 3) [m].
            radii: Their radii, shape (N,) [m] (0 for points).
        """
        points = np.atleast_2d(np.asarray(centers, dtype=float))
        size = np.asarray(radii, dtype=float).reshape(-1, 1)
        low, high = (points - size).min(axis=0), (points + size).max(axis=0)
        target = (low + high) / 2.0
        radius = max(float(np.max(np.linalg.norm(points - target, axis=1) + size[:, 0])), 0.05)
        direction = np.asarray(SPATIAL_CAMERA, dtype=float)
        direction /= np.linalg.norm(direction)
        return cls(target, target + CAMERA_DISTANCE_PER_RADIUS * radius * direction, radius)


class PlanScene:
    """A robot and its surroundings in a meshcat scene, under ``/meshcat/<root>``.

    Args:
        visualizer: A ``meshcat.Visualizer`` (e.g. ``MeshcatServer.visualizer``).
        robot: The robot; its URDF's visual geometry is loaded into the scene.
        root: Scene node of this view; redrawing with the same root replaces it.
    """

    def __init__(self, visualizer: Any, robot: Robot, root: str = ROOT) -> None:
        self.visualizer = visualizer
        self.robot = robot
        self.root = root
        self.node = visualizer[root]
        self.node.delete()
        # Only the visual geometry is drawn: the collision meshes would double the page size.
        self.pin_viz = MeshcatVisualizer(robot.model, None, robot.visual_model)
        self.pin_viz.initViewer(viewer=visualizer)
        self.pin_viz.loadViewerModel(rootNodeName=f"{root}/robot")

    def set_view(
        self, camera: ArrayLike = CAMERA_POSITION, target: ArrayLike = (0.0, 0.0, 0.0)
    ) -> None:
        """Light background, no axes triad, camera at ``camera`` [m] looking at ``target`` [m].

        A ``target`` off the origin shifts the scene and the grid by ``-target`` (see
        :class:`CameraFrame`).
        """
        vis = self.visualizer
        aim = np.asarray(target, dtype=float).reshape(3)
        vis["/Background"].set_property("top_color", list(BACKGROUND))
        vis["/Background"].set_property("bottom_color", list(BACKGROUND))
        vis["/Axes"].set_property("visible", False)
        vis.set_transform(_translation(-aim))
        vis["/Grid"].set_transform(_translation(-aim))
        vis["/Cameras/default/rotated/<object>"].set_property(
            "position", camera_property(np.asarray(camera, dtype=float) - aim)
        )

    def frame(self, world: World, arrays: PlanArrays, goal: ArrayLike) -> CameraFrame:
        """The spatial view of the robot along its path, the obstacles and the goal.

        Takes the robot's base, its visual links' origins at :data:`FRAME_KEY_POSES`
        configurations of the path, the tool path, the goal, and the obstacles within
        :data:`FRAME_REACH` radii of that region (of an obstacle larger than the region, the
        point of its surface nearest to it); hollow spheres (enclosures, seen through) and
        farther obstacles are left out.
        """
        robot: list[FloatArray] = [np.zeros(3), _point3(goal), *arrays.tool_path]
        for k in arclength_indices(arrays.path, FRAME_KEY_POSES):
            robot += [tf[:3, 3] for tf in self.link_transforms(arrays.path[k]).values()]
        own = CameraFrame.around(np.array(robot), np.zeros(len(robot)))
        centers, radii = list(robot), [0.0] * len(robot)
        balls = [(s.center, abs(s.radius)) for s in world.spheres if not s.hollow]
        for solid in world.solids:
            ball = solid_ball(solid)
            if ball is not None:
                balls.append(ball)
                continue
            normal = solid.rotation[:, 2]  # a plane: its point nearest to the robot's region
            foot = own.target - float(normal @ (own.target - solid.position)) * normal
            if float(np.linalg.norm(foot - own.target)) <= FRAME_REACH * own.radius:
                centers.append(foot)
                radii.append(0.0)
        for center, radius in balls:
            point = np.asarray(center, dtype=float)
            away = point - own.target
            gap = float(np.linalg.norm(away)) - radius
            if gap > FRAME_REACH * own.radius:
                continue
            if radius <= own.radius or gap <= 0.0:
                centers.append(point)
                radii.append(radius)
            else:  # an obstacle larger than the robot's region: its face toward the robot
                centers.append(own.target + away * (gap / np.linalg.norm(away)))
                radii.append(0.0)
        return CameraFrame.around(np.array(centers), np.array(radii))

    def draw_world(self, world: World) -> None:
        """Filled spheres as translucent balls, hollow ones as a faint shell and a ring.

        Solids are drawn in their frame: boxes, cylinders, capsules (a cylinder and two
        balls), cones (a cylinder of top radius 0, its apex at +z), meshes as their triangles,
        and planes as a thin square of :data:`PLANE_EXTENT` on their frame's z = 0 plane.
        """
        for i, sphere in enumerate(world.spheres):
            node = self.node["world"][f"sphere_{i}"]
            radius = abs(sphere.radius)
            if sphere.hollow:
                shell = mg.MeshLambertMaterial(
                    color=BOUNDARY_COLOR, opacity=BOUNDARY_OPACITY, depthWrite=False
                )
                node["shell"].set_object(mg.Sphere(radius), shell)
                angle = np.linspace(0.0, 2.0 * np.pi, RING_POINTS)
                ring = np.vstack([radius * np.cos(angle), radius * np.sin(angle), 0 * angle])
                node["ring"].set_object(
                    mg.Line(
                        mg.PointsGeometry(ring.astype(np.float32)),
                        mg.LineBasicMaterial(color=BOUNDARY_COLOR, linewidth=2),
                    )
                )
            else:
                node.set_object(
                    mg.Sphere(radius),
                    mg.MeshLambertMaterial(color=OBSTACLE_COLOR, opacity=OBSTACLE_OPACITY),
                )
            node.set_transform(_translation(sphere.center))
        material = mg.MeshLambertMaterial(color=OBSTACLE_COLOR, opacity=OBSTACLE_OPACITY)
        for i, solid in enumerate(world.solids):
            node = self.node["world"][f"solid_{i}"]
            pose = np.eye(4)
            pose[:3, :3] = solid.rotation
            pose[:3, 3] = solid.position
            node.set_transform(pose)
            if solid.kind == "box":
                node["shape"].set_object(mg.Box(list(solid.size)), material)
                continue
            if solid.kind == "mesh" and solid.vertices is not None:
                surface = mg.TriangularMeshGeometry(solid.vertices, solid.triangles)
                node["shape"].set_object(surface, material)
                continue
            if solid.kind == "plane":
                square = mg.Box([PLANE_EXTENT, PLANE_EXTENT, PLANE_THICKNESS])
                sheet = mg.MeshLambertMaterial(color=OBSTACLE_COLOR, opacity=PLANE_OPACITY)
                node["shape"].set_object(square, sheet)
                continue
            radius, length = solid.size
            if solid.kind == "cone":
                shaft = mg.Cylinder(length, radiusTop=0.0, radiusBottom=radius)
            else:
                shaft = mg.Cylinder(length, radius)
            node["shaft"].set_object(shaft, material)
            node["shaft"].set_transform(CYLINDER_TO_Z)
            if solid.kind == "capsule":
                for end, z in (("cap_top", length / 2), ("cap_bottom", -length / 2)):
                    node[end].set_object(mg.Sphere(radius), material)
                    node[end].set_transform(_translation(np.array([0.0, 0.0, z])))

    def draw_goal(self, goal: ArrayLike, radius: float = GOAL_RADIUS) -> None:
        """A small green ball of ``radius`` [m] at the goal, 2 or 3 coordinates [m]."""
        node = self.node["goal"]
        node.set_object(mg.Sphere(radius), mg.MeshLambertMaterial(color=GOAL_COLOR))
        node.set_transform(_translation(_point3(goal)))

    def draw_tool_path(self, tool_path: ArrayLike) -> None:
        """The tool's path as a polyline, (N, 2) or (N, 3) [m]."""
        raw = np.atleast_2d(np.asarray(tool_path, dtype=float))
        points = np.zeros((raw.shape[0], 3))
        points[:, : raw.shape[1]] = raw
        self.node["tool_path"].set_object(
            mg.Line(
                mg.PointsGeometry(points.T.astype(np.float32)),
                mg.LineBasicMaterial(color=PATH_COLOR, linewidth=3),
            )
        )

    def display(self, q: ArrayLike) -> None:
        """Place the robot at configuration ``q``."""
        self.pin_viz.display(self.robot.check_configuration(q, "q"))

    def link_transforms(self, q: FloatArray) -> dict[str, FloatArray]:
        """World transforms (4×4) of the robot's visual nodes at ``q``, by scene path."""
        viz = self.pin_viz
        pin.forwardKinematics(viz.model, viz.data, q)
        pin.updateGeometryPlacements(viz.model, viz.data, viz.visual_model, viz.visual_data)
        return {
            viz.getViewerNodeName(obj, pin.GeometryType.VISUAL): np.asarray(
                viz.visual_data.oMg[i].homogeneous
            )
            for i, obj in enumerate(viz.visual_model.geometryObjects)
        }

    def animate(
        self,
        path: ArrayLike,
        duration: float = 6.0,
        max_frames: int = 240,
        play: bool = True,
        repetitions: int = 1,
    ) -> int:
        """Animate the robot along ``path`` with a meshcat animation.

        Args:
            path: Configurations, shape (N, nq).
            duration: Length of the animation [s].
            max_frames: At most this many key frames, evenly spread along the path's arc
                length in configuration space, so that the robot moves at a steady pace.
            play: Start playing as soon as a page loads the scene.
            repetitions: How many times to play it.

        Returns:
            The number of key frames.
        """
        if not duration > 0.0:
            raise ValueError(f"duration must be > 0 [s], got {duration}")
        configs = np.atleast_2d(np.asarray(path, dtype=float))
        indices = arclength_indices(configs, max_frames)
        fps = max(len(indices) - 1, 1) / duration
        anim = Animation(default_framerate=fps)
        for frame, k in enumerate(indices):
            with anim.at_frame(self.visualizer, frame) as at:
                for name, tf in self.link_transforms(configs[k]).items():
                    at[name].set_transform(tf)
        self.display(configs[0])
        self.visualizer.set_animation(anim, play=play, repetitions=repetitions)
        return len(indices)

    def animate_timed(
        self,
        motion: TimedMotion,
        rate: float = FRAME_RATE,
        play: bool = True,
        repetitions: int = 1,
    ) -> int:
        """Animate the robot along a timed motion, at its own pace (one frame per ``1/rate``).

        Returns:
            The number of frames.
        """
        frames = motion.frames(rate)
        anim = Animation(default_framerate=rate)
        for frame, q in enumerate(frames):
            with anim.at_frame(self.visualizer, frame) as at:
                for name, tf in self.link_transforms(q).items():
                    at[name].set_transform(tf)
        self.display(frames[0])
        self.visualizer.set_animation(anim, play=play, repetitions=repetitions)
        return len(frames)


def scene_extent(world: World, tool_path: ArrayLike) -> float:
    """How far the scene reaches from the origin [m]: obstacles, and the tool's path.

    The hollow sphere of the sphere world gives 10 m; a Panda scene about a metre.
    """
    reach = [float(np.max(np.linalg.norm(np.atleast_2d(tool_path), axis=1)))]
    reach += [float(np.linalg.norm(s.center)) + abs(s.radius) for s in world.spheres]
    for solid in world.solids:
        if solid.size:  # a box, capsule, cylinder or cone
            reach.append(float(np.linalg.norm(solid.position)) + max(solid.size))
            continue
        ball = solid_ball(solid)
        if ball is None:  # a plane: how far it passes from the origin
            reach.append(float(np.linalg.norm(solid.position)))
        else:
            reach.append(float(np.linalg.norm(ball[0])) + ball[1])
    return max(max(reach), 0.1)


def draw_plan(
    visualizer: Any,
    robot: Robot,
    world: World,
    goal: ArrayLike,
    plan: PlanResult | ArrayLike,
    tool_path: ArrayLike | None = None,
    *,
    root: str = ROOT,
    animate: bool = True,
    duration: float = 6.0,
    repetitions: int = 1,
    timed: TimedMotion | None = None,
    play: bool = True,
) -> PlanScene:
    """Draw a plan into a meshcat visualizer: world, goal, tool path, robot and its motion.

    Args:
        visualizer: A ``meshcat.Visualizer`` (e.g. ``MeshcatServer.visualizer``).
        robot: The robot that follows the plan.
        world: Its obstacles.
        goal: Tool goal, 2 or 3 coordinates [m].
        plan: A plan result, or its configurations as an (N, nq) array.
        tool_path: Tool positions (N, 2 or 3) [m]; taken from ``plan`` or computed if omitted.
        root: Scene node of the view (one per plan if several are shown side by side).
        animate: Animate the motion; otherwise show the robot at the path's last point.
        duration: Length of the animation [s] (of an untimed plan).
        repetitions: How many times the animation plays.
        timed: The plan's trajectory: the motion plays at its own time, not ``duration``.
        play: Start the animation as soon as a page loads the scene; otherwise the page opens
            at its first frame (the start), paused, to play from the *Animations* controls.

    Returns:
        The scene, to redraw or animate again.
    """
    arrays = PlanArrays.create(robot, plan, tool_path)
    scene = PlanScene(visualizer, robot, root)
    extent = scene_extent(world, arrays.tool_path)
    scale = extent / SPHERE_WORLD_EXTENT
    if robot.spatial:
        framed = scene.frame(world, arrays, goal)
        scene.set_view(framed.position, framed.target)
        scale = framed.radius / SPHERE_WORLD_EXTENT
    else:
        scene.set_view(scale * np.asarray(CAMERA_POSITION))
    scene.draw_world(world)
    scene.draw_goal(goal, GOAL_RADIUS * scale)
    scene.draw_tool_path(arrays.tool_path)
    if animate and timed is not None:
        scene.animate_timed(timed, play=play, repetitions=repetitions)
    elif animate:
        scene.animate(arrays.path, duration=duration, play=play, repetitions=repetitions)
    else:
        scene.display(arrays.path[-1])
    return scene


def clear_scene(visualizer: Any) -> None:
    """Forget everything drawn in the visualizer's server (its whole scene tree).

    A page exported next holds what is drawn after this call and nothing before it: meshcat's
    server keeps every property ever set (the camera, the background) and every node not
    deleted, so a server that draws one plan after another, each for a page of its own, is
    cleared before each. A browser showing the server's own address loses the whole scene.
    """
    visualizer["/"].delete()


def plan_html(
    robot: Robot,
    world: World,
    goal: ArrayLike,
    plan: PlanResult | ArrayLike,
    tool_path: ArrayLike | None = None,
    *,
    duration: float = 6.0,
    repetitions: int = 1,
    server: MeshcatServer | None = None,
    timed: TimedMotion | None = None,
    play: bool = True,
) -> str:
    """A standalone HTML page of the animated plan (about 1 MB for the two-link arm).

    Args:
        robot: The robot that follows the plan.
        world: Its obstacles.
        goal: Tool goal, 2 or 3 coordinates [m].
        plan: A plan result, or its configurations as an (N, nq) array.
        tool_path: Tool positions (N, 2 or 3) [m]; taken from ``plan`` or computed if omitted.
        duration: Length of the animation [s].
        repetitions: How many times the animation plays.
        server: A running server to draw into (its whole scene goes into the page); a private
            one is started and stopped if omitted.
        timed: The plan's trajectory: the motion plays at its own time, not ``duration``.
        play: Play as soon as the page loads; otherwise open at the start, paused.
    """
    if server is None:
        with MeshcatServer() as own:
            return plan_html(
                robot,
                world,
                goal,
                plan,
                tool_path,
                duration=duration,
                repetitions=repetitions,
                server=own,
                timed=timed,
                play=play,
            )
    vis = server.visualizer
    draw_plan(
        vis,
        robot,
        world,
        goal,
        plan,
        tool_path,
        duration=duration,
        repetitions=repetitions,
        timed=timed,
        play=play,
    )
    return str(vis.static_html())


def export_html(
    file: Path | str,
    robot: Robot,
    world: World,
    goal: ArrayLike,
    plan: PlanResult | ArrayLike,
    tool_path: ArrayLike | None = None,
    *,
    duration: float = 6.0,
    repetitions: int = 1,
    server: MeshcatServer | None = None,
    timed: TimedMotion | None = None,
    play: bool = True,
) -> Path:
    """Write :func:`plan_html`'s page to ``file``; it plays from ``file://``.

    Args:
        file: Destination; its folder must exist.
        robot: The robot that follows the plan.
        world: Its obstacles.
        goal: Tool goal, 2 or 3 coordinates [m].
        plan: A plan result, or its configurations as an (N, nq) array.
        tool_path: Tool positions (N, 2 or 3) [m]; taken from ``plan`` or computed if omitted.
        duration: Length of the animation [s].
        repetitions: How many times the animation plays.
        server: A running server to draw into; a private one is started and stopped if omitted.
        timed: The plan's trajectory: the motion plays at its own time, not ``duration``.
        play: Play as soon as the page loads; otherwise open at the start, paused.

    Returns:
        The path written.
    """
    html = plan_html(
        robot,
        world,
        goal,
        plan,
        tool_path,
        duration=duration,
        repetitions=repetitions,
        server=server,
        timed=timed,
        play=play,
    )
    out = Path(file)
    out.write_text(html, encoding="utf-8")
    return out
