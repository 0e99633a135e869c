"""Each part of MoveIt's messages as armplan reads it: goals, limits, planners, scene operations.

The conversions are checked against what MoveIt's messages define (goal sets as "any of",
tolerances, a region's centre and size, MoveIt's operations on collision objects, the
allowed-collision matrix) and every refusal by its exact message, field and MoveIt code.
"""

from __future__ import annotations

import copy
import math
from typing import Any

import numpy as np
import pinocchio as pin
import pytest

import robots
from armplan import moveit
from armplan.moveit import MoveItErrorCode as Code

JOINTS = tuple(f"panda_joint{i}" for i in range(1, 8))
FINGERS = ("panda_finger_joint1", "panda_finger_joint2")
LINKS = (*(f"panda_link{i}" for i in range(9)), "panda_hand", "panda_leftfinger",
         "panda_rightfinger", "panda_hand_tcp")  # fmt: skip
FACTS = moveit.RobotFacts(
    joints=JOINTS,
    lockable=FINGERS,
    limits={f: (0.0, 0.04) for f in FINGERS},
    links=LINKS,
    frames=("", "world", "panda_link0"),
)
START = [0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785]


def request(*goal_sets: dict[str, Any], **fields: Any) -> dict[str, Any]:
    """A motion plan request of the Panda's arm from :data:`START`."""
    out: dict[str, Any] = {
        "group_name": "panda_arm",
        "start_state": {
            "joint_state": {"name": [*JOINTS, *FINGERS], "position": [*START, 0.04, 0.04]}
        },
        "goal_constraints": list(goal_sets),
    }
    out.update(fields)
    return out


def joint_set(values: list[float], **tolerances: float) -> dict[str, Any]:
    return {
        "joint_constraints": [
            {"joint_name": j, "position": v, **tolerances}
            for j, v in zip(JOINTS, values, strict=True)
        ]
    }


def box(name: str, size: list[float], position: list[float], **extra: Any) -> dict[str, Any]:
    return {
        "id": name,
        "primitives": [{"type": 1, "dimensions": size}],
        "primitive_poses": [{"position": position, "orientation": [0, 0, 0, 1]}],
        **extra,
    }


def world_of(*objects: dict[str, Any], **fields: Any) -> dict[str, Any]:
    return {"world": {"collision_objects": list(objects)}, **fields}


GOAL = [0.3, -0.5, 0.2, -2.0, 0.1, 1.8, 0.6]


# --- goals -------------------------------------------------------------------------------


def test_several_goal_sets_are_several_ways_to_succeed_in_order() -> None:
    other = [-0.3, -0.4, 0.0, -2.2, 0.0, 1.6, 0.7]
    plan = moveit.request_to_plan(request(joint_set(GOAL), joint_set(other)), FACTS)
    assert [o.fields["goal"]["configuration"] for o in plan.goals] == [GOAL, other]
    assert [o.path for o in plan.goals] == ["goal_constraints[0]", "goal_constraints[1]"]


def test_a_joint_goal_is_reached_within_its_smallest_tolerance() -> None:
    goal = joint_set(GOAL, tolerance_above=0.02, tolerance_below=0.01)
    goal["joint_constraints"][3]["tolerance_below"] = 0.005
    (option,) = moveit.request_to_plan(request(goal), FACTS).goals
    assert option.fields["joint_tolerance"] == 0.005
    (exact,) = moveit.request_to_plan(request(joint_set(GOAL)), FACTS).goals
    assert "joint_tolerance" not in exact.fields  # armplan's default then


def test_a_joint_goal_missing_a_group_joint_is_invalid_goal_constraints() -> None:
    goal = joint_set(GOAL)
    del goal["joint_constraints"][6]
    with pytest.raises(moveit.InvalidGoalError) as caught:
        moveit.request_to_plan(request(goal), FACTS)
    assert str(caught.value) == (
        "goal_constraints[0].joint_constraints has no panda_joint7; a joint goal must constrain "
        "every joint of the group: " + ", ".join(JOINTS)
    )
    assert caught.value.code is Code.INVALID_GOAL_CONSTRAINTS


def position_set(
    link: str, primitive: dict[str, Any], centre: list[float], **extra: Any
) -> dict[str, Any]:
    return {
        "position_constraints": [
            {
                "link_name": link,
                "constraint_region": {
                    "primitives": [primitive],
                    "primitive_poses": [{"position": centre, "orientation": [0, 0, 0, 1]}],
                },
                **extra,
            }
        ]
    }


