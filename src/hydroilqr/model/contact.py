"""Hydroelastic contact properties and primitive bodies: the one place they are built.

Strict hydroelastic contact needs every collision geometry that can touch another to carry
hydroelastic proximity properties. :class:`ContactProperties` is one material (compliant or
rigid, modulus, mesh resolution, dissipation, friction); :func:`add_hydroelastic_properties`
gives one to every collision geometry of a not-yet-finalized plant that has none, with per-body
overrides; :func:`add_primitive_body` adds a box, sphere or cylinder, welded or free;
:func:`check_hydroelastic` is the check the system runs when it is built.

What model files contain is handled as follows:

* **Marker spheres** and other primitives whose every half-extent is below ``marker_size``
  (default 2 mm; vendors put them at frames for visualization tools) lose their proximity role
  and are reported in the returned notes: they cannot carry a useful pressure field.
* **Meshes** (``.obj``, ``.vtk``, ``.gltf``): rigid uses the surface mesh; compliant lets Drake
  build the volume mesh (a tetrahedral ``.vtk`` as given, otherwise the convex hull). STL and
  DAE files must be converted before parsing (:mod:`hydroilqr.model.meshes`; the spec does it).
* **Half spaces**: rigid, or compliant over a slab ``slab_thickness`` deep.
"""

from __future__ import annotations

import logging
import re
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, fields
from typing import Literal, get_args

import numpy as np
from pydrake.geometry import (
    AddCompliantHydroelasticProperties,
    AddCompliantHydroelasticPropertiesForHalfSpace,
    AddContactMaterial,
    AddRigidHydroelasticProperties,
    Box,
    Capsule,
    Cylinder,
    Ellipsoid,
    GeometryId,
    HalfSpace,
    ProximityProperties,
    Role,
    RoleAssign,
    SceneGraph,
    Shape,
    Sphere,
    VolumeMesh,
)
from pydrake.math import RigidTransform
from pydrake.multibody.plant import CoulombFriction, MultibodyPlant
from pydrake.multibody.tree import Body, ModelInstanceIndex, SpatialInertia, UnitInertia

from hydroilqr.core.errors import InputError, brief, check_choice, one_line

Compliance = Literal["compliant", "rigid"]
COMPLIANCES: tuple[str, ...] = get_args(Compliance)
PrimitiveShape = Literal["box", "sphere", "cylinder"]
PRIMITIVE_SHAPES: tuple[str, ...] = get_args(PrimitiveShape)
# Sizes each primitive takes: box (x, y, z) edge lengths, sphere (r), cylinder (r, length).
SHAPE_SIZES = {"box": 3, "sphere": 1, "cylinder": 2}
#: Largest primitive dimension, m (the paper's ground is 25 m; a kilometre is no contact problem).
MAX_SIZE = 1e3
MARKER_SIZE = 0.002
#: Largest value of each material number. Far past anything physical (moduli are below 1e12 Pa,
#: friction coefficients below about 2, dissipation below about 100 s/m), and far below where
#: Drake's combinations overflow: it combines two frictions as 2 a b / (a + b), which aborts the
#: process from 1.3e154 on.
MATERIAL_LIMITS = {"modulus": 1e15, "dissipation": 1e4, "mu_static": 100.0, "mu_dynamic": 100.0,
                   "resolution_hint": 1e3, "slab_thickness": 1e3}

_logger = logging.getLogger("hydroilqr")


