"""The plant a spec's ``[model]`` and ``[contact]`` tables describe: the model files, welds,
added actuators and bodies, contact properties, ground and gravity (:class:`ModelFileBuilder`)."""

from __future__ import annotations

import logging
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from pydrake.math import RigidTransform, RollPitchYaw
from pydrake.multibody.parsing import Parser
from pydrake.multibody.tree import JointIndex

from hydroilqr.core.errors import InputError, as_vector, one_line
from hydroilqr.model.contact import (
    ContactProperties,
    add_hydroelastic_properties,
    add_primitive_body,
    primitive_shape,
)
from hydroilqr.model.meshes import prepare_model_file
from hydroilqr.models.ground import add_ground
from hydroilqr.tasks.spec.parse import (
    ACTUATOR_KEYS,
    BODY_KEYS,
    GROUND_KEYS,
    WELD_KEYS,
    ActuatorSpec,
    BodySpec,
    ContactSpec,
    GroundSpec,
    Weld,
    _number,
    _string,
    _table,
    _tables,
    contact_from_spec,
)


@dataclass(frozen=True)
class ModelFileBuilder:
    """Parses model files into the plant, welds frames, adds actuators, extra bodies, contact
    properties, an optional ground and gravity (picklable)."""

    files: tuple[str, ...]
    welds: tuple[Weld, ...] = ()
    ground: GroundSpec | None = None
    package_paths: tuple[tuple[str | None, str], ...] = ()
    bodies: tuple[BodySpec, ...] = ()
    actuators: tuple[ActuatorSpec, ...] = ()
    contact: ContactSpec | None = None
    gravity: tuple[float, float, float] | None = None

    def __call__(self, plant, scene_graph) -> None:
        parser = Parser(plant)
        add_packages(parser.package_map(), self.package_paths)
        for path in self.files:
            if not Path(path).is_file():
                raise InputError(f"model file not found: {path}")
            prepared = prepare_model_file(path, parser.package_map())
            # A converted copy keeps the file's lines; Drake's messages name the user's file.
            rename = _RenamedFile(prepared, str(path))
            drake_log = logging.getLogger("drake")
            drake_log.addFilter(rename)
            try:
                parser.AddModels(prepared)
            except RuntimeError as exc:
                hint = ("; add it to [model] package_paths" if "unknown package" in str(exc)
                        else "")
                raise InputError(f"{Path(path).name}: {rename.text(one_line(exc))}{hint}") from exc
            finally:
                drake_log.removeFilter(rename)
        for weld in self.welds:
            if not plant.HasFrameNamed(weld.frame):
                raise InputError(f"weld frame {weld.frame!r} is not in the model")
            _check_weld(plant, weld.frame)
            pose = RigidTransform(RollPitchYaw(weld.rpy), np.asarray(weld.xyz, dtype=float))
            plant.WeldFrames(plant.world_frame(), plant.GetFrameByName(weld.frame), pose)
        for i, actuator in enumerate(self.actuators):
            if any(a.joint == actuator.joint for a in self.actuators[:i]):
                raise InputError(f"[[model.actuators]] names joint {actuator.joint!r} twice")
            _add_actuator(plant, actuator)
        if plant.num_actuators() == 0:
            joints = [j.name() for j in _movable_joints(plant)]
            raise InputError("the model has no actuated joints (no <transmission> elements); "
                             "actuate some with [[model.actuators]] joint = NAME, one of: "
                             f"{', '.join(joints) or '(none: the model has no movable joints)'}")
        for body in self.bodies:
            pose = RigidTransform(RollPitchYaw(body.rpy), np.asarray(body.xyz, dtype=float))
            add_primitive_body(plant, body.name, primitive_shape(body.shape, body.size), pose,
                               body.contact, body.mass)
        if self.contact is not None:
            c = self.contact
            add_hydroelastic_properties(plant, scene_graph, c.default, dict(c.bodies),
                                        marker_size=c.marker_size)
        if self.ground is not None:
            g = self.ground
            add_ground(plant, g.modulus, g.dissipation, g.mu_dynamic, g.mu_static, g.shape,
                       scene_graph, z=g.z)
        if self.gravity is not None:
            plant.mutable_gravity_field().set_gravity_vector(np.asarray(self.gravity))