@pytest.mark.parametrize(
    ("primitive", "radius"),
    [
        ({"type": 2, "dimensions": [0.03]}, 0.03),
        ({"type": 1, "dimensions": [0.1, 0.04, 0.2]}, 0.02),
        ({"type": 3, "dimensions": [0.02, 0.05]}, 0.01),
        ({"type": 3, "dimensions": [0.4, 0.05]}, 0.05),
    ],
)
def test_a_region_is_a_position_goal_at_its_centre_within_its_inscribed_ball(
    primitive: dict[str, Any], radius: float
) -> None:
    (option,) = moveit.request_to_plan(
        request(position_set("panda_hand_tcp", primitive, [0.5, 0.1, 0.4])), FACTS
    ).goals
    assert option.fields["goal"] == {"position": [0.5, 0.1, 0.4]}
    assert option.fields["tool_frame"] == "panda_hand_tcp"
    assert option.fields["goal_tolerance"] == pytest.approx(radius)


def test_a_region_of_two_primitives_is_two_ways_to_succeed() -> None:
    goal = position_set("panda_hand", {"type": 2, "dimensions": [0.02]}, [0.5, 0.0, 0.4])
    region = goal["position_constraints"][0]["constraint_region"]
    region["primitives"].append({"type": 2, "dimensions": [0.04]})
    region["primitive_poses"].append({"position": [0.4, 0.2, 0.5]})
    options = moveit.request_to_plan(request(goal), FACTS).goals
    assert [o.fields["goal"]["position"] for o in options] == [[0.5, 0.0, 0.4], [0.4, 0.2, 0.5]]
    assert [o.fields["goal_tolerance"] for o in options] == pytest.approx([0.02, 0.04])


def orientation(
    link: str, quat: list[float], tolerances: tuple[float, float, float]
) -> dict[str, Any]:
    x, y, z = tolerances
    return {
        "link_name": link,
        "orientation": {"x": quat[0], "y": quat[1], "z": quat[2], "w": quat[3]},
        "absolute_x_axis_tolerance": x,
        "absolute_y_axis_tolerance": y,
        "absolute_z_axis_tolerance": z,
    }


def test_position_and_orientation_make_a_pose_goal_within_the_smallest_axis_tolerance() -> None:
    down = [1.0, 0.0, 0.0, 0.0]
    goal = position_set("panda_hand_tcp", {"type": 2, "dimensions": [0.01]}, [0.5, 0.0, 0.3])
    goal["orientation_constraints"] = [orientation("panda_hand_tcp", down, (0.1, 0.05, 0.2))]
    (option,) = moveit.request_to_plan(request(goal), FACTS).goals
    assert option.fields["goal"] == {"position": [0.5, 0.0, 0.3], "orientation": down}
    assert option.fields["orientation_tolerance"] == 0.05
    assert option.fields["goal_tolerance"] == pytest.approx(0.01)


def test_an_orientation_alone_is_an_orientation_goal_and_all_axes_free_is_none() -> None:
    half_turn_z = [0.0, 0.0, 1.0, 0.0]
    goal = {"orientation_constraints": [orientation("panda_hand", half_turn_z, (0.1, 0.1, 0.1))]}
    (option,) = moveit.request_to_plan(request(goal), FACTS).goals
    assert option.fields == {
        "goal": {"orientation": half_turn_z}, "tool_frame": "panda_hand",
        "orientation_tolerance": 0.1,
    }  # fmt: skip
    free = {"orientation_constraints": [orientation("panda_hand", half_turn_z, (4.0, 4.0, 4.0))]}
    with pytest.raises(moveit.InvalidGoalError) as caught:
        moveit.request_to_plan(request(free), FACTS)
    assert str(caught.value) == (
        "goal_constraints[0].orientation_constraints leaves every axis free: the set "
        "constrains nothing"
    )


def test_one_free_axis_among_held_ones_is_refused_naming_it() -> None:
    goal = {"orientation_constraints": [orientation("panda_hand", [0, 0, 0, 1], (0.1, 0.1, 3.2))]}
    with pytest.raises(moveit.InvalidGoalError) as caught:
        moveit.request_to_plan(request(goal), FACTS)
    assert caught.value.field == (
        "goal_constraints[0].orientation_constraints[0].absolute_z_axis_tolerance"
    )
    assert str(caught.value) == (
        "goal_constraints[0].orientation_constraints[0].absolute_z_axis_tolerance = 3.2 frees "
        "one axis while another is held; armplan holds every axis within one angle: give all "
        "three below π, or all at π"
    )