@dataclass(frozen=True)
class ContactProperties:
    """One hydroelastic material.

    Attributes:
        compliance: ``compliant`` (a pressure field inside the geometry) or ``rigid``. Two rigid
            geometries cannot touch under strict hydroelastic contact.
        modulus: Hydroelastic modulus in Pa (> 0; compliant only).
        resolution_hint: Mesh edge length in m (> 0) for spheres, cylinders, capsules and
            ellipsoids; ``None``: the geometry's smallest radius or half-extent (coarse, cheap).
        dissipation: Hunt-Crossley dissipation in s/m (>= 0).
        mu_static: Static friction coefficient (>= ``mu_dynamic``).
        mu_dynamic: Dynamic friction coefficient (>= 0).
        slab_thickness: Depth in m of a compliant half space's pressure field (> 0).
    """

    compliance: Compliance = "compliant"
    modulus: float = 1e6
    resolution_hint: float | None = None
    dissipation: float = 0.0
    mu_static: float = 0.6
    mu_dynamic: float = 0.5
    slab_thickness: float = 0.5

    def __post_init__(self) -> None:
        if not isinstance(self.compliance, str):
            raise InputError(f"compliance must be a string, got {self.compliance!r}")
        check_choice("compliance", self.compliance, COMPLIANCES)
        check_material("modulus", self.modulus, "Pa", positive=True)
        if self.resolution_hint is not None:
            check_material("resolution_hint", self.resolution_hint, "m", positive=True)
        check_material("dissipation", self.dissipation, "s/m")
        check_material("slab_thickness", self.slab_thickness, "m", positive=True)
        check_material("mu_dynamic", self.mu_dynamic)
        check_material("mu_static", self.mu_static)
        if self.mu_dynamic > self.mu_static:
            raise InputError(f"friction needs mu_dynamic <= mu_static, got {self.mu_dynamic!r} > "
                             f"{self.mu_static!r}")

    @classmethod
    def keys(cls) -> tuple[str, ...]:
        """The field names (the keys of a spec's ``[contact]`` table)."""
        return tuple(f.name for f in fields(cls))

    def proximity_properties(self, shape: Shape | None = None) -> ProximityProperties:
        """Drake proximity properties of this material for ``shape`` (its size sets a missing
        resolution hint; a half space gets a slab)."""
        props = ProximityProperties()
        hint = self.resolution_hint
        if hint is None and shape is not None:
            hint = _default_hint(shape)
        if isinstance(shape, HalfSpace) and self.compliance == "compliant":
            AddCompliantHydroelasticPropertiesForHalfSpace(
                slab_thickness=self.slab_thickness, hydroelastic_modulus=self.modulus,
                properties=props)
        elif self.compliance == "compliant":
            # Boxes, meshes and convex hulls do not use the hint; Drake still requires one.
            AddCompliantHydroelasticProperties(resolution_hint=1.0 if hint is None else hint,
                                               hydroelastic_modulus=self.modulus,
                                               properties=props)
        elif hint is None:
            AddRigidHydroelasticProperties(props)
        else:
            AddRigidHydroelasticProperties(hint, props)
        AddContactMaterial(dissipation=self.dissipation, point_stiffness=None,
                           friction=CoulombFriction(self.mu_static, self.mu_dynamic),
                           properties=props)
        return props

    def with_changes(self, table: Mapping, where: str) -> ContactProperties:
        """A copy with the keys of a spec table changed (unknown keys are an error)."""
        unknown = sorted(set(table) - set(self.keys()))
        if unknown:
            raise InputError(f"unknown key {unknown[0]!r} in {where}; known: "
                             f"{', '.join(self.keys())}")
        values = {k: getattr(self, k) for k in self.keys()}
        values.update(table)
        return ContactProperties(**values)


def check_material(name: str, value, unit: str = "", positive: bool = False,
                   limit: float | None = None, label: str | None = None) -> float:
    """A material number: finite, >= 0 (> 0 if ``positive``) and at most ``limit`` (default
    :data:`MATERIAL_LIMITS` [name]); ``label`` names it in the error (default ``name``).

    Raises:
        InputError: ``"<label> must be a number > 0 and at most <limit> <unit>, got <value>"``.
    """
    limit = MATERIAL_LIMITS.get(name, np.inf) if limit is None else limit
    ok = (isinstance(value, int | float | np.integer | np.floating)
          and not isinstance(value, bool | np.bool_) and np.isfinite(value))
    if not ok or value < 0 or (positive and value == 0) or value > limit:
        bound = "> 0" if positive else ">= 0"
        most = f" and at most {limit:g}" if np.isfinite(limit) else ""
        raise InputError(f"{label or name} must be a number {bound}{most}"
                         f"{' ' + unit if unit else ''}, got {brief(value)}")
    return float(value)


def _check_number(name: str, value, unit: str, positive: bool = False) -> None:
    check_material(name, value, unit, positive, limit=np.inf)


def _default_hint(shape: Shape) -> float | None:
    """About the radius: the coarsest mesh that still resolves the shape (faces cost time)."""
    if isinstance(shape, Sphere):
        return shape.radius()
    if isinstance(shape, Cylinder | Capsule):
        return shape.radius()
    if isinstance(shape, Ellipsoid):
        return min(shape.a(), shape.b(), shape.c())
    return None


def _half_extents(shape: Shape) -> np.ndarray | None:
    """Half-extents of a primitive (None for meshes and half spaces)."""
    if isinstance(shape, Sphere):
        return np.full(3, shape.radius())
    if isinstance(shape, Box):
        return 0.5 * np.array([shape.width(), shape.depth(), shape.height()])
    if isinstance(shape, Cylinder):
        return np.array([shape.radius(), shape.radius(), 0.5 * shape.length()])
    if isinstance(shape, Capsule):
        r = shape.radius()
        return np.array([r, r, r + 0.5 * shape.length()])
    if isinstance(shape, Ellipsoid):
        return np.array([shape.a(), shape.b(), shape.c()])
    return None


