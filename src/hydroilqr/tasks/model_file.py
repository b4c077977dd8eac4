"""Your own robot from the command line: a URDF/SDF scene, a quadratic cost and a start state in a
TOML problem file (``hydroilqr solve model --spec problem.toml``).

The full format, with every key, type and default, is in ``docs/own_robot.md``. Contact is strict
hydroelastic (an unsupported pair is an error, never a silent point contact): geometries the model
files leave without hydroelastic properties get them from ``[contact]``.
``hydroilqr solve model --spec F --describe`` prints the state and input layout to fill the
arrays in. Paths are relative to the spec file::

    [model]
    files = ["arm.urdf"]                 # parsed in order into one plant
    package_paths = { my_arm = "arm" }   # package:// names -> directories (or a list of dirs)
    welds = [{ frame = "base_link" }]    # optional: frames welded to the world (xyz, rpy in m/rad)
    time_step = 0.01
    gravity = [0, 0, -9.81]
    ground = { shape = "box", z = 0.0, modulus = 5e6, dissipation = 0.0, mu_dynamic = 0.5,
               mu_static = 0.6 }
    [[model.bodies]]                     # extra primitives: no mass = welded, mass = free
    name = "box"
    shape = "box"                        # box (x, y, z) | sphere (r) | cylinder (r, length)
    size = [0.1, 0.1, 0.1]
    xyz = [0.5, 0, 0.05]
    mass = 0.5
    contact = { compliance = "compliant", modulus = 1e5 }
    [[model.actuators]]                  # joints the files leave unactuated
    joint = "shoulder"
    effort = 20.0

    [contact]                            # geometries of the files without hydroelastic tags
    compliance = "rigid"
    [[contact.bodies]]
    body = "finger"
    compliance = "compliant"
    modulus = 1e6

    [problem]
    horizon = 50                          # steps; N + 1 knots
    x0 = [...]                            # nx = nq + nv, Drake's order (quaternions w first)
    x_nom = [...]                         # default x0
    Q = [...]                             # ndx diagonal (or ndx x ndx); running terms times dt
    R = 0.01                              # scalar, nu diagonal or nu x nu; times dt
    Qf = [...]                            # ndx diagonal (or matrix)
    u_nom = "gravity"                     # optional: "zero" (default), "gravity" or nu values
    initial_guess = "gravity"             # "zero" (default), "gravity", nu values held, or N x nu
    torque_limits = true                  # the model's effort limits as input bounds

    [[cost.frame]]                        # optional, repeatable: task-space terms on a frame
    frame = "end_effector_link"           # a frame (or body) name; "model::frame" if ambiguous
    point = [0.0, 0.0, 0.1]               # P in the frame (m), default the frame's origin
    target = [0.5, 0.2, 0.4]              # p_WP's target (m), or N + 1 of them (knots 0..N)
    weight = 10.0                         # running 0.5 w |p_WP - target|^2, times dt (default 0)
    terminal_weight = 1000.0              # the same at knot N (default 0)
    rotation_target = [0.0, 3.1416, 0.0]  # 3 numbers: roll-pitch-yaw (rad); 4: quaternion wxyz
    rotation_weight = 0.0                 # running 0.5 w |log(R_target' R_WF)|^2, times dt
    terminal_rotation_weight = 10.0       # the same at knot N
    name = "tool"                         # label in results (default the frame name)

``gravity`` is the actuation that cancels gravity at x0 (B' times the gravity torque), a holding
torque for fixed-base arms; floating-base robots need contact forces, see ``statics.py``.
"""

from __future__ import annotations

import argparse
import json
import tomllib
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from pydrake.math import RigidTransform, RollPitchYaw
from pydrake.multibody.parsing import Parser
from pydrake.multibody.tree import JointIndex

