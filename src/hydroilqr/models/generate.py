"""Writes committed URDF models from the parameter files in ``params/``.

Run ``python -m hydroilqr.models.generate`` after changing a parameter file or a modelling choice
below; ``--check`` only verifies that the committed URDFs are up to date. The library loads the
URDFs directly and never imports this module, so PyYAML is needed here only.

The ``urdf_*`` helpers and the shape fitting functions are robot-agnostic (each ``urdf_*`` helper
appends one element to its parent and returns it, like ``ET.SubElement``);
:func:`kinova_gen3_2f85` holds the choices specific to the Kinova Gen3 + Robotiq 2F-85 model of
Kurtz & Lin, Sec. V-B:

* Inertials, joint frames, axes and limits are the yaml's, unchanged. ``continuous`` joints stay
  continuous (no position limit); every arm joint gets a transmission so that Drake adds an
  actuator whose effort limit is the joint's ``<limit effort>``.
* The gripper is fixed open (every 2F-85 joint is ``fixed``) and welded to ``end_effector_link``.
* Collision geometry is rigid hydroelastic primitives sized from the yaml's mesh summaries, and
  all arm and gripper geometries are filtered against each other: strict hydroelastic contact
  rejects rigid-rigid pairs, and the arm does not need self-contact.
"""

from __future__ import annotations

import argparse
import sys
import textwrap
import xml.etree.ElementTree as ET
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import yaml

HERE = Path(__file__).resolve().parent
PARAMS = HERE / "params"
DRAKE_XMLNS = "http://drake.mit.edu"

# --------------------------------------------------------------------------------------------
# Shapes and their placement in a link frame


@dataclass(frozen=True)
class Box:
    """Box of full side lengths ``size`` (m), centred on its frame."""

    size: tuple[float, float, float]


@dataclass(frozen=True)
class Cylinder:
    """Cylinder along its frame's z axis, centred on the frame."""

    radius: float
    length: float


@dataclass(frozen=True)
class Capsule:
    """Capsule along its frame's z axis; ``length`` excludes the two hemispherical caps."""

    radius: float
    length: float


@dataclass(frozen=True)
class Sphere:
    """Sphere centred on its frame."""

    radius: float


Shape = Box | Cylinder | Capsule | Sphere


@dataclass(frozen=True)
class Primitive:
    """A named shape placed in a link frame at ``xyz`` with URDF roll-pitch-yaw ``rpy``."""

    name: str
    shape: Shape
    xyz: tuple[float, float, float]
    rpy: tuple[float, float, float] = (0.0, 0.0, 0.0)


def num(value: float) -> str:
    """Shortest text that reads back as exactly ``value`` (so yaml facts survive unchanged)."""
    text = repr(float(value))
    if text in ("0.0", "-0.0"):
        return "0"
    return text.removesuffix(".0")


def vec(values: Iterable[float]) -> str:
    """Space-separated :func:`num` of each value."""
    return " ".join(num(v) for v in values)


def _rounded(values: Iterable[float], decimals: int = 10) -> tuple[float, ...]:
    # Derived sizes and angles only: keeps the URDF free of float noise like 0.30000000000000004.
    return tuple(float(v) + 0.0 for v in np.round(np.asarray(values, dtype=float), decimals))


# --------------------------------------------------------------------------------------------
# URDF elements


def urdf_robot(name: str, comment: str | None = None) -> ET.Element:
    """The ``<robot>`` root with the Drake namespace declared (for ``drake:`` tags)."""
    robot = ET.Element("robot", {"name": name, "xmlns:drake": DRAKE_XMLNS})
    if comment:
        urdf_comment(robot, comment)
    return robot


def urdf_comment(parent: ET.Element, text: str) -> ET.Comment:
    """Appends an XML comment, wrapped (the URDF is read by people as well as parsers)."""
    comment = ET.Comment(" " + "\n       ".join(textwrap.wrap(text, 90)) + " ")
    parent.append(comment)
    return comment


def urdf_material(robot: ET.Element, name: str, rgba: Sequence[float]) -> ET.Element:
    """A top-level named colour that visuals refer to by name."""
    material = ET.SubElement(robot, "material", name=name)
    ET.SubElement(material, "color", rgba=vec(rgba))
    return material