def has_hydroelastic(props: ProximityProperties | None) -> bool:
    """Whether proximity properties declare a hydroelastic compliance type."""
    return props is not None and props.HasProperty("hydroelastic", "compliance_type")


def add_hydroelastic_properties(
    plant: MultibodyPlant,
    scene_graph: SceneGraph,
    default: ContactProperties | None = None,
    bodies: Mapping[str, ContactProperties] | None = None,
    model_instances: Iterable[ModelInstanceIndex] | None = None,
    marker_size: float = MARKER_SIZE,
) -> list[str]:
    """Gives hydroelastic properties to every collision geometry that has none.

    Existing hydroelastic properties are kept, and so is every other property a model file
    states (friction, dissipation: a file's own tags win; a friction of exactly 1, 1 is what
    Drake's parsers give untagged geometry, and counts as not stated). Call it on a
    not-yet-finalized plant, after the models are added, e.g. in a system builder::

        Parser(plant).AddModels("arm.urdf")
        add_hydroelastic_properties(plant, scene_graph, ContactProperties("rigid"),
                                    {"ball": ContactProperties(modulus=1e5)})

    Args:
        plant: The plant, registered with ``scene_graph``, not finalized.
        scene_graph: Its SceneGraph.
        default: The material of every geometry not named in ``bodies`` (default
            :class:`ContactProperties` ()).
        bodies: Per-body materials by body name (each name must be a body of the plant).
        model_instances: Only these model instances (default: all).
        marker_size: Primitives with every half-extent below this (m) lose their proximity
            role instead (see the module docstring).

    Returns:
        One note per geometry removed from contact (markers), also logged at INFO.

    Raises:
        InputError: A body name in ``bodies`` is not in the plant, or the plant is finalized.
    """
    if plant.is_finalized():
        raise InputError("add_hydroelastic_properties needs a plant that is not finalized")
    default = default or ContactProperties()
    bodies = dict(bodies or {})
    for name in bodies:
        if not plant.HasBodyNamed(name):
            raise InputError(f"contact override for body {name!r}, which is not in the model")
    instances = None if model_instances is None else set(model_instances)
    inspector = scene_graph.model_inspector()
    source = plant.get_source_id()
    notes = []
    for body in _bodies(plant):
        if instances is not None and body.model_instance() not in instances:
            continue
        material = bodies.get(body.name(), default)
        for geometry in plant.GetCollisionGeometriesForBody(body):
            current = inspector.GetProximityProperties(geometry)
            if current is None or has_hydroelastic(current):
                continue
            shape = inspector.GetShape(geometry)
            extents = _half_extents(shape)
            if extents is not None and np.all(extents < marker_size):
                scene_graph.RemoveRole(source, geometry, Role.kProximity)
                notes.append(f"{describe_geometry(plant, inspector, geometry)} is smaller than "
                             f"{marker_size} m: removed from contact")
                _logger.info(notes[-1])
                continue
            props = material.proximity_properties(shape)
            _keep_file_values(current, props)
            scene_graph.AssignRole(source, geometry, props, RoleAssign.kReplace)
    return notes


#: The friction Drake's URDF and SDF parsers give a collision whose file states none.
PARSER_DEFAULT_FRICTION = (1.0, 1.0)


def _keep_file_values(file_props: ProximityProperties, props: ProximityProperties) -> None:
    """Every property the model file states (friction, dissipation, a modulus or hint without
    a compliance type) replaces the material's in ``props``: the file's own tags win. Friction
    equal to the parsers' default counts as not stated."""
    for group in file_props.GetGroupNames():
        for name in file_props.GetPropertiesInGroup(group):
            try:
                value = file_props.GetProperty(group, name)
            except (RuntimeError, TypeError):  # a type pydrake does not bind: Drake's own
                continue
            if isinstance(value, CoulombFriction) and (
                    value.static_friction(), value.dynamic_friction()) == PARSER_DEFAULT_FRICTION:
                continue
            if props.HasProperty(group, name):
                props.UpdateProperty(group, name, value)
            else:
                props.AddProperty(group, name, value)


def _bodies(plant: MultibodyPlant) -> list[Body]:
    from pydrake.multibody.tree import BodyIndex

    return [plant.get_body(BodyIndex(i)) for i in range(plant.num_bodies())]