from hydroilqr.core.errors import InputError, as_array, as_vector, check_choice, one_line
from hydroilqr.costs.base import CostSum, RunningCost, TerminalCost, TerminalCostSum
from hydroilqr.costs.frame import (
    FrameOrientationTerm,
    FramePositionTerm,
    frame_names,
    rpy_quaternion,
)
from hydroilqr.costs.quadratic import QuadraticRunningCost, QuadraticTerminalCost, StateTerm
from hydroilqr.model.contact import (
    MARKER_SIZE,
    ContactProperties,
    add_hydroelastic_properties,
    add_primitive_body,
    primitive_shape,
)
from hydroilqr.model.dynamics import DrakeDynamics, DynamicsConfig
from hydroilqr.model.meshes import prepare_model_file
from hydroilqr.model.statics import gravity_compensation_input
from hydroilqr.models.ground import GROUND_SHAPES, add_ground
from hydroilqr.problem import Problem
from hydroilqr.tasks.base import Example

TOP_KEYS = ("model", "contact", "problem", "cost")
MODEL_KEYS = ("files", "package_paths", "welds", "time_step", "gravity", "ground", "bodies",
              "actuators")
PROBLEM_KEYS = ("horizon", "x0", "x_nom", "Q", "R", "Qf", "u_nom", "initial_guess",
                "torque_limits")
GROUND_KEYS = ("shape", "z", "modulus", "dissipation", "mu_dynamic", "mu_static")
WELD_KEYS = ("frame", "xyz", "rpy")
BODY_KEYS = ("name", "shape", "size", "xyz", "rpy", "mass", "contact")
ACTUATOR_KEYS = ("joint", "effort", "name")
CONTACT_KEYS = (*ContactProperties.keys(), "marker_size", "bodies")
FRAME_COST_KEYS = ("frame", "point", "target", "weight", "terminal_weight", "rotation_target",
                   "rotation_weight", "terminal_rotation_weight", "name")


@dataclass(frozen=True)
class Weld:
    """A model frame welded to the world at ``xyz`` (m) with roll-pitch-yaw ``rpy`` (rad)."""

    frame: str
    xyz: tuple[float, float, float] = (0.0, 0.0, 0.0)
    rpy: tuple[float, float, float] = (0.0, 0.0, 0.0)


@dataclass(frozen=True)
class GroundSpec:
    """A compliant ground with its top face at height ``z`` (see :mod:`hydroilqr.models.ground`)."""

    shape: str = "box"
    modulus: float = 5e6
    dissipation: float = 0.0
    mu_dynamic: float = 0.5
    mu_static: float = 0.6
    z: float = 0.0

    def __post_init__(self) -> None:
        if not isinstance(self.shape, str):
            raise InputError(f"ground shape must be a string, got {self.shape!r}")
        check_choice("ground shape", self.shape, GROUND_SHAPES)
        for name, low, strict in (("modulus", 0.0, True), ("dissipation", 0.0, False),
                                  ("mu_dynamic", 0.0, False), ("mu_static", 0.0, False)):
            value = getattr(self, name)
            ok = isinstance(value, int | float) and not isinstance(value, bool)
            if not (ok and np.isfinite(value) and (value > low if strict else value >= low)):
                raise InputError(f"[model] ground {name} must be a finite number "
                                 f"{'>' if strict else '>='} {low:g}, got {value!r}")


@dataclass(frozen=True)
class BodySpec:
    """An extra primitive body: welded to the world at (xyz, rpy) or, with a mass, free there.

    Attributes:
        name: Body (and model instance) name.
        shape: ``box``, ``sphere`` or ``cylinder``.
        size: Box edge lengths (x, y, z), sphere radius (r,), cylinder (r, length along z), m.
        xyz, rpy: World pose (m, rad); a free body's default pose.
        mass: kg; ``None`` welds the body to the world.
        contact: Its hydroelastic material.
    """

    name: str
    shape: str
    size: tuple[float, ...]
    xyz: tuple[float, float, float] = (0.0, 0.0, 0.0)
    rpy: tuple[float, float, float] = (0.0, 0.0, 0.0)
    mass: float | None = None
    contact: ContactProperties = field(default_factory=ContactProperties)


@dataclass(frozen=True)
class ActuatorSpec:
    """An actuator on a joint the model files leave unactuated (effort limit in N m or N)."""

    joint: str
    effort: float = float("inf")
    name: str | None = None