def urdf_origin(parent: ET.Element, xyz: Sequence[float], rpy: Sequence[float]) -> ET.Element:
    """An ``<origin>``; URDF rpy means R = Rz(yaw) Ry(pitch) Rx(roll)."""
    return ET.SubElement(parent, "origin", xyz=vec(xyz), rpy=vec(rpy))


def urdf_inertial(
    link: ET.Element, mass: float, com: Sequence[float], inertia: Mapping[str, float]
) -> ET.Element:
    """An ``<inertial>``: ``inertia`` has ixx..iyz about the COM, in the link's axes."""
    inertial = ET.SubElement(link, "inertial")
    urdf_origin(inertial, com, (0.0, 0.0, 0.0))
    ET.SubElement(inertial, "mass", value=num(mass))
    keys = ("ixx", "ixy", "ixz", "iyy", "iyz", "izz")
    ET.SubElement(inertial, "inertia", {k: num(inertia.get(k, 0.0)) for k in keys})
    return inertial


def urdf_geometry(parent: ET.Element, shape: Shape) -> ET.Element:
    """A ``<geometry>``; capsules use Drake's ``<drake:capsule>`` extension."""
    geometry = ET.SubElement(parent, "geometry")
    match shape:
        case Box(size=size):
            ET.SubElement(geometry, "box", size=vec(size))
        case Cylinder(radius=r, length=length):
            ET.SubElement(geometry, "cylinder", radius=num(r), length=num(length))
        case Capsule(radius=r, length=length):
            ET.SubElement(geometry, "drake:capsule", radius=num(r), length=num(length))
        case Sphere(radius=r):
            ET.SubElement(geometry, "sphere", radius=num(r))
        case _:
            raise TypeError(f"unsupported shape {shape!r}")
    return geometry


def urdf_visual(link: ET.Element, primitive: Primitive, material: str) -> ET.Element:
    """A ``<visual>`` of ``primitive`` coloured by the named top-level ``material``."""
    visual = ET.SubElement(link, "visual", name=f"{primitive.name}_visual")
    urdf_origin(visual, primitive.xyz, primitive.rpy)
    urdf_geometry(visual, primitive.shape)
    ET.SubElement(visual, "material", name=material)
    return visual


def resolution_hint(shape: Shape) -> float:
    """About the shape's radius: contact cost grows with the number of contact-surface faces."""
    if isinstance(shape, Box):
        # Drake meshes a rigid box with its 12 boundary triangles whatever the hint.
        return min(shape.size) / 2.0
    return shape.radius


def urdf_rigid_collision(
    link: ET.Element,
    primitive: Primitive,
    *,
    mu_dynamic: float,
    mu_static: float,
    hint: float | None = None,
) -> ET.Element:
    """A ``<collision>`` with rigid hydroelastic Drake proximity properties."""
    return urdf_hydroelastic_collision(link, primitive, mu_dynamic=mu_dynamic, mu_static=mu_static,
                                       hint=hint)


def urdf_hydroelastic_collision(
    link: ET.Element,
    primitive: Primitive,
    *,
    mu_dynamic: float,
    mu_static: float,
    hint: float | None = None,
    modulus: float | None = None,
    dissipation: float | None = None,
) -> ET.Element:
    """A ``<collision>`` with hydroelastic Drake proximity properties.

    Rigid unless ``modulus`` (Pa) is given; ``hint`` defaults to :func:`resolution_hint`;
    ``dissipation`` (Hunt-Crossley, s/m) is written only when given.
    """
    collision = ET.SubElement(link, "collision", name=primitive.name)
    urdf_origin(collision, primitive.xyz, primitive.rpy)
    urdf_geometry(collision, primitive.shape)
    props = ET.SubElement(collision, "drake:proximity_properties")
    if modulus is None:
        ET.SubElement(props, "drake:rigid_hydroelastic")
    else:
        ET.SubElement(props, "drake:compliant_hydroelastic")
        ET.SubElement(props, "drake:hydroelastic_modulus", value=num(modulus))
    hint = resolution_hint(primitive.shape) if hint is None else hint
    ET.SubElement(props, "drake:mesh_resolution_hint", value=num(round(hint, 6)))
    if dissipation is not None:
        ET.SubElement(props, "drake:hunt_crossley_dissipation", value=num(dissipation))
    ET.SubElement(props, "drake:mu_dynamic", value=num(mu_dynamic))
    ET.SubElement(props, "drake:mu_static", value=num(mu_static))
    return collision