def describe_geometry(plant: MultibodyPlant, inspector, geometry: GeometryId) -> str:
    """``geometry 'g' of body 'b' (model instance 'm')``: names a user can find in a file."""
    body = plant.GetBodyFromFrameId(inspector.GetFrameId(geometry))
    if body is None:
        return f"geometry {inspector.GetName(geometry)!r}"
    instance = plant.GetModelInstanceName(body.model_instance())
    return (f"geometry {inspector.GetName(geometry)!r} of body {body.name()!r} "
            f"(model instance {instance!r})")


def hydroelastic_kind(inspector, geometry: GeometryId) -> Compliance | None:
    """``rigid`` or ``compliant`` for a geometry with hydroelastic properties (None without).

    Read from the hydroelastic representation SceneGraph built (a surface mesh is rigid, a
    volume mesh compliant); half spaces have none and are told apart by their modulus (pydrake
    cannot read the compliance type itself).
    """
    props = inspector.GetProximityProperties(geometry)
    if not has_hydroelastic(props):
        return None
    mesh = inspector.maybe_get_hydroelastic_mesh(geometry)
    if mesh is not None:
        return "compliant" if isinstance(mesh, VolumeMesh) else "rigid"
    return "compliant" if props.HasProperty("hydroelastic", "hydroelastic_modulus") else "rigid"


def _body_name(plant: MultibodyPlant, inspector, geometry: GeometryId) -> str:
    body = plant.GetBodyFromFrameId(inspector.GetFrameId(geometry))
    return "world" if body is None else body.name()


# Drake's refusal of a rigid-rigid contact: "... two rigid objects (Sphere with id 20, Box with
# id 26) ...".
_RIGID_PAIR = re.compile(r"two rigid objects \((\w+) with id (\d+), (\w+) with id (\d+)\)")


def drake_failure(plant: MultibodyPlant, scene_graph: SceneGraph, exc: Exception) -> str:
    """Drake's error on one line; two rigid geometries in contact are named as a user can find
    them (Drake gives shape types, internal ids and a point-contact fallback this library
    refuses)."""
    match = _RIGID_PAIR.search(str(exc))
    if match is None:
        return one_line(exc)
    inspector = scene_graph.model_inspector()
    ids = {g.get_value(): g for g in inspector.GetAllGeometryIds()}
    names = [describe_geometry(plant, inspector, ids[int(i)]) if int(i) in ids else f"a {shape}"
             for shape, i in (match.groups()[:2], match.groups()[2:])]
    return (f"{names[0]} and {names[1]} touch and both are rigid: strict hydroelastic contact "
            "needs one of them compliant (compliance = \"compliant\" in the spec's [contact] or "
            "[[contact.bodies]], or a compliant ContactProperties in the builder)")


def check_hydroelastic(plant: MultibodyPlant, scene_graph: SceneGraph) -> None:
    """Raises if strict hydroelastic contact cannot compute a pair that can collide: a
    geometry without hydroelastic properties, or two rigid geometries.

    A geometry can collide when some pair it is in is not filtered out; checked on the finalized
    plant, where Drake has filtered welded and adjacent bodies (and the spec's selection has
    filtered more). Found here, not mid-solve, where Drake would stop at the first touch.

    Raises:
        InputError: Naming the first such geometry or pair, how many more there are, and the
            keys that fix it.
    """
    inspector = scene_graph.model_inspector()
    candidates = sorted(inspector.GetCollisionCandidates(),
                        key=lambda pair: sorted(g.get_value() for g in pair))
    seen, missing = set(), []
    for pair in candidates:
        for geometry in pair:
            if geometry in seen:
                continue
            seen.add(geometry)
            if not has_hydroelastic(inspector.GetProximityProperties(geometry)):
                missing.append(geometry)
    if missing:
        missing.sort(key=lambda g: g.get_value())
        more = f" (and {len(missing) - 1} more)" if len(missing) > 1 else ""
        raise InputError(
            f"{describe_geometry(plant, inspector, missing[0])} can collide but has no "
            f"hydroelastic properties{more}: add a [contact] table to the spec, or call "
            "hydroilqr.model.contact.add_hydroelastic_properties(plant, scene_graph) in the "
            "builder")
    rigid = [(a, b) for a, b in candidates
             if hydroelastic_kind(inspector, a) == hydroelastic_kind(inspector, b) == "rigid"]
    if rigid:
        names = sorted({tuple(sorted((_body_name(plant, inspector, a),
                                      _body_name(plant, inspector, b)))) for a, b in rigid})
        a, b = names[0]
        more = f" (and {len(names) - 1} more body pairs)" if len(names) > 1 else ""
        raise InputError(
            f"bodies {a!r} and {b!r} are both rigid and can touch, which strict hydroelastic "
            f"contact cannot compute{more}: make one compliant ([[contact.bodies]] body = "
            f"\"{b}\", compliance = \"compliant\"), take one out of contact ([[contact.bodies]] "
            f"body = \"{b}\", contact = false) or exclude the pair ([[contact.exclude]] "
            f"bodies = [\"{a}\", \"{b}\"])")