def test_a_target_point_offset_moves_the_link_goal_by_the_fixed_orientation() -> None:
    angle = 0.7
    quat = [0.0, 0.0, math.sin(angle / 2), math.cos(angle / 2)]
    offset = [0.1, 0.0, 0.05]
    goal = position_set(
        "panda_hand", {"type": 2, "dimensions": [0.02]}, [0.5, 0.1, 0.4],
        target_point_offset={"x": offset[0], "y": offset[1], "z": offset[2]},
    )  # fmt: skip
    goal["orientation_constraints"] = [orientation("panda_hand", quat, (0.01, 0.01, 0.01))]
    (option,) = moveit.request_to_plan(request(goal), FACTS).goals
    rotation = pin.Quaternion(quat[3], *quat[:3]).toRotationMatrix()
    link = np.array(option.fields["goal"]["position"])
    np.testing.assert_allclose(link + rotation @ np.array(offset), [0.5, 0.1, 0.4], atol=1e-12)
    swing = float(np.linalg.norm(offset)) * 0.01
    assert option.fields["goal_tolerance"] == pytest.approx(0.02 - swing)


def test_an_offset_without_a_fixed_orientation_is_refused() -> None:
    goal = position_set(
        "panda_hand", {"type": 2, "dimensions": [0.02]}, [0.5, 0.1, 0.4],
        target_point_offset=[0.0, 0.0, 0.1],
    )  # fmt: skip
    with pytest.raises(moveit.InvalidGoalError) as caught:
        moveit.request_to_plan(request(goal), FACTS)
    assert caught.value.field == "goal_constraints[0].position_constraints[0].target_point_offset"


def test_a_constraint_on_an_unknown_link_is_invalid_link_name_listing_the_links() -> None:
    goal = position_set("gripper", {"type": 2, "dimensions": [0.02]}, [0.5, 0.1, 0.4])
    with pytest.raises(moveit.InvalidLinkError) as caught:
        moveit.request_to_plan(request(goal), FACTS)
    assert caught.value.code is Code.INVALID_LINK_NAME
    assert str(caught.value) == (
        "goal_constraints[0].position_constraints[0].link_name = 'gripper' is not a link of "
        "the robot; choose one of: " + ", ".join(LINKS)
    )


def test_a_constraint_in_an_unknown_frame_is_frame_transform_failure() -> None:
    goal = position_set(
        "panda_hand", {"type": 2, "dimensions": [0.02]}, [0.5, 0.1, 0.4],
        header={"frame_id": "camera"},
    )  # fmt: skip
    with pytest.raises(moveit.UnsupportedFrameError) as caught:
        moveit.request_to_plan(request(goal), FACTS)
    assert caught.value.code is Code.FRAME_TRANSFORM_FAILURE
    assert str(caught.value) == (
        "goal_constraints[0].position_constraints[0].header.frame_id = 'camera' is not a known "
        "frame; choose one of: '', 'world', 'panda_link0'"
    )


@pytest.mark.parametrize(
    ("goal", "field"),
    [
        ({}, "goal_constraints[0]"),
        ({"visibility_constraints": [{"target_radius": 0.1}]},
         "goal_constraints[0].visibility_constraints"),
        ({**joint_set(GOAL), **position_set("panda_hand", {"type": 2, "dimensions": [0.1]},
                                             [0.5, 0, 0.4])}, "goal_constraints[0]"),
        (position_set("panda_hand", {"type": 5, "dimensions": [0.1]}, [0.5, 0, 0.4]),
         "goal_constraints[0].position_constraints[0].constraint_region.primitives[0]"),
    ],
)  # fmt: skip
def test_goal_sets_armplan_cannot_honour_are_invalid_goal_constraints(
    goal: dict[str, Any], field: str
) -> None:
    with pytest.raises(moveit.InvalidGoalError) as caught:
        moveit.request_to_plan(request(goal), FACTS)
    assert caught.value.field == field
    assert caught.value.code is Code.INVALID_GOAL_CONSTRAINTS


def test_no_goal_set_is_invalid_goal_constraints() -> None:
    with pytest.raises(moveit.InvalidGoalError) as caught:
        moveit.request_to_plan(request(), FACTS)
    assert str(caught.value) == (
        "goal_constraints is empty: give at least one set of goal constraints"
    )