class _RenamedFile(logging.Filter):
    """Shows ``copy`` (a converted model file in the cache) as ``original`` in log records."""

    def __init__(self, copy: str, original: str) -> None:
        super().__init__()
        self.copy, self.original = copy, original

    def text(self, message: str) -> str:
        return message.replace(self.copy, self.original) if self.copy != self.original else message

    def filter(self, record: logging.LogRecord) -> bool:
        message = record.getMessage()
        if self.copy != self.original and self.copy in message:
            record.msg, record.args = self.text(message), ()
        return True


def builder_from_spec(model: dict, contact: dict | None = None) -> ModelFileBuilder:
    """The builder described by a spec's ``[model]`` and ``[contact]`` tables."""
    welds = []
    if not isinstance(model.get("welds", []), list):
        raise InputError("[model] welds must be a list of tables like { frame = \"base\" }")
    for item in model.get("welds", []):
        _table(item, "model.welds", WELD_KEYS)
        if not isinstance(item.get("frame"), str):
            raise InputError("every [model] weld needs a frame name (a string)")
        welds.append(Weld(item["frame"], tuple(as_vector("weld xyz", item.get("xyz", [0] * 3), 3)),
                          tuple(as_vector("weld rpy", item.get("rpy", [0] * 3), 3))))
    ground = model.get("ground")
    if ground is not None:
        ground = dict(_table(ground, "model.ground", GROUND_KEYS))
        if "z" in ground:
            ground["z"] = _number("[model] ground z", ground["z"])
        ground = GroundSpec(**ground)
    packages = model.get("package_paths", {})
    packages = (tuple((None, d) for d in packages) if isinstance(packages, list)
                else tuple(packages.items()))
    contact_spec = contact_from_spec(contact)
    base = contact_spec.default if contact_spec is not None else ContactProperties()
    overrides = dict(contact_spec.bodies) if contact_spec is not None else {}
    bodies = []
    for item in _tables(model.get("bodies", []), "model.bodies", BODY_KEYS):
        for key in ("name", "shape", "size"):
            if key not in item:
                raise InputError(f"every [[model.bodies]] entry needs {key}")
        name = _string("[[model.bodies]] name", item["name"])
        where = f"[[model.bodies]] {name!r}"
        own = item.get("contact", {})
        if not isinstance(own, dict):
            raise InputError(f"{where} contact must be a table")
        material = overrides.pop(name, base).with_changes(own, f"{where} contact")
        mass = item.get("mass")
        bodies.append(BodySpec(
            name, _string(f"{where} shape", item["shape"]),
            tuple(float(v) for v in as_vector(f"{where} size", item["size"])),
            tuple(as_vector(f"{where} xyz", item.get("xyz", [0] * 3), 3)),
            tuple(as_vector(f"{where} rpy", item.get("rpy", [0] * 3), 3)),
            None if mass is None else _number(f"{where} mass", mass), material))
        try:  # checks shape and size now, naming the body
            primitive_shape(bodies[-1].shape, list(bodies[-1].size))
        except InputError as exc:
            raise InputError(f"{where}: {exc}") from exc
    actuators = []
    for item in _tables(model.get("actuators", []), "model.actuators", ACTUATOR_KEYS):
        if "joint" not in item:
            raise InputError("every [[model.actuators]] entry needs a joint")
        effort = item.get("effort")
        effort = float("inf") if effort is None else _number("[[model.actuators]] effort", effort)
        if not effort > 0:
            raise InputError(f"[[model.actuators]] effort must be > 0, got {effort!r}")
        name = item.get("name")
        actuators.append(ActuatorSpec(_string("[[model.actuators]] joint", item["joint"]), effort,
                                      None if name is None else _string("actuator name", name)))
    gravity = model.get("gravity")
    if gravity is not None:
        gravity = tuple(as_vector("[model] gravity", gravity, 3))
    return ModelFileBuilder(tuple(model["files"]), tuple(welds), ground, packages,
                            tuple(bodies), tuple(actuators), contact_spec, gravity)