def primitive_shape(shape: str, size) -> Shape:
    """A Drake shape: ``box`` size (x, y, z) edge lengths, ``sphere`` (r), ``cylinder`` (r, length
    along z), all in m and > 0."""
    if not isinstance(shape, str):
        raise InputError(f"shape must be a string, got {shape!r}")
    check_choice("shape", shape, PRIMITIVE_SHAPES)
    values = np.atleast_1d(np.asarray(size, dtype=float)) if _numeric(size) else None
    count = SHAPE_SIZES[shape]
    shown = values.tolist() if values is not None else brief(size)  # [0.1], not np.float64(0.1)
    if (values is None or values.ndim != 1 or values.shape[0] != count
            or not np.all(np.isfinite(values)) or np.any(values <= 0)):
        raise InputError(f"a {shape}'s size must be {count} positive numbers (m), got {shown}")
    if np.any(values > MAX_SIZE):  # the inertia of a larger one overflows
        raise InputError(f"a {shape}'s size must be at most {MAX_SIZE:g} m, got {shown}")
    if shape == "box":
        return Box(*values)
    if shape == "sphere":
        return Sphere(values[0])
    return Cylinder(values[0], values[1])


def _numeric(value) -> bool:
    items = value if isinstance(value, list | tuple | np.ndarray) else [value]
    return all(isinstance(v, int | float | np.integer | np.floating)
               and not isinstance(v, bool | np.bool_) for v in items)


def solid_inertia(shape: Shape, mass: float) -> SpatialInertia:
    """The spatial inertia of a uniform solid ``shape`` of ``mass`` kg about its centre."""
    if isinstance(shape, Box):
        unit = UnitInertia.SolidBox(shape.width(), shape.depth(), shape.height())
    elif isinstance(shape, Sphere):
        unit = UnitInertia.SolidSphere(shape.radius())
    elif isinstance(shape, Cylinder):
        unit = UnitInertia.SolidCylinder(shape.radius(), shape.length(), [0.0, 0.0, 1.0])
    else:
        raise InputError(f"no solid inertia for {shape}")
    return SpatialInertia(mass, np.zeros(3), unit)


def add_primitive_body(
    plant: MultibodyPlant,
    name: str,
    shape: Shape,
    pose: RigidTransform,
    contact: ContactProperties,
    mass: float | None = None,
    color: tuple[float, float, float, float] | None = None,
) -> Body:
    """Adds a body made of one primitive, in its own model instance ``name``.

    Args:
        plant: Not-yet-finalized plant.
        name: Body and model instance name (must be new).
        shape: The body's collision and visual shape.
        pose: World pose of the body (the weld for a fixed body, the default pose of a free one).
        contact: Its hydroelastic material.
        mass: ``None``: welded to the world; otherwise a free body of this mass (kg, > 0) with
            the solid's inertia.
        color: RGBA of the visual (default: grey when welded, orange when free).

    Returns:
        The new body.
    """
    if not isinstance(name, str) or not name:
        raise InputError(f"a body name must be a non-empty string, got {name!r}")
    if plant.HasBodyNamed(name) or plant.HasModelInstanceNamed(name):
        raise InputError(f"body {name!r} is already in the model")
    if mass is not None:
        _check_number(f"body {name!r} mass", mass, "kg", positive=True)
    instance = plant.AddModelInstance(name)
    inertia = solid_inertia(shape, 1.0 if mass is None else float(mass))
    body = plant.AddRigidBody(name, instance, inertia)
    plant.RegisterCollisionGeometry(body, RigidTransform(), shape, name,
                                    contact.proximity_properties(shape))
    if color is None:
        color = (0.6, 0.6, 0.7, 1.0) if mass is None else (0.95, 0.6, 0.2, 1.0)
    plant.RegisterVisualGeometry(body, RigidTransform(), shape, f"{name}_visual", list(color))
    if mass is None:
        plant.WeldFrames(plant.world_frame(), body.body_frame(), pose)
    else:
        # Renamed in Drake 1.51 (the old name goes in 2026); 1.51 has both.
        set_pose = getattr(plant, "SetDefaultFloatingBaseBodyPose", None)
        (set_pose or plant.SetDefaultFreeBodyPose)(body, pose)
    return body