# --- time, attempts, planners, limits ------------------------------------------------------


@pytest.mark.parametrize(
    ("planner_id", "planner"),
    [
        ("", None),
        ("RRTConnect", "rrtconnect"),
        ("RRTConnectkConfigDefault", "rrtconnect"),
        ("geometric::RRTConnect", "rrtconnect"),
        ("ompl_interface/OMPLPlanner/RRTConnect", "rrtconnect"),
        ("clfcbf", "clfcbf"),
        ("potential", "potential"),
        ("BKPIECEGood", None),
    ],
)
def test_planner_ids_map_to_armplan_planners(planner_id: str, planner: str | None) -> None:
    plan = moveit.request_to_plan(request(joint_set(GOAL), planner_id=planner_id), FACTS)
    assert plan.planner == planner
    unknown = [w for w in plan.warnings if w.startswith("planner_id")]
    assert unknown == (
        [] if planner is not None or not planner_id
        else [f"planner_id = {planner_id!r} is not one of armplan's planners (potential, "
              "clfcbf, rrtconnect, or an RRTConnect name); the default planner is used"]
    )  # fmt: skip


def test_scaling_factors_zero_means_one_and_others_are_kept() -> None:
    plan = moveit.request_to_plan(
        request(joint_set(GOAL), max_velocity_scaling_factor=0.0,
                max_acceleration_scaling_factor=0.25),
        FACTS,
    )  # fmt: skip
    assert (plan.velocity_scale, plan.acceleration_scale) == (1.0, 0.25)
    plan = moveit.request_to_plan(request(joint_set(GOAL), max_velocity_scaling_factor=1.5), FACTS)
    assert plan.velocity_scale == 1.0  # outside (0, 1]: 1, as MoveIt, with a warning
    assert "max_velocity_scaling_factor = 1.5 is outside (0, 1]; 1 is used" in plan.warnings


def test_planning_time_and_attempts() -> None:
    plan = moveit.request_to_plan(
        request(joint_set(GOAL), allowed_planning_time=2.5, num_planning_attempts=3), FACTS
    )
    assert (plan.time_limit, plan.attempts) == (2.5, 3)
    plan = moveit.request_to_plan(request(joint_set(GOAL), num_planning_attempts=0), FACTS)
    assert (plan.time_limit, plan.attempts) == (None, 1)


def test_workspace_parameters_are_read_and_checked() -> None:
    space = {
        "header": {"frame_id": ""},
        "min_corner": [-1, -1, -1],
        "max_corner": {"x": 1, "y": 1, "z": 1},
    }
    plan = moveit.request_to_plan(request(joint_set(GOAL), workspace_parameters=space), FACTS)
    assert plan.workspace == ((-1.0, -1.0, -1.0), (1.0, 1.0, 1.0))
    space["min_corner"] = [2, -1, -1]
    with pytest.raises(moveit.MessageFormatError):
        moveit.request_to_plan(request(joint_set(GOAL), workspace_parameters=space), FACTS)


# --- groups --------------------------------------------------------------------------------


def test_groups_name_the_shipped_arms_and_unknown_ones_list_the_known() -> None:
    known = ["panda", "point", "two_link", "ur5"]
    assert moveit.resolve_group("panda_arm", "panda", known).robot == "panda"
    assert moveit.resolve_group("manipulator", "", known).robot == "ur5"
    assert moveit.resolve_group("two_link", "", known).robot == "two_link"
    with pytest.raises(moveit.InvalidGroupError) as caught:
        moveit.resolve_group("arm", "", known)
    assert caught.value.code is Code.INVALID_GROUP_NAME
    assert str(caught.value) == (
        "group_name = 'arm' is not a known planning group; choose one of: manipulator, panda, "
        "panda_arm, panda_manipulator, point, two_link, ur5"
    )
    with pytest.raises(moveit.InvalidGroupError) as caught:
        moveit.resolve_group("panda_arm", "ur5", known)
    assert caught.value.field == "robot_model_name"


# --- scene ---------------------------------------------------------------------------------


def obstacles(conversion: moveit.WorldConversion) -> dict[str, dict[str, Any]]:
    return {o["name"]: o for o in conversion.world["obstacles"]}


