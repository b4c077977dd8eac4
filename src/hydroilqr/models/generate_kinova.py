"""Generates ``kinova_gen3_2f85.urdf``: the modelling choices specific to the Kinova Gen3 +
Robotiq 2F-85 model of Kurtz & Lin, Sec. V-B (the writers are :mod:`hydroilqr.models.urdf`'s; run
``python -m hydroilqr.models.generate``, which writes every model):

* Inertials, joint frames, axes and limits are the yaml's, unchanged. ``continuous`` joints stay
  continuous (no position limit); every arm joint gets a transmission so that Drake adds an
  actuator whose effort limit is the joint's ``<limit effort>``.
* The gripper is fixed open (every 2F-85 joint is ``fixed``) and welded to ``end_effector_link``.
* Collision geometry is rigid hydroelastic primitives sized from the yaml's mesh summaries, and
  all arm and gripper geometries are filtered against each other: strict hydroelastic contact
  rejects rigid-rigid pairs, and the arm does not need self-contact.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from collections.abc import Mapping, Sequence

import numpy as np

from hydroilqr.models.urdf import (
    HERE,
    Primitive,
    aabb_in_frame,
    box_from_aabb,
    capsule_from_fit,
    cylinder_from_aabb,
    fixed_transform,
    load_params,
    render,
    rotation_rpy,
    urdf_collision_filter_group,
    urdf_comment,
    urdf_inertial,
    urdf_joint,
    urdf_material,
    urdf_rigid_collision,
    urdf_robot,
    urdf_transmission,
    urdf_visual,
)

KINOVA_PARAMS = "kinova_gen3_params.yaml"
GRIPPER_PARAMS = "robotiq_2f85_static_params.yaml"
KINOVA_OUTPUT = HERE / "kinova_gen3_2f85.urdf"
KINOVA_ROBOT_NAME = "kinova_gen3_2f85"
GRIPPER_PARENT = "end_effector_link"
GRIPPER_BASE = "robotiq_arg2f_base_link"
GRIPPER_YAW = float(np.pi / 2)
# Close to the paper's ball (0.2 / 0.3): Drake combines the two bodies' coefficients harmonically,
# so equal values leave the ball's friction unchanged.
KINOVA_MU_DYNAMIC = 0.2
KINOVA_MU_STATIC = 0.3

# How each link's mesh is summarised. "capsule": the yaml's fitted capsule (the arm links are
# tubes); "cylinder": the bounding box's cylinder (the base is a flat-bottomed drum); "box": the
# bounding box, optionally of the union with welded neighbours listed after it. One primitive a
# link keeps contact cheap; links not listed get no collision geometry.
KINOVA_COLLISION: dict[str, tuple[str, tuple[str, ...]]] = {
    "base_link": ("cylinder", ()),
    "shoulder_link": ("capsule", ()),
    "half_arm_1_link": ("capsule", ()),
    "half_arm_2_link": ("capsule", ()),
    "forearm_link": ("capsule", ()),
    "spherical_wrist_1_link": ("capsule", ()),
    "spherical_wrist_2_link": ("capsule", ()),
    "bracelet_with_vision_link": ("capsule", ()),
    "robotiq_arg2f_base_link": ("box", ()),
    # Per finger: the linkage bar, and one box over outer + inner finger (welded by a pure
    # translation while fixed open) so the finger's outer face is a single flat contact patch
    # instead of two overlapping ones. The outer knuckles lie inside these and the base box but
    # for a 2 mm sliver; the pads (no geometry) stick out of the finger box by 1.3 mm on the
    # gripping side and 7 mm at the tip, which matters for grasping, not for pushing.
    "left_inner_knuckle": ("box", ()),
    "left_outer_finger": ("box", ("left_inner_finger",)),
    "right_inner_knuckle": ("box", ()),
    "right_outer_finger": ("box", ("right_inner_finger",)),
}

KINOVA_COLORS = {
    "arm_light": (0.78, 0.78, 0.8, 1.0),
    "arm_dark": (0.45, 0.47, 0.52, 1.0),
    "gripper": (0.15, 0.15, 0.15, 1.0),
}


def _link_primitive(link: Mapping, kind: str, merged: Sequence[Mapping], joints) -> Primitive:
    (mesh,) = link["collision"]
    # The summaries are already in the link frame; the collision origin must not move them.
    if any(mesh[key] != [0.0, 0.0, 0.0] for key in ("origin_xyz", "origin_rpy")):
        raise ValueError(f"{link['name']}: collision origin is not the link frame")
    name = f"{link['name']}_{kind}"
    if kind == "capsule":
        return capsule_from_fit(name, mesh["capsule_fit"])
    if kind == "cylinder":
        return cylinder_from_aabb(name, mesh["aabb_min"], mesh["aabb_max"])
    if kind == "box":
        lo, hi = np.asarray(mesh["aabb_min"]), np.asarray(mesh["aabb_max"])
        for other in merged:
            (other_mesh,) = other["collision"]
            pose = fixed_transform(joints, link["name"], other["name"])
            olo, ohi = aabb_in_frame(other_mesh["aabb_min"], other_mesh["aabb_max"], pose)
            lo, hi = np.minimum(lo, olo), np.maximum(hi, ohi)
        return box_from_aabb(name, lo, hi)
    raise ValueError(f"unknown collision kind {kind!r}")


def _check_gripper_points_out(arm: Mapping, gripper: Mapping) -> None:
    # Guards the reasoning in the weld comment against a changed parameter file.
    links = {link["name"]: link for link in (*arm["links"], *gripper["links"])}
    (ee_joint,) = [j for j in arm["joints"] if j["child"] == GRIPPER_PARENT]
    bracelet = links[ee_joint["parent"]]["collision"][0]
    z_ee_in_bracelet = rotation_rpy(ee_joint["origin_rpy"])[:, 2]
    base = links[GRIPPER_BASE]["collision"][0]
    if not (
        np.allclose(z_ee_in_bracelet, [0.0, 0.0, -1.0], atol=1e-6)
        and bracelet["aabb_max"][2] <= 0.0
        and ee_joint["origin_xyz"][2] < 0.0
        and base["aabb_max"][2] > 10 * abs(base["aabb_min"][2])
    ):
        raise ValueError("an untilted gripper weld no longer points the fingers out of the wrist")


def kinova_gen3_2f85(arm: Mapping, gripper: Mapping) -> ET.Element:
    """The URDF ``<robot>`` of the Gen3 arm with the 2F-85 welded open to its end effector.

    Args:
        arm: Parsed ``kinova_gen3_params.yaml``.
        gripper: Parsed ``robotiq_2f85_static_params.yaml``.
    """
    _check_gripper_points_out(arm, gripper)
    robot = urdf_robot(
        KINOVA_ROBOT_NAME,
        f"Generated by hydroilqr.models.generate from params/{KINOVA_PARAMS} and "
        f"params/{GRIPPER_PARAMS}; do not edit.",
    )
    for name, rgba in KINOVA_COLORS.items():
        urdf_material(robot, name, rgba)
    links = [*arm["links"], *gripper["links"]]
    _add_links(robot, arm, gripper)
    _add_joints(robot, arm, gripper)

    for joint in arm["joints"]:
        if joint["type"] in ("revolute", "continuous"):
            urdf_transmission(robot, joint["name"], f"{joint['name']}_motor")

    urdf_comment(
        robot,
        "Strict hydroelastic contact rejects rigid-rigid pairs and every geometry here is rigid,"
        " so no arm or gripper geometry may be paired with another.",
    )
    urdf_collision_filter_group(robot, "arm_and_gripper", [link["name"] for link in links])
    return robot


def _add_links(robot: ET.Element, arm: Mapping, gripper: Mapping) -> None:
    """Every arm and gripper link: its inertial and, if it has collision geometry, the
    primitive as visual and rigid collision."""
    joints = [*arm["joints"], *gripper["joints"]]
    links = [*arm["links"], *gripper["links"]]
    by_name = {link["name"]: link for link in links}
    arm_names = {link["name"] for link in arm["links"]}
    for index, link in enumerate(links):
        elem = ET.SubElement(robot, "link", name=link["name"])
        if "mass" in link:
            urdf_inertial(elem, link["mass"], link["com"], link["inertia"])
        if link["name"] not in KINOVA_COLLISION:
            continue
        kind, merged = KINOVA_COLLISION[link["name"]]
        primitive = _link_primitive(link, kind, [by_name[m] for m in merged], joints)
        material = ("arm_light", "arm_dark")[index % 2] if link["name"] in arm_names else "gripper"
        urdf_visual(elem, primitive, material)
        urdf_rigid_collision(
            elem, primitive, mu_dynamic=KINOVA_MU_DYNAMIC, mu_static=KINOVA_MU_STATIC
        )


def _add_joints(robot: ET.Element, arm: Mapping, gripper: Mapping) -> None:
    """The arm's joints, the gripper's weld to the end effector and its joints, all fixed."""
    for joint in arm["joints"]:
        urdf_joint(
            robot,
            joint["name"],
            joint["type"],
            joint["parent"],
            joint["child"],
            joint["origin_xyz"],
            joint["origin_rpy"],
            joint.get("axis"),
            joint.get("limit"),
        )
    urdf_comment(
        robot,
        "The 2F-85 base z axis runs from its mounting face to the finger tips (mesh z from -0.003"
        " to 0.090 m). end_effector_link is the bracelet frame turned by pi about x, 61.5 mm out"
        " along the bracelet's -z, the side the bracelet mesh lies on, so its +z points out of"
        " the wrist and a weld without tilt points the fingers outwards. The yaw of pi/2 about"
        " that axis is the paper's code's (its arm poses, e.g. q7 = pi/2 in the push pose,"
        " assume it): the fingers open along end_effector_link's x axis.",
    )
    urdf_joint(
        robot,
        "gripper_base_joint",
        "fixed",
        GRIPPER_PARENT,
        GRIPPER_BASE,
        (0.0, 0.0, 0.0),
        (0.0, 0.0, GRIPPER_YAW),
    )
    urdf_comment(robot, "Gripper fixed open: the source's finger joints are all fixed at 0.")
    for joint in gripper["joints"]:
        if joint["type"] != "fixed":
            raise ValueError(f"gripper joint {joint['name']} is not fixed")
        urdf_joint(
            robot,
            joint["name"],
            "fixed",
            joint["parent"],
            joint["child"],
            joint["origin_xyz"],
            joint["origin_rpy"],
        )


def text() -> str:
    """The URDF text generated from the committed yamls."""
    return render(kinova_gen3_2f85(load_params(KINOVA_PARAMS), load_params(GRIPPER_PARAMS)))
