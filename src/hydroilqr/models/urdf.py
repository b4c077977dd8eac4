"""The robot-agnostic URDF writer of the model generators: shapes, one helper per URDF element,
shape fitting to mesh summaries, and the parameter files' loader.

Each ``urdf_*`` helper appends one element to its parent and returns it, like ``ET.SubElement``;
:func:`render` gives the indented text. Used by :mod:`hydroilqr.models.generate_kinova` and
:mod:`hydroilqr.models.generate_mini_cheetah` (run both with ``python -m
hydroilqr.models.generate``); needs PyYAML, which the library itself never does.
"""

from __future__ import annotations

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