def test_operations_apply_in_order_as_moveit_does() -> None:
    scene = world_of(
        box("a", [0.1, 0.1, 0.1], [1, 0, 0]),
        box("b", [0.1, 0.1, 0.1], [0, 1, 0]),
        box("a", [0.2, 0.2, 0.2], [2, 0, 0]),  # ADD again replaces
        {**box("b", [0.05, 0.05, 0.05], [0, 1.5, 0]), "operation": 2},  # APPEND
        {"id": "a", "operation": 3, "pose": {"position": [0, 0, 1]}},  # MOVE
        box("c", [0.1, 0.1, 0.1], [0, 0, 3]),
        {"id": "c", "operation": 1},  # REMOVE
    )
    converted = moveit.scene_to_world(scene)
    named = obstacles(converted)
    assert sorted(named) == ["a", "b#0", "b#1"]
    assert named["a"]["size"] == [0.2, 0.2, 0.2]
    # One shape and no pose: the shape's pose is the object's, which MOVE replaces.
    np.testing.assert_allclose(named["a"]["position"], [0, 0, 1])
    # APPEND poses the new shape on the object held (at [0, 1, 0]), as MoveIt's addToObject.
    np.testing.assert_allclose(named["b#0"]["position"], [0, 1, 0])
    np.testing.assert_allclose(named["b#1"]["position"], [0, 2.5, 0])
    assert converted.ids == ("a", "b", "b")
    everything = world_of(box("a", [0.1, 0.1, 0.1], [1, 0, 0]), {"id": "", "operation": 1})
    assert moveit.scene_to_world(everything).world["obstacles"] == []


@pytest.mark.parametrize("operation", [1, 3])
def test_removing_or_moving_an_absent_object_is_invalid_object_name(operation: int) -> None:
    scene = world_of(box("a", [0.1, 0.1, 0.1], [1, 0, 0]),
                     {"id": "ghost", "operation": operation, "pose": {}})  # fmt: skip
    with pytest.raises(moveit.InvalidObjectError) as caught:
        moveit.scene_to_world(scene)
    assert caught.value.code is Code.INVALID_OBJECT_NAME
    assert str(caught.value) == (
        "world.collision_objects[1].id = 'ghost' is not an object of the scene; it holds: 'a'"
    )


def test_a_diff_applies_to_its_base_and_a_full_scene_replaces_it() -> None:
    table = box("table", [1, 1, 0.1], [0.5, 0, 0])
    converted = moveit.scene_to_world(world_of(table, box("can", [0.1, 0.1, 0.2], [0.5, 0, 0.2])))
    base = converted.objects
    diff = world_of({"id": "can", "operation": 3, "pose": {"position": [0, 0.3, 0]}}, is_diff=True)
    moved = obstacles(moveit.scene_to_world(diff, base=base))
    assert sorted(moved) == ["can", "table"]
    np.testing.assert_allclose(moved["can"]["position"], [0, 0.3, 0])
    full = world_of(box("wall", [0.1, 1, 1], [1, 0, 0]))
    assert sorted(obstacles(moveit.scene_to_world(full, base=base))) == ["wall"]


def test_a_move_of_a_world_read_back_keeps_the_objects_poses() -> None:
    turned = {"position": [0.5, 0, 0.2], "orientation": [0, 0, 0.3826834, 0.9238795]}
    scene = world_of(box("can", [0.1, 0.1, 0.2], [0.1, 0, 0], pose=turned))
    first = moveit.scene_to_world(scene)
    poses = {k: v.pose for k, v in first.objects.items()}
    base = moveit.objects_of_world(first.world, poses)
    diff = world_of({"id": "can", "operation": 3, "pose": {"position": [0, 0, 0.2]}}, is_diff=True)
    moved = obstacles(moveit.scene_to_world(diff, base=base))["can"]
    np.testing.assert_allclose(moved["position"], [0.1, 0, 0.2], atol=1e-9)