@dataclass(frozen=True)
class ContactSpec:
    """Hydroelastic properties for the model files' bare collision geometry (``[contact]``)."""

    default: ContactProperties = field(default_factory=ContactProperties)
    bodies: tuple[tuple[str, ContactProperties], ...] = ()
    marker_size: float = MARKER_SIZE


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
            try:
                parser.AddModels(prepared)
            except RuntimeError as exc:
                hint = ("; add it to [model] package_paths" if "unknown package" in str(exc)
                        else "")
                raise InputError(f"{Path(path).name}: {one_line(exc)}{hint}") from exc
        for weld in self.welds:
            if not plant.HasFrameNamed(weld.frame):
                raise InputError(f"weld frame {weld.frame!r} is not in the model")
            pose = RigidTransform(RollPitchYaw(weld.rpy), np.asarray(weld.xyz, dtype=float))
            plant.WeldFrames(plant.world_frame(), plant.GetFrameByName(weld.frame), pose)
        for actuator in self.actuators:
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


def _table(data: dict, name: str, keys: tuple[str, ...]) -> dict:
    if not isinstance(data, dict):
        raise InputError(f"[{name}] must be a table")
    unknown = sorted(set(data) - set(keys))
    if unknown:
        raise InputError(f"unknown key {unknown[0]!r} in [{name}]; known: {', '.join(keys)}")
    return data


def _tables(data, name: str, keys: tuple[str, ...]) -> list[dict]:
    """An array of tables (``[[name]]``), each checked for unknown keys."""
    if not isinstance(data, list):
        raise InputError(f"[[{name}]] must be an array of tables")
    return [_table(item, name, keys) for item in data]


def read_spec(path: str | Path) -> dict:
    """The spec file as a dict with model paths made absolute (what result metadata stores)."""
    path = Path(path)
    if not path.is_file():
        raise InputError(f"problem spec not found: {path}")
    try:
        spec = tomllib.loads(path.read_bytes().decode("utf-8"))
    except UnicodeDecodeError as exc:
        raise InputError(f"{path} is not UTF-8 text (TOML must be): {exc.reason} at byte "
                         f"{exc.start}") from exc
    except tomllib.TOMLDecodeError as exc:
        raise InputError(f"{path}: {exc}") from exc
    _table(spec, "top level", TOP_KEYS)
    model = _table(spec.get("model", {}), "model", MODEL_KEYS)
    _table(spec.get("problem", {}), "problem", PROBLEM_KEYS)
    files = model.get("files")
    if not files or not isinstance(files, list) or not all(isinstance(f, str) for f in files):
        raise InputError("[model] files must be a non-empty list of URDF/SDF paths")
    model["files"] = [str((path.parent / f).resolve()) for f in files]
    packages = model.get("package_paths")
    if packages is not None:
        if isinstance(packages, list) and all(isinstance(d, str) for d in packages):
            model["package_paths"] = [str((path.parent / d).resolve()) for d in packages]
        elif isinstance(packages, dict) and all(isinstance(d, str) for d in packages.values()):
            model["package_paths"] = {name: str((path.parent / d).resolve())
                                      for name, d in packages.items()}
        else:
            raise InputError("[model] package_paths must map package names to directories "
                             "({ name = \"dir\" }) or list directories with a package.xml")
    return spec


def _string(name: str, value) -> str:
    if not isinstance(value, str) or not value:
        raise InputError(f"{name} must be a non-empty string, got {value!r}")
    return value


def _number(name: str, value) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float) or not np.isfinite(value):
        raise InputError(f"{name} must be a finite number, got {value!r}")
    return float(value)