def urdf_joint(
    robot: ET.Element,
    name: str,
    kind: str,
    parent: str,
    child: str,
    xyz: Sequence[float],
    rpy: Sequence[float],
    axis: Sequence[float] | None = None,
    limit: Mapping[str, float] | None = None,
) -> ET.Element:
    """A ``<joint>``. Fixed joints get neither axis nor limit; continuous ones no position limit.

    Args:
        kind: URDF joint type (``revolute``, ``continuous``, ``prismatic``, ``fixed``, ...).
        limit: Any of ``lower``, ``upper``, ``velocity``, ``effort``.
    """
    joint = ET.SubElement(robot, "joint", name=name, type=kind)
    urdf_origin(joint, xyz, rpy)
    ET.SubElement(joint, "parent", link=parent)
    ET.SubElement(joint, "child", link=child)
    if kind == "fixed":
        return joint
    if axis is not None:
        ET.SubElement(joint, "axis", xyz=vec(axis))
    if limit:
        keys = ("lower", "upper", "velocity", "effort")[2 if kind == "continuous" else 0 :]
        ET.SubElement(joint, "limit", {k: num(limit[k]) for k in keys if k in limit})
    return joint


def urdf_transmission(robot: ET.Element, joint: str, actuator: str) -> ET.Element:
    """A simple transmission; Drake turns it into an actuator on ``joint`` named ``actuator``."""
    transmission = ET.SubElement(robot, "transmission", name=f"{actuator}_transmission")
    ET.SubElement(transmission, "type").text = "transmission_interface/SimpleTransmission"
    tj = ET.SubElement(transmission, "joint", name=joint)
    ET.SubElement(tj, "hardwareInterface").text = "hardware_interface/EffortJointInterface"
    act = ET.SubElement(transmission, "actuator", name=actuator)
    ET.SubElement(act, "mechanicalReduction").text = "1"
    return transmission


def urdf_collision_filter_group(
    robot: ET.Element, name: str, links: Iterable[str], ignored: Iterable[str] | None = None
) -> ET.Element:
    """A Drake collision filter group; by default it ignores itself (no contact among members)."""
    group = ET.SubElement(robot, "drake:collision_filter_group", name=name)
    for link in links:
        ET.SubElement(group, "drake:member", link=link)
    for other in (name,) if ignored is None else ignored:
        ET.SubElement(group, "drake:ignored_collision_filter_group", name=other)
    return group


def render(robot: ET.Element) -> str:
    """The indented URDF text of ``robot``."""
    ET.indent(robot, space="  ")
    return '<?xml version="1.0"?>\n' + ET.tostring(robot, encoding="unicode") + "\n"


# --------------------------------------------------------------------------------------------
# Fitting primitives to the yaml's mesh summaries (all in the link frame)


def rotation_rpy(rpy: Sequence[float]) -> np.ndarray:
    """The rotation matrix of URDF roll-pitch-yaw angles."""
    r, p, y = rpy
    cr, sr, cp, sp, cy, sy = np.cos(r), np.sin(r), np.cos(p), np.sin(p), np.cos(y), np.sin(y)
    rz = np.array([[cy, -sy, 0.0], [sy, cy, 0.0], [0.0, 0.0, 1.0]])
    ry = np.array([[cp, 0.0, sp], [0.0, 1.0, 0.0], [-sp, 0.0, cp]])
    rx = np.array([[1.0, 0.0, 0.0], [0.0, cr, -sr], [0.0, sr, cr]])
    return rz @ ry @ rx


def rpy_aligning_z(axis: Sequence[float]) -> tuple[float, float, float]:
    """Roll-pitch-yaw of a rotation taking the z axis onto ``axis`` (yaw is left at zero).

    With yaw 0, Ry(pitch) Rx(roll) e_z = (cos(roll) sin(pitch), -sin(roll), cos(roll) cos(pitch)),
    which is solved in closed form; capsules and cylinders are symmetric about z, so the
    remaining rotation about the axis does not matter.
    """
    a = np.asarray(axis, dtype=float)
    # The shapes are symmetric end to end: pointing the axis up keeps the angles small.
    a = a / np.linalg.norm(a) * (1.0 if a[2] >= 0.0 else -1.0)
    roll = -np.arcsin(np.clip(a[1], -1.0, 1.0))
    pitch = np.arctan2(a[0], a[2])
    return _rounded((roll, pitch, 0.0))