def test_cones_meshes_and_planes_convert_with_their_poses() -> None:
    cone = {"id": "cone", "primitives": [{"type": 4, "dimensions": [0.3, 0.1]}],
            "primitive_poses": [{"position": [1, 0, 0]}]}  # fmt: skip
    mesh = {
        "id": "tet",
        "pose": {"position": [0, 1, 0]},
        "meshes": [{"vertices": [{"x": 0, "y": 0, "z": 0}, {"x": 1, "y": 0, "z": 0},
                                 {"x": 0, "y": 1, "z": 0}, {"x": 0, "y": 0, "z": 1}],
                    "triangles": [{"vertex_indices": [0, 1, 2]}, {"vertex_indices": [0, 1, 3]},
                                  {"vertex_indices": [0, 2, 3]}, {"vertex_indices": [1, 2, 3]}]}],
        "mesh_poses": [{"position": [0, 0, 0.5]}],
    }  # fmt: skip
    floor = {"id": "floor", "planes": [{"coef": [0, 0, 2, 0]}],
             "plane_poses": [{"position": [0, 0, -0.1]}]}  # fmt: skip
    named = obstacles(moveit.scene_to_world(world_of(cone, mesh, floor)))
    assert named["cone"]["type"] == "cone"
    assert (named["cone"]["radius"], named["cone"]["length"]) == (0.1, 0.3)
    assert named["tet"]["type"] == "mesh" and len(named["tet"]["triangles"]) == 4
    np.testing.assert_allclose(named["tet"]["position"], [0, 1, 0.5])
    np.testing.assert_allclose(named["floor"]["coefficients"], [0, 0, 1, 0.1], atol=1e-12)


def test_a_prism_names_its_field_and_the_primitives_allowed() -> None:
    scene = world_of(box("p", [0.1, 0.1, 0.1], [0, 0, 0]))
    scene["world"]["collision_objects"][0]["primitives"][0]["type"] = 5
    with pytest.raises(moveit.UnsupportedShapeError) as caught:
        moveit.scene_to_world(scene)
    assert str(caught.value) == (
        "world.collision_objects[0].primitives[0].type = 5 is not supported; "
        "choose one of: box, sphere, cylinder, cone"
    )


def test_a_mesh_index_out_of_range_and_too_many_triangles_name_their_field() -> None:
    mesh: dict[str, Any] = {"id": "m", "meshes": [{"vertices": [[0, 0, 0], [1, 0, 0], [0, 1, 0]],
                                   "triangles": [{"vertex_indices": [0, 1, 3]}]}],
            "mesh_poses": [{}]}  # fmt: skip
    with pytest.raises(moveit.MessageFormatError) as caught:
        moveit.scene_to_world(world_of(mesh))
    assert str(caught.value) == (
        "world.collision_objects[0].meshes[0].triangles[0].vertex_indices = [0, 1, 3] is not "
        "allowed; it must be 3 vertex indices in [0, 2]"
    )
    big = copy.deepcopy(mesh)
    big["meshes"][0]["triangles"] = [[0, 1, 2]] * (moveit.MAX_MESH_TRIANGLES + 1)
    with pytest.raises(moveit.MessageFormatError) as caught:
        moveit.scene_to_world(world_of(big))
    assert caught.value.field == "world.collision_objects[0].meshes[0].triangles"


def test_an_object_in_an_unknown_frame_is_frame_transform_failure() -> None:
    scene = world_of(box("held", [0.1, 0.1, 0.1], [0, 0, 0], header={"frame_id": "camera"}))
    with pytest.raises(moveit.UnsupportedFrameError) as caught:
        moveit.scene_to_world(scene)
    assert caught.value.code is Code.FRAME_TRANSFORM_FAILURE
    assert str(caught.value) == (
        "world.collision_objects[0].header.frame_id = 'camera' is not a known frame; "
        "choose one of: '', 'world', 'panda_link0'"
    )
    base = world_of(box("held", [0.1, 0.1, 0.1], [0, 0, 0], header={"frame_id": "panda_link0"}))
    assert len(moveit.scene_to_world(base).world["obstacles"]) == 1


def test_a_box_with_two_sizes_names_its_dimensions() -> None:
    with pytest.raises(moveit.MessageFormatError) as caught:
        moveit.scene_to_world(world_of(box("flat", [0.1, 0.1], [0, 0, 0])))
    assert str(caught.value) == (
        "world.collision_objects[0].primitives[0].dimensions must have 3 numbers, got 2"
    )


# --- held objects and the allowed-collision matrix ----------------------------------------


@pytest.fixture(scope="module")
def panda() -> robots.Robot:
    return robots.load("panda")


def frame_placement(robot: robots.Robot, q: list[float], frame: str) -> pin.SE3:
    data = robot.model.createData()
    pin.framesForwardKinematics(robot.model, data, np.asarray(q, dtype=float))
    return pin.SE3(data.oMf[robot.model.getFrameId(frame)])