def contact_from_spec(contact: dict | None) -> ContactSpec | None:
    """The ``[contact]`` table as a :class:`ContactSpec` (``None`` if absent)."""
    if contact is None:
        return None
    contact = dict(_table(contact, "contact", CONTACT_KEYS))
    overrides = _tables(contact.pop("bodies", []), "contact.bodies",
                        ("body", *ContactProperties.keys()))
    marker = contact.pop("marker_size", MARKER_SIZE)
    if isinstance(marker, bool) or not isinstance(marker, int | float) or not marker >= 0:
        raise InputError(f"[contact] marker_size must be a number >= 0 m, got {marker!r}")
    default = ContactProperties().with_changes(contact, "[contact]")
    bodies = []
    for item in overrides:
        item = dict(item)
        if "body" not in item:
            raise InputError("every [[contact.bodies]] entry needs a body")
        name = _string("[[contact.bodies]] body", item.pop("body"))
        if name in dict(bodies):
            raise InputError(f"[[contact.bodies]] names body {name!r} twice")
        bodies.append((name, default.with_changes(item, f"[[contact.bodies]] {name!r}")))
    return ContactSpec(default, tuple(bodies), float(marker))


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
            tuple(as_vector(f"{where} size", item["size"])),
            tuple(as_vector(f"{where} xyz", item.get("xyz", [0] * 3), 3)),
            tuple(as_vector(f"{where} rpy", item.get("rpy", [0] * 3), 3)),
            None if mass is None else _number(f"{where} mass", mass), material))
        primitive_shape(bodies[-1].shape, list(bodies[-1].size))  # checks shape and size now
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


def dynamics_from_spec(spec: dict, contact_approximation: str = "lagged",
                       effort_limits: bool = True) -> DrakeDynamics:
    """The system a spec's ``[model]`` table describes (``effort_limits``: see DynamicsConfig)."""
    model = spec["model"]
    time_step = _positive("[model] time_step", model.get("time_step", 0.01), float)
    return DrakeDynamics(builder_from_spec(model, spec.get("contact")),
                         DynamicsConfig(time_step, contact_approximation=contact_approximation,
                                        effort_limits=effort_limits))


def problem_from_spec(spec: dict, contact_approximation: str = "lagged",
                      horizon: int | None = None) -> tuple[Problem, np.ndarray]:
    """The problem and initial guess (N, nu) a spec describes."""
    prob = spec.get("problem", {})
    limits = prob.get("torque_limits", True)
    if not isinstance(limits, bool):  # a TOML string "false" would otherwise read as true
        raise InputError(f"[problem] torque_limits must be true or false, got {limits!r}")
    dynamics = dynamics_from_spec(spec, contact_approximation, effort_limits=limits)
    time_step = dynamics.time_step
    space, nu = dynamics.state_space, dynamics.nu
    n = _positive("horizon", horizon if horizon is not None else prob.get("horizon", 50), int)
    for key in ("x0", "Q", "Qf"):
        if key not in prob:
            raise InputError(f"[problem] needs {key} (see 'hydroilqr solve model --describe')")
    x0 = as_vector("x0", prob["x0"], space.nx)
    x_nom = as_vector("x_nom", prob.get("x_nom", x0), space.nx)

    def inputs(key: str, value) -> np.ndarray:
        if isinstance(value, str):
            check_choice(key, value, ("zero", "gravity"))
            if value == "gravity":
                return gravity_compensation_input(dynamics.plant, x0)
            return np.zeros(nu)
        return as_vector(key, value, nu)

    u_nom = inputs("u_nom", prob.get("u_nom", "zero"))
    guess = prob.get("initial_guess", "zero")
    # A string or nu numbers: held over the horizon; otherwise one row per step.
    held = isinstance(guess, str) or (isinstance(guess, list) and len(guess) == nu
                                      and not any(isinstance(g, list) for g in guess))
    us0 = (np.tile(inputs("initial_guess", guess), (n, 1)) if held
           else as_array("initial_guess", guess, (n, nu)))
    running = QuadraticRunningCost(space, nu, time_step * _weight(prob["Q"]),
                                   time_step * _weight(prob.get("R", 0.0)), x_nom, u_nom)
    terminal = QuadraticTerminalCost(space, _weight(prob["Qf"]), x_nom)
    running, terminal = add_frame_terms(spec.get("cost", {}), dynamics, n, running, terminal)
    bounds = {} if limits else {"u_lower": -np.inf, "u_upper": np.inf}
    problem = Problem(dynamics, x0, n, running, terminal, name="model",
                      metadata={"params": {"spec": spec, "horizon": n,
                                           "contact_approximation": contact_approximation}},
                      **bounds)
    return problem, np.clip(us0, problem.u_lower, problem.u_upper)


