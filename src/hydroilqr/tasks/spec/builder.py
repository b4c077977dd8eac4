"""The plant a spec's ``[model]`` and ``[contact]`` tables describe: the model files, welds,
added actuators and bodies, contact properties, ground and gravity (:class:`ModelFileBuilder`)."""

from __future__ import annotations

import logging
import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from pydrake.math import RigidTransform, RollPitchYaw
from pydrake.multibody.parsing import Parser
from pydrake.multibody.tree import BodyIndex

from hydroilqr.core.errors import InputError, as_vector, one_line
from hydroilqr.model.contact import (
    ContactProperties,
    add_hydroelastic_properties,
    add_primitive_body,
    primitive_shape,
)
from hydroilqr.model.meshes import prepare_model_file
from hydroilqr.model.selection import (
    exclude_pairs,
    exclude_within,
    remove_from_contact,
    srdf_disabled_pairs,
)
from hydroilqr.models.ground import add_ground
from hydroilqr.tasks.spec.actuators import add_actuators, file_effort_limits, movable_joints
from hydroilqr.tasks.spec.parse import (
    ACTUATOR_KEYS,
    BODY_KEYS,
    GROUND_KEYS,
    WELD_KEYS,
    ActuatorSpec,
    BodySpec,
    ContactProxy,
    ContactSpec,
    GroundSpec,
    Weld,
    _number,
    _string,
    _table,
    _tables,
    contact_from_spec,
    is_glob,
    match_names,
)

_logger = logging.getLogger("hydroilqr")


@dataclass(frozen=True)
class ModelFileBuilder:
    """Parses model files into the plant, welds frames, adds actuators, extra bodies, contact
    properties and selection, an optional ground and gravity (picklable).

    ``files`` and ``srdf`` are paths or ``package://`` URLs (resolved through
    ``package_paths``).
    """

    files: tuple[str, ...]
    welds: tuple[Weld, ...] = ()
    ground: GroundSpec | None = None
    package_paths: tuple[tuple[str | None, str], ...] = ()
    bodies: tuple[BodySpec, ...] = ()
    actuators: tuple[ActuatorSpec, ...] = ()
    contact: ContactSpec | None = None
    gravity: tuple[float, float, float] | None = None
    srdf: tuple[str, ...] = ()

    def __call__(self, plant, scene_graph) -> None:
        parser = Parser(plant)
        package_map = parser.package_map()
        add_packages(package_map, self.package_paths)
        renderer = scene_graph.RendererCount() > 0  # snapshots: visuals VTK can read
        files = [_resolve_file(f, package_map, "model file") for f in self.files]
        drake_log = logging.getLogger("drake")
        for path in files:
            rename = None
            try:
                prepared = prepare_model_file(path, package_map, renderer=renderer)
                # A converted copy keeps the file's lines; Drake's messages name the user's file.
                rename = _RenamedFile(prepared, str(path))
                drake_log.addFilter(rename)
                parser.AddModels(prepared)
            except (RuntimeError, InputError) as exc:
                text = one_line(exc) if rename is None else rename.text(one_line(exc))
                if "package_paths" not in text:
                    text += self._package_hint(text)
                raise InputError(text if text.startswith(path.name) else f"{path.name}: {text}"
                                 ) from exc
            finally:
                if rename is not None:
                    drake_log.removeFilter(rename)
        for weld in self.welds:
            if not plant.HasFrameNamed(weld.frame):
                raise InputError(f"weld frame {weld.frame!r} is not in the model")
            _check_weld(plant, weld.frame)
            pose = RigidTransform(RollPitchYaw(weld.rpy), np.asarray(weld.xyz, dtype=float))
            plant.WeldFrames(plant.world_frame(), plant.GetFrameByName(weld.frame), pose)
        add_actuators(plant, self.actuators, file_effort_limits(files))
        if plant.num_actuators() == 0:
            joints = [j.name() for j in movable_joints(plant)]
            raise InputError("the model has no actuated joints (no <transmission> elements); "
                             "actuate some with [[model.actuators]] joint = NAME, one of: "
                             f"{', '.join(joints) or '(none: the model has no movable joints)'}")
        for body in self.bodies:
            pose = RigidTransform(RollPitchYaw(body.rpy), np.asarray(body.xyz, dtype=float))
            add_primitive_body(plant, body.name, primitive_shape(body.shape, body.size), pose,
                               body.contact, body.mass)
        self._contact(plant, scene_graph, package_map)
        if self.ground is not None:
            g = self.ground
            add_ground(plant, g.modulus, g.dissipation, g.mu_dynamic, g.mu_static, g.shape,
                       scene_graph, z=g.z)
        if self.gravity is not None:
            plant.mutable_gravity_field().set_gravity_vector(np.asarray(self.gravity))

    def _package_hint(self, message: str) -> str:
        """What to add to [model] package_paths for an unknown package in ``message``."""
        match = re.search(r"unknown package '([^']+)'", message)
        if match is None:
            return ""
        name = match.group(1)
        for given, folder in self.package_paths:
            xml = Path(folder) / "package.xml"
            if given is not None and given != name and xml.is_file() and (
                    _package_xml_name(xml) == name):
                return (f"; package_paths names {folder} {given!r}, but the URIs (and its "
                        f"package.xml) say {name!r}")
        return "; add it to [model] package_paths"

    def _contact(self, plant, scene_graph, package_map) -> None:
        """Contact selection and properties: bodies out of contact first (they get none)."""
        c = self.contact
        if c is not None:
            names = [plant.get_body(BodyIndex(i)).name() for i in range(1, plant.num_bodies())]
            chosen = c.resolve(names)
            for name, entry in chosen.items():
                if entry.material is None or entry.proxy is not None:
                    remove_from_contact(plant, scene_graph, name)
                if entry.proxy is not None:
                    _add_proxy(plant, name, entry.proxy, entry.material)
            materials = {n: e.material for n, e in chosen.items() if e.material is not None}
            add_hydroelastic_properties(plant, scene_graph, c.default, materials,
                                        marker_size=c.marker_size)
            for group in c.exclude:
                bodies = [n for p in group for n in match_names(p, names,
                                                                "[[contact.exclude]] body")]
                exclude_within(plant, scene_graph, list(dict.fromkeys(bodies)))
        for srdf in self.srdf:
            path = _resolve_file(srdf, package_map, "SRDF file")
            exclude_pairs(plant, scene_graph, srdf_disabled_pairs(path),
                          f"[model] srdf {path.name}")