def held_box(frame: str, position: list[float]) -> dict[str, Any]:
    return {
        "link_name": "panda_hand",
        "object": box("tool", [0.04, 0.04, 0.1], position, header={"frame_id": frame}),
        "touch_links": ["panda_leftfinger", "panda_rightfinger"],
    }


def test_a_held_object_in_its_link_frame_or_the_world_frame_is_posed_on_the_link(
    panda: robots.Robot,
) -> None:
    scene = {"robot_state": {"attached_collision_objects": [held_box("panda_hand", [0, 0, 0.15])]}}
    problem = moveit.convert(scene, request(joint_set(GOAL)), panda)
    (native,) = problem.request["attached_objects"]
    assert native["link_name"] == "panda_hand"
    assert native["touch_links"] == ["panda_leftfinger", "panda_rightfinger"]
    np.testing.assert_allclose(native["shapes"][0]["position"], [0, 0, 0.15], atol=1e-12)
    data = panda.model.createData()
    pin.framesForwardKinematics(panda.model, data, np.array(START))
    hand = data.oMf[panda.model.getFrameId("panda_hand")]
    in_world = hand.act(np.array([0, 0, 0.15]))
    state = request(joint_set(GOAL))
    state["start_state"]["attached_collision_objects"] = [held_box("world", in_world.tolist())]
    (again,) = moveit.convert({}, state, panda).request["attached_objects"]
    np.testing.assert_allclose(again["shapes"][0]["position"], [0, 0, 0.15], atol=1e-9)


def test_attaching_a_world_object_by_id_takes_it_off_the_world(panda: robots.Robot) -> None:
    scene = world_of(
        box("tool", [0.04, 0.04, 0.1], [0.3, 0.0, 0.5]), box("wall", [0.1, 1, 1], [1, 0, 0])
    )
    scene["robot_state"] = {"attached_collision_objects": [
        {"link_name": "panda_hand", "object": {"id": "tool"}}]}  # fmt: skip
    problem = moveit.convert(scene, request(joint_set(GOAL)), panda)
    assert [o["name"] for o in problem.request["world"]["obstacles"]] == ["wall"]
    (held,) = problem.request["attached_objects"]
    assert held["id"] == "tool" and held["link_name"] == "panda_hand"


def test_a_held_object_on_an_unknown_link_is_invalid_link_name(panda: robots.Robot) -> None:
    scene = {"robot_state": {"attached_collision_objects": [
        {**held_box("panda_hand", [0, 0, 0.1]), "link_name": "gripper"}]}}  # fmt: skip
    with pytest.raises(moveit.InvalidLinkError) as caught:
        moveit.convert(scene, request(joint_set(GOAL)), panda)
    assert caught.value.field == "robot_state.attached_collision_objects[0].link_name"


def test_the_matrix_gives_allowed_pairs_with_objects_standing_for_their_shapes(
    panda: robots.Robot,
) -> None:
    scene = world_of(box("shelf", [1, 1, 0.02], [0.5, 0, 0.2]),
                     {**box("shelf", [1, 0.02, 1], [0.5, 0.5, 0.5]), "operation": 2})  # fmt: skip
    scene["allowed_collision_matrix"] = {
        "entry_names": ["panda_hand", "shelf", "panda_link7", "ghost"],
        "entry_values": [
            {"enabled": [False, True, True, False]},
            {"enabled": [True, False, False, False]},
            {"enabled": [True, False, False, False]},
            {"enabled": [False, False, False, False]},
        ],
        "default_entry_names": ["panda_link0"],
        "default_entry_values": [True],
    }
    problem = moveit.convert(scene, request(joint_set(GOAL)), panda)
    pairs = {tuple(p) for p in problem.request["allowed_collisions"]}
    assert ("panda_hand", "shelf#0") in pairs and ("panda_hand", "shelf#1") in pairs
    assert ("panda_hand", "panda_link7") in pairs
    assert ("panda_link0", "shelf#0") in pairs and ("panda_link0", "panda_link5") in pairs
    assert not any("ghost" in p for p in pairs)
    assert ("panda_link7", "shelf#0") not in pairs
    assert any("ghost" in w for w in problem.warnings)