def add_frame_terms(cost: dict, dynamics: DrakeDynamics, horizon: int, running: RunningCost,
                    terminal: TerminalCost) -> tuple[RunningCost, TerminalCost]:
    """The costs with the spec's ``[[cost.frame]]`` terms added (unchanged if there are none).

    Running weights are multiplied by the time step, as Q and R are. Each entry gives a position
    term (if it has a ``target``) and an orientation term (if it has a ``rotation_target``), in the
    running and/or terminal cost as its weights say.
    """
    entries = _table(cost, "cost", ("frame",)).get("frame", [])
    if not isinstance(entries, list):
        raise InputError("[[cost.frame]] must be an array of tables")
    runs, ends = [], []
    for entry in entries:
        _table(entry, "cost.frame", FRAME_COST_KEYS)
        frame = entry.get("frame")
        if not isinstance(frame, str):
            raise InputError("every [[cost.frame]] needs a frame name")
        label = str(entry.get("name", frame))
        try:
            run, end = _frame_entry(entry, frame, label, dynamics, horizon)
        except InputError as exc:
            raise InputError(f"[[cost.frame]] {label}: {exc}") from exc
        runs.extend(run)
        ends.extend(end)
    return (CostSum(running, *runs) if runs else running,
            TerminalCostSum(terminal, *ends) if ends else terminal)


def _frame_entry(entry: dict, frame: str, label: str, dynamics: DrakeDynamics, horizon: int
                 ) -> tuple[list, list]:
    """The running and terminal terms of one ``[[cost.frame]]`` entry."""
    weights = {k: _nonnegative(k, entry.get(k, 0.0)) for k in
               ("weight", "terminal_weight", "rotation_weight", "terminal_rotation_weight")}
    if "target" not in entry and "rotation_target" not in entry:
        raise InputError("needs a target or a rotation_target")
    dt, run, end = dynamics.time_step, [], []
    if "target" in entry:
        try:
            target = np.asarray(entry["target"], dtype=float)
        except (TypeError, ValueError) as exc:
            raise InputError("target must be 3 numbers or a list of 3-vectors") from exc
        if target.ndim == 2 and len(target) != horizon + 1:
            raise InputError(f"a target per knot needs N + 1 = {horizon + 1} rows (knots 0..N), "
                             f"got {len(target)}")
        if weights["weight"] == weights["terminal_weight"] == 0.0:
            raise InputError("has a target but neither weight nor terminal_weight")
        point = entry.get("point", [0.0, 0.0, 0.0])
        name = f"{label}_position"
        if weights["weight"] > 0:
            run.append(FramePositionTerm(dynamics, frame, target, dt * weights["weight"], point,
                                         name))
        if weights["terminal_weight"] > 0:
            end.append(FramePositionTerm(dynamics, frame, target, weights["terminal_weight"],
                                         point, name))
    if "rotation_target" in entry:
        value = as_vector("rotation_target", entry["rotation_target"])
        if len(value) not in (3, 4):
            raise InputError("rotation_target must be roll-pitch-yaw (3 numbers, rad) or a "
                             f"quaternion wxyz (4), got {len(value)} numbers")
        if weights["rotation_weight"] == weights["terminal_rotation_weight"] == 0.0:
            raise InputError("has a rotation_target but neither rotation_weight nor "
                             "terminal_rotation_weight")
        quaternion = rpy_quaternion(value) if len(value) == 3 else value
        name = f"{label}_rotation"
        if weights["rotation_weight"] > 0:
            run.append(FrameOrientationTerm(dynamics, frame, quaternion,
                                            dt * weights["rotation_weight"], name))
        if weights["terminal_rotation_weight"] > 0:
            end.append(FrameOrientationTerm(dynamics, frame, quaternion,
                                            weights["terminal_rotation_weight"], name))
    return run, end


