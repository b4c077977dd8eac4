"""A compliant ground welded to the world, top face at z = 0 (or ``z``): the paper's 25 x 25 x 1 m
box or a compliant half space with the same pressure field near its top face.

The half space (slab thickness 0.5 m: a box's field grows linearly to its medial plane, half its
thickness deep) serves rigid geometries; compliant ones keep the box, because Drake has no
compliant-compliant contact with a half space, and the pairs are filtered so every geometry
meets one ground. Forces agree to ~1e-3 relative; the half space is about twice as fast in
autodiff because the box's volume mesh splits contact polygons along its tetrahedra (32-36 faces
per Mini Cheetah foot instead of 20).
"""

from __future__ import annotations

import logging

import numpy as np
from pydrake.geometry import (
    Box,
    CollisionFilterDeclaration,
    GeometryId,
    GeometrySet,
    HalfSpace,
    SceneGraph,
)
from pydrake.math import RigidTransform
from pydrake.multibody.plant import MultibodyPlant
from pydrake.multibody.tree import BodyIndex

from hydroilqr.core.errors import InputError, check_choice
from hydroilqr.model.contact import ContactProperties, has_hydroelastic

GROUND_SIZE = (25.0, 25.0, 1.0)
GROUND_SHAPES: tuple[str, ...] = ("halfspace", "box")


class _HalfSpaceWarningFilter(logging.Filter):
    def filter(self, record: logging.LogRecord) -> bool:
        return "half spaces are not currently supported for deformable" not in record.getMessage()


def _quiet_half_space_warning() -> None:
    """Drops Drake's warning that half spaces cannot touch deformable bodies (there are none
    here); it is logged whenever a context is made, in every worker process."""
    logger = logging.getLogger("drake")
    if not any(isinstance(f, _HalfSpaceWarningFilter) for f in logger.filters):
        logger.addFilter(_HalfSpaceWarningFilter())


def add_ground(
    plant: MultibodyPlant,
    modulus: float = 5e6,
    dissipation: float = 0.0,
    mu_dynamic: float = 0.5,
    mu_static: float = 0.6,
    shape: str = "box",
    scene_graph: SceneGraph | None = None,
    z: float = 0.0,
) -> GeometryId:
    """Welds a compliant ground to the world, top face at height ``z`` (see the module docstring).

    Args:
        plant: Not-yet-finalized plant registered with a SceneGraph; for ``halfspace``, add the
            robots first (their geometries decide which ground each one touches).
        modulus: Hydroelastic modulus in Pa (> 0).
        dissipation: Hunt-Crossley dissipation in s/m (>= 0).
        mu_dynamic: Dynamic friction coefficient (>= 0).
        mu_static: Static friction coefficient (>= ``mu_dynamic``).
        shape: ``box`` (the paper's 25 x 25 x 1 m box) or ``halfspace``: a half space with the
            box's field for the rigid geometries, the box kept for the compliant ones (Drake
            has no compliant-compliant contact with a half space).
        scene_graph: The plant's SceneGraph (needed for ``halfspace``, to filter the pairs).
        z: Height of the top face in m.

    Returns:
        The ground's collision geometry id (the half space's for ``halfspace``).
    """
    if not (np.isfinite(modulus) and modulus > 0):
        raise InputError(f"ground modulus must be a positive number of Pa, got {modulus!r}")
    if not (np.isfinite(dissipation) and dissipation >= 0):
        raise InputError(f"ground dissipation must be >= 0 s/m, got {dissipation!r}")
    if not (np.isfinite(mu_static) and 0 <= mu_dynamic <= mu_static):
        raise InputError(
            f"ground friction needs 0 <= mu_dynamic <= mu_static, got {mu_dynamic!r}, {mu_static!r}"
        )
    check_choice("ground shape", shape, GROUND_SHAPES)
    if not (isinstance(z, int | float) and not isinstance(z, bool) and np.isfinite(z)):
        raise InputError(f"ground z must be a finite height in m, got {z!r}")
    if shape == "halfspace" and scene_graph is None:
        raise InputError("a half-space ground needs the plant's scene_graph")

    # A box's compliant mesh does not depend on the hint much; a large one keeps it minimal.
    try:
        material = ContactProperties("compliant", modulus, 1.0, dissipation, mu_static,
                                     mu_dynamic, slab_thickness=0.5 * GROUND_SIZE[2])
    except InputError as exc:
        raise InputError(f"ground {exc}") from exc

    box = Box(*GROUND_SIZE)
    X_WG = RigidTransform([0.0, 0.0, z - 0.5 * GROUND_SIZE[2]])
    world = plant.world_body()
    plant.RegisterVisualGeometry(world, X_WG, box, "ground_visual", [0.55, 0.6, 0.5, 1.0])
    existing = [g for b in range(plant.num_bodies())
                for g in plant.GetCollisionGeometriesForBody(plant.get_body(BodyIndex(b)))]
    props = material.proximity_properties(box)
    name = "ground" if shape == "box" else "ground_box"
    box_id = plant.RegisterCollisionGeometry(world, X_WG, box, name, props)
    if shape == "box":
        return box_id
    half_space = HalfSpace()
    props = material.proximity_properties(half_space)
    _quiet_half_space_warning()
    half_id = plant.RegisterCollisionGeometry(world, RigidTransform([0.0, 0.0, z]), half_space,
                                              "ground", props)
    inspector = scene_graph.model_inspector()
    compliant = [g for g in existing if has_hydroelastic(inspector.GetProximityProperties(g))
                 and inspector.GetProximityProperties(g).HasProperty("hydroelastic",
                                                                     "hydroelastic_modulus")]
    rigid = [g for g in existing if g not in compliant]
    manager = scene_graph.collision_filter_manager()
    for ground, others in ((half_id, compliant), (box_id, rigid)):
        if others:
            manager.Apply(CollisionFilterDeclaration().ExcludeBetween(
                GeometrySet([ground]), GeometrySet(others)))
    return half_id