def test_a_move_with_shape_poses_moves_the_shapes_and_fewer_poses_are_the_identity() -> None:
    two = {
        "id": "rack",
        "pose": {"position": [1, 0, 0], "orientation": [0, 0, 0, 1]},
        "primitives": [{"type": 1, "dimensions": [0.1, 0.1, 0.1]},
                       {"type": 2, "dimensions": [0.05]}],
        "primitive_poses": [{"position": [0, 0, 0.5]}],
    }  # fmt: skip
    named = obstacles(moveit.scene_to_world(world_of(two)))
    np.testing.assert_allclose(named["rack#0"]["position"], [1, 0, 0.5])
    np.testing.assert_allclose(named["rack#1"]["position"], [1, 0, 0])  # no pose: identity
    shifted = {"id": "rack", "operation": 3,
               "primitive_poses": [{"position": [0, 1, 0]}, {"position": [0, -1, 0]}]}  # fmt: skip
    named = obstacles(moveit.scene_to_world(world_of(two, shifted)))
    np.testing.assert_allclose(named["rack#0"]["position"], [1, 1, 0])
    np.testing.assert_allclose(named["rack#1"]["position"], [1, -1, 0])
    with pytest.raises(moveit.MessageFormatError) as caught:
        moveit.scene_to_world(world_of({**two, "primitive_poses": [{}, {}, {}]}))
    assert caught.value.field == "world.collision_objects[0].primitive_poses"


def test_a_zero_tolerance_beside_others_holds_its_side_and_path_constraints_are_refused() -> None:
    goal = joint_set(GOAL, tolerance_above=0.2, tolerance_below=0.0)
    (option,) = moveit.request_to_plan(request(goal), FACTS).goals
    assert option.fields["joint_tolerance"] == 1e-6
    held = {"joint_constraints": [{"joint_name": "panda_joint1", "position": 0.0}]}
    with pytest.raises(moveit.InvalidGoalError) as caught:
        moveit.request_to_plan(request(joint_set(GOAL), path_constraints=held), FACTS)
    assert caught.value.field == "path_constraints.joint_constraints"
    odd = position_set("panda_hand", {"type": [1], "dimensions": [0.1]}, [0.5, 0, 0.4])
    with pytest.raises(moveit.InvalidGoalError) as caught:
        moveit.request_to_plan(request(odd), FACTS)
    assert caught.value.field.endswith("constraint_region.primitives[0]")


def test_held_objects_leave_the_world_merge_on_append_and_return_on_detach(
    panda: robots.Robot,
) -> None:
    tool = box("tool", [0.04, 0.04, 0.1], [0.3, 0.0, 0.5])
    grip = held_box("panda_hand", [0, 0, 0.15])
    scene = world_of(tool)
    scene["robot_state"] = {"attached_collision_objects": [grip]}
    problem = moveit.convert(scene, request(joint_set(GOAL)), panda)
    assert problem.request["world"]["obstacles"] == []  # the held copy left the world
    more = copy.deepcopy(grip)
    more["object"]["operation"] = 2
    more["object"]["primitive_poses"][0]["position"] = [0, 0, 0.3]
    more["touch_links"] = ["panda_link7"]
    scene["robot_state"]["attached_collision_objects"].append(more)
    (held,) = moveit.convert(scene, request(joint_set(GOAL)), panda).request["attached_objects"]
    assert [s["position"][2] for s in held["shapes"]] == pytest.approx([0.15, 0.3])
    assert held["touch_links"] == ["panda_leftfinger", "panda_rightfinger", "panda_link7"]
    state = request(joint_set(GOAL))
    state["start_state"]["attached_collision_objects"] = [
        {"link_name": "panda_hand", "object": {"id": "tool", "operation": 1}}
    ]
    back = moveit.convert(scene, state, panda).request
    assert "attached_objects" not in back
    # Back in the world with both its shapes, where the start state's hand holds them.
    assert [o["name"] for o in back["world"]["obstacles"]] == ["tool#0", "tool#1"]
    hand = frame_placement(panda, START, "panda_hand")
    np.testing.assert_allclose(
        back["world"]["obstacles"][1]["position"], hand.act(np.array([0, 0, 0.3])), atol=1e-9
    )
    moved = copy.deepcopy(grip)
    moved["object"]["operation"] = 3
    with pytest.raises(moveit.MessageFormatError) as caught:
        moveit.convert({"robot_state": {"attached_collision_objects": [moved]}},
                       request(joint_set(GOAL)), panda)  # fmt: skip
    assert str(caught.value) == (
        "robot_state.attached_collision_objects[0].object.operation = 3 is not allowed for a "
        "held object; choose one of: 0 (ADD), 1 (REMOVE), 2 (APPEND)"
    )