def terminal_errors(terminal: TerminalCost, x: np.ndarray) -> dict:
    """What the terminal cost weights, at ``x``: the state error over the weighted components of
    dx (``final_state_error``) and each frame term's error (m or rad, ``final_frame_errors``)."""
    out, frames = {}, {}
    for term in getattr(terminal, "terms", ()):
        if isinstance(term, StateTerm):
            weighted = np.any(term.W != 0.0, axis=0)
            if np.any(weighted):
                error = term.error(x, terminal.knot)[weighted]
                out["final_state_error"] = float(np.linalg.norm(error))
        elif isinstance(term, FramePositionTerm | FrameOrientationTerm):
            weighted = np.broadcast_to(term.weight, 3) != 0.0
            if np.any(weighted):
                r = term.residuals(x, terminal.knot)[0][weighted]
                frames[term.name] = float(np.linalg.norm(r))
    if frames:
        out["final_frame_errors"] = frames
    return out


def _nonnegative(name: str, value) -> float:
    value = _number(name, value)
    if value < 0:
        raise InputError(f"{name} must not be negative, got {value!r}")
    return value


def _positive(name: str, value, kind: type):
    """``value`` as a positive int or float (bools and strings are errors, not numbers)."""
    ok = isinstance(value, int | float) and not isinstance(value, bool)
    if kind is int:
        ok = ok and float(value).is_integer()
    if not ok or not np.isfinite(value) or value <= 0:
        raise InputError(f"{name} must be a positive {kind.__name__}, got {value!r}")
    return kind(value)


def _weight(value):
    """A weight as given (scalar, diagonal list or matrix), checked later by the cost."""
    try:
        return np.asarray(value, dtype=float)
    except (TypeError, ValueError) as exc:
        raise InputError(f"a weight must be numbers, got {value!r}") from exc


def describe(dynamics: DrakeDynamics) -> dict:
    """The layout a spec's arrays follow: sizes and names of positions, velocities, inputs, and
    the frames a ``[[cost.frame]]`` can name."""
    info = dynamics.describe()
    space = dynamics.state_space
    return {"nx": space.nx, "ndx": space.ndx, "nu": dynamics.nu,
            "x = [q; v], q": info["position_names"], "v": info["velocity_names"],
            "inputs": info["actuator_names"],
            "tangent dx": "q with each quaternion replaced by a rotation vector (3), then v",
            "effort_limits": dynamics.u_upper.tolist(),
            "frames": frame_names(dynamics.plant)}  # for [[cost.frame]]


class ModelFileExample(Example):
    """CLI adapter: ``hydroilqr solve model --spec problem.toml``."""

    name = "model"
    description = "your own URDF/SDF scene, quadratic cost and start state from a TOML file"

    def add_arguments(self, parser: argparse.ArgumentParser) -> None:
        parser.add_argument("--spec", type=Path, required=True,
                            help="TOML problem file (format: docs/own_robot.md)")
        parser.add_argument("--horizon", type=int, default=None,
                            help="steps (overrides the spec's horizon)")
        parser.add_argument("--describe", action="store_true",
                            help="print the model's state and input layout and exit")

    def build(self, args: argparse.Namespace) -> tuple[Problem, np.ndarray]:
        spec = read_spec(args.spec)
        if args.describe:
            dynamics = dynamics_from_spec(spec, args.contact_approximation)
            print(json.dumps(describe(dynamics), indent=1))
            raise SystemExit(0)
        return problem_from_spec(spec, args.contact_approximation, args.horizon)

    def rebuild(self, params: dict) -> Problem:
        return problem_from_spec(params["spec"], params["contact_approximation"],
                                 params["horizon"])[0]

    def tracked_point(self, problem: Problem, xs: np.ndarray) -> np.ndarray | None:
        """The path of the first frame point the costs position (terminal cost first)."""
        for cost in (problem.terminal_cost, problem.running_cost):
            for term in getattr(cost, "terms", ()):
                if isinstance(term, FramePositionTerm):
                    return term.kinematics(xs)[0]
        return None

    def summarize(self, problem: Problem, xs: np.ndarray, us: np.ndarray) -> dict:
        return {**terminal_errors(problem.terminal_cost, xs[-1]),
                "max_input_over_limit": float(np.max(np.abs(us) / problem.dynamics.u_upper))}


EXAMPLE = ModelFileExample()