def _add_proxy(plant, name: str, proxy: ContactProxy, material: ContactProperties) -> None:
    """Registers ``proxy`` as body ``name``'s collision geometry, with ``material``."""
    body = plant.GetBodyByName(name)
    shape = primitive_shape(proxy.shape, list(proxy.size))
    pose = RigidTransform(RollPitchYaw(proxy.rpy), np.asarray(proxy.xyz, dtype=float))
    plant.RegisterCollisionGeometry(body, pose, shape, f"{name}_contact_proxy",
                                    material.proximity_properties(shape))


def _resolve_file(name: str, package_map, kind: str) -> Path:
    """A model or SRDF file: a path, or a ``package://`` URL resolved by ``package_map``."""
    if name.startswith("package://"):
        package = name.removeprefix("package://").split("/", 1)[0]
        if not package_map.Contains(package):
            raise InputError(f"{kind} {name!r}: unknown package {package!r}; add it to [model] "
                             "package_paths")
        try:
            path = Path(package_map.ResolveUrl(name))
        except RuntimeError as exc:
            raise InputError(f"{kind} {name!r}: {one_line(exc, 150)}") from exc
    else:
        path = Path(name)
    if not path.is_file():
        raise InputError(f"{kind} not found: {path}")
    return path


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
    # An extra body takes its material from its own table or an exact-name [[contact.bodies]].
    overrides = {} if contact_spec is None else {
        e.pattern: e.material for e in contact_spec.bodies
        if e.material is not None and e.proxy is None and not is_glob(e.pattern)}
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
        if effort is not None:
            effort = _number("[[model.actuators]] effort", effort)
            if not effort > 0:
                raise InputError(f"[[model.actuators]] effort must be > 0, got {effort!r}")
        name = item.get("name")
        actuators.append(ActuatorSpec(_string("[[model.actuators]] joint", item["joint"]), effort,
                                      None if name is None else _string("actuator name", name)))
    gravity = model.get("gravity")
    if gravity is not None:
        gravity = tuple(as_vector("[model] gravity", gravity, 3))
    return ModelFileBuilder(tuple(model["files"]), tuple(welds), ground, packages,
                            tuple(bodies), tuple(actuators), contact_spec, gravity,
                            tuple(model.get("srdf", ())))


def add_packages(package_map, package_paths) -> None:
    """Adds ``(name, directory)`` pairs to a Drake PackageMap; they win over every package it
    knows already, Drake's built-in ones (``drake``, ``drake_models``) included.

    ``name`` None: the name is read from the directory's ``package.xml``. A directory whose
    ``package.xml`` declares another name than the one given is used under the given name (one
    INFO line): vendors' URIs and package.xml files disagree (example-robot-data's URIs say
    ``example-robot-data``, its package.xml ``example_robot_descriptions``).
    """
    given: dict[str, Path] = {}
    for name, directory in package_paths:
        folder = Path(directory)
        if not folder.is_dir():
            raise InputError(f"package directory not found: {folder}")
        xml = folder / "package.xml"
        declared = _package_xml_name(xml) if xml.is_file() else None
        if name is None:
            if declared is None:
                raise InputError(f"{folder} has no package.xml; name the package: "
                                 "package_paths = { NAME = \"DIR\" }")
            name = declared
        elif declared is not None and declared != name:
            _logger.info("package %r: %s's package.xml says %r; used as %r, the name "
                         "package_paths gives it", name, folder, declared, name)
        if name in given:
            if given[name].resolve() == folder.resolve():
                continue
            raise InputError(f"package {name!r} is given twice, at {given[name]} and {folder}")
        given[name] = folder
        if package_map.Contains(name):
            # Not GetPath: for a remote package (drake_models) it would start a download.
            package_map.Remove(name)
        package_map.Add(name, str(folder))


def _package_xml_name(xml: Path) -> str | None:
    import xml.etree.ElementTree as ET

    try:
        node = ET.parse(xml).getroot().find("name")
    except ET.ParseError as exc:
        raise InputError(f"{xml}: {exc}") from exc
    return None if node is None or not node.text else node.text.strip()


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