def capsule_from_fit(name: str, fit: Mapping) -> Primitive:
    """The yaml ``capsule_fit`` (centre, axis, radius, cylinder length) as a Drake capsule."""
    shape = Capsule(radius=float(fit["radius"]), length=float(fit["length"]))
    return Primitive(name, shape, _rounded(fit["center"]), rpy_aligning_z(fit["axis"]))


def box_from_aabb(name: str, lo: Sequence[float], hi: Sequence[float]) -> Primitive:
    """The axis-aligned box spanning ``lo`` to ``hi``."""
    lo, hi = np.asarray(lo, dtype=float), np.asarray(hi, dtype=float)
    return Primitive(name, Box(_rounded(hi - lo)), _rounded((lo + hi) / 2.0))


def cylinder_from_aabb(name: str, lo: Sequence[float], hi: Sequence[float]) -> Primitive:
    """The z-axis cylinder spanning the box's height, radius the larger half-width in x and y."""
    lo, hi = np.asarray(lo, dtype=float), np.asarray(hi, dtype=float)
    radius, length = _rounded((np.max(hi[:2] - lo[:2]) / 2.0, hi[2] - lo[2]))
    return Primitive(name, Cylinder(radius, length), _rounded((lo + hi) / 2.0))


def fixed_transform(joints: Iterable[Mapping], ancestor: str, link: str) -> np.ndarray:
    """The 4x4 pose of ``link`` in ``ancestor``, through a chain of fixed joints."""
    by_child = {j["child"]: j for j in joints}
    pose = np.eye(4)
    while link != ancestor:
        joint = by_child.get(link)
        if joint is None or joint["type"] != "fixed":
            raise ValueError(f"{link!r} is not welded below {ancestor!r} by fixed joints")
        step = np.eye(4)
        step[:3, :3] = rotation_rpy(joint["origin_rpy"])
        step[:3, 3] = joint["origin_xyz"]
        pose = step @ pose
        link = joint["parent"]
    return pose


def aabb_in_frame(
    lo: Sequence[float], hi: Sequence[float], pose: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """The axis-aligned bounds, in another frame, of the box ``lo``-``hi`` posed by ``pose``."""
    corners = np.array(np.meshgrid(*zip(lo, hi, strict=True), indexing="ij")).reshape(3, -1)
    moved = pose[:3, :3] @ corners + pose[:3, 3:4]
    return moved.min(axis=1), moved.max(axis=1)


def load_params(name: str) -> dict:
    """The parsed yaml ``params/<name>``."""
    return yaml.safe_load((PARAMS / name).read_text())


# --------------------------------------------------------------------------------------------
# Kinova Gen3 + Robotiq 2F-85 (fixed open)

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


# --------------------------------------------------------------------------------------------


def outputs() -> dict[Path, str]:
    """Every generated model file (Kinova and Mini Cheetah) and its text."""
    from hydroilqr.models import generate_mini_cheetah  # it builds on this module's writers

    arm, gripper = load_params(KINOVA_PARAMS), load_params(GRIPPER_PARAMS)
    return {KINOVA_OUTPUT: render(kinova_gen3_2f85(arm, gripper)),
            generate_mini_cheetah.OUTPUT: generate_mini_cheetah.text()}


def main(argv: list[str] | None = None) -> int:
    """Command-line entry point: writes (or with ``--check`` verifies) the generated URDFs."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "--check", action="store_true", help="only check that the committed files are up to date"
    )
    args = parser.parse_args(argv)
    stale = []
    for path, text in outputs().items():
        if args.check:
            if not path.is_file() or path.read_text() != text:
                stale.append(path)
            continue
        path.write_text(text)
        print(f"wrote {path}")
    for path in stale:
        print(f"{path} is out of date; rerun without --check", file=sys.stderr)
    return 1 if stale else 0


if __name__ == "__main__":
    sys.exit(main())