def add_packages(package_map, package_paths) -> None:
    """Adds ``(name, directory)`` pairs to a Drake PackageMap; a directory's ``package.xml``, if
    any, must carry the same name (``name`` None: the name is read from it)."""
    for name, directory in package_paths:
        folder = Path(directory)
        if not folder.is_dir():
            raise InputError(f"package directory not found: {folder}")
        xml = folder / "package.xml"
        if name is None:
            if not xml.is_file():
                raise InputError(f"{folder} has no package.xml; name the package: "
                                 "package_paths = { NAME = \"DIR\" }")
            try:
                package_map.AddPackageXml(str(xml))
            except RuntimeError as exc:
                raise InputError(f"{xml}: {one_line(exc, 150)}") from exc
            continue
        if xml.is_file():
            declared = _package_xml_name(xml)
            if declared is not None and declared != name:
                raise InputError(f"package_paths names {folder} {name!r} but its package.xml "
                                 f"says {declared!r}; use that name")
        if package_map.Contains(name):
            if Path(package_map.GetPath(name)).resolve() == folder.resolve():
                continue
            raise InputError(f"package {name!r} is given twice, at {package_map.GetPath(name)} "
                             f"and {folder}")
        package_map.Add(name, str(folder))


def _package_xml_name(xml: Path) -> str | None:
    import xml.etree.ElementTree as ET

    try:
        node = ET.parse(xml).getroot().find("name")
    except ET.ParseError as exc:
        raise InputError(f"{xml}: {exc}") from exc
    return None if node is None or not node.text else node.text.strip()


def _movable_joints(plant) -> list:
    joints = [plant.get_joint(JointIndex(i)) for i in range(plant.num_joints())]
    return [j for j in joints if j.num_velocities() > 0 and j.type_name() != "quaternion_floating"]


def _check_weld(plant, frame: str) -> None:
    """A weld of ``frame`` to the world must not repeat a joint of the files or close a loop
    (Drake's own errors name its internal graph, or only come at Finalize)."""
    body = plant.GetFrameByName(frame).body()
    world = plant.world_body()
    if body.index() == world.index():
        raise InputError(f"weld frame {frame!r} is on the world body already")
    links: dict = {}
    for index in plant.GetJointIndices():
        joint = plant.get_joint(index)
        a, b = joint.parent_body().index(), joint.child_body().index()
        if {a, b} == {world.index(), body.index()}:
            raise InputError(f"weld frame {frame!r}: the model file already joins body "
                             f"{body.name()!r} to the world (joint {joint.name()!r}); remove "
                             "the weld from [model] welds")
        links.setdefault(a, []).append((b, joint.name()))
        links.setdefault(b, []).append((a, joint.name()))
    seen, stack = {body.index()}, [(body.index(), [])]
    while stack:  # is the world already reachable from the body through joints?
        current, path = stack.pop()
        for other, name in links.get(current, []):
            if other == world.index():
                raise InputError(f"weld frame {frame!r} would close a loop: body "
                                 f"{body.name()!r} is already attached to the world through "
                                 f"joint(s) {', '.join(repr(n) for n in [*path, name])}; "
                                 "weld a frame of a body nothing attaches to the world")
            if other not in seen:
                seen.add(other)
                stack.append((other, [*path, name]))


def _add_actuator(plant, actuator: ActuatorSpec) -> None:
    names = [j.name() for j in _movable_joints(plant)]
    if not plant.HasJointNamed(actuator.joint):
        raise InputError(f"[[model.actuators]] joint {actuator.joint!r} is not in the model; "
                         f"joints: {', '.join(names)}")
    try:
        joint = plant.GetJointByName(actuator.joint)
    except RuntimeError as exc:
        raise InputError(f"[[model.actuators]] joint {actuator.joint!r}: {one_line(exc)}") from exc
    if joint.num_velocities() != 1:
        raise InputError(f"[[model.actuators]] joint {actuator.joint!r} has "
                         f"{joint.num_velocities()} degrees of freedom; only 1-dof joints "
                         "(revolute, prismatic) can be actuated")
    for index in plant.GetJointActuatorIndices():
        if plant.get_joint_actuator(index).joint().index() == joint.index():
            raise InputError(f"joint {actuator.joint!r} is already actuated by the model file")
    plant.AddJointActuator(actuator.name or f"{actuator.joint}_actuator", joint, actuator.effort)
