"""What a spec's system will cost before the user waits for it (``--describe``): the Jacobian
time of one knot measured at the start state, the time per iteration it implies, and the contact
pairs that cost the most, with what would make each cheaper.

Jacobians dominate an iteration: one autodiff step per knot, split over the workers. Their cost
grows with the contact-surface faces (about 160 µs per face in autodiff, drake_notes), which come
from the hydroelastic meshes of the pairs in contact: a vendor's high-resolution mesh, or a
compliant mesh against compliant geometry, makes hundreds.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np
from pydrake.geometry import Box, Capsule, Convex, Cylinder, Ellipsoid, HalfSpace, Mesh, Sphere

from hydroilqr.model.contact import hydroelastic_kind
from hydroilqr.model.dynamics import DrakeDynamics

#: A hydroelastic mesh with more elements than this is worth replacing by a primitive.
LARGE_MESH = 200
#: Pairs listed by ``--describe``.
LISTED_PAIRS = 5


@dataclass(frozen=True)
class _Side:
    body: str
    kind: str | None          # rigid, compliant
    shape: str                # mesh, convex, sphere, ...
    elements: int             # triangles (rigid) or tetrahedra (compliant); 0: none
    radius: float | None      # the largest half-extent of its hydroelastic mesh, m
    anchored: bool


def _side(plant, inspector, geometry) -> _Side:
    body = plant.GetBodyFromFrameId(inspector.GetFrameId(geometry))
    shape = inspector.GetShape(geometry)
    names = {Mesh: "mesh", Convex: "convex", Sphere: "sphere", Box: "box", Cylinder: "cylinder",
             Capsule: "capsule", Ellipsoid: "ellipsoid", HalfSpace: "half space"}
    mesh = inspector.maybe_get_hydroelastic_mesh(geometry)
    elements, radius = 0, None
    if mesh is not None:
        elements = mesh.num_elements()  # tetrahedra (compliant) or triangles (rigid)
        vertices = np.array(mesh.vertices())
        if len(vertices):
            radius = float(np.max(vertices.max(axis=0) - vertices.min(axis=0)) / 2)
    anchored = body is None or body.index() == plant.world_body().index() or (
        plant.IsAnchored(body))
    return _Side("world" if body is None else body.name(), hydroelastic_kind(inspector, geometry),
                 names.get(type(shape), type(shape).__name__.lower()), elements, radius,
                 anchored)


def _advice(a: _Side, b: _Side) -> str:
    """What would make a pair cheaper, most effective first."""
    tips = []
    if not a.anchored and not b.anchored:  # two moving bodies: often a pair that never matters
        tips.append(f"if the two need not touch, exclude the pair ([[contact.exclude]] "
                    f"bodies = [\"{a.body}\", \"{b.body}\"]) or take a body out of contact "
                    "([[contact.bodies]] contact = false)")
    for side in (a, b):
        if side.shape in ("mesh", "convex") and side.elements > LARGE_MESH and not side.anchored:
            size = f"[{side.radius:.3g}]" if side.radius else "[R]"
            tips.append(f"replace {side.body!r}'s {side.elements}-element {side.shape} by a "
                        f"primitive ([[contact.bodies]] body = \"{side.body}\", shape = "
                        f"\"sphere\", size = {size}, or a box)")
    if a.kind == b.kind == "compliant":
        tips.append("make one side rigid (compliant against compliant is the dearest pair)")
    for side in (a, b):
        if side.shape in ("sphere", "cylinder", "capsule", "ellipsoid") and (
                side.elements > LARGE_MESH):
            tips.append(f"a coarser resolution_hint for {side.body!r} ({side.elements} "
                        "elements)")
    return "; ".join(tips) or "cheap already"


def contact_pair_costs(dynamics: DrakeDynamics, x: np.ndarray, u: np.ndarray) -> list[dict]:
    """Every body pair that can touch, dearest first: its geometries' kinds, shapes and
    hydroelastic element counts, the contact-surface faces at (x, u) and the advice."""
    plant, inspector = dynamics.plant, dynamics.scene_graph.model_inspector()
    faces: dict[tuple[str, str], int] = {}
    for a, b, n in dynamics.contact_pairs(x, u):
        key = tuple(sorted((a, b)))
        faces[key] = faces.get(key, 0) + n
    pairs: dict[tuple[str, str], tuple[_Side, _Side]] = {}
    for ga, gb in inspector.GetCollisionCandidates():
        a, b = sorted((_side(plant, inspector, ga), _side(plant, inspector, gb)),
                      key=lambda s: s.body)
        key = (a.body, b.body)
        known = pairs.get(key)
        if known is None or a.elements + b.elements > sum(s.elements for s in known):
            pairs[key] = (a, b)
    rows = []
    for key, (a, b) in pairs.items():
        rows.append({"bodies": list(key), "kinds": [a.kind, b.kind], "shapes": [a.shape, b.shape],
                     "elements": [a.elements, b.elements], "faces_at_x0": faces.get(key, 0),
                     "cheaper": _advice(a, b)})
    rows.sort(key=lambda r: (-r["faces_at_x0"], -max(r["elements"]),
                             -(r["kinds"] == ["compliant", "compliant"])))
    return rows


def jacobian_time(dynamics: DrakeDynamics, x: np.ndarray, u: np.ndarray,
                  repeats: int = 3) -> tuple[float, float]:
    """(autodiff Jacobian, plain step) seconds of one knot at (x, u): the median of
    ``repeats`` after a first call that builds the autodiff system."""
    dynamics.step_autodiff(x, u)
    jac, step = [], []
    for _ in range(repeats):
        start = time.perf_counter()
        dynamics.step_autodiff(x, u)
        jac.append(time.perf_counter() - start)
        start = time.perf_counter()
        dynamics.step(x, u)
        step.append(time.perf_counter() - start)
    return float(np.median(jac)), float(np.median(step))


def cost_estimate(dynamics: DrakeDynamics, x: np.ndarray, u: np.ndarray, horizon: int,
                  workers: int) -> dict:
    """The ``--describe`` figures: the Jacobian time of one knot at (x, u), the estimated time
    per iteration (horizon x that / workers: Jacobians dominate) and the dearest pairs.

    A single solver (``mpc``'s warm-started windows) spreads one iteration's Jacobians over the
    workers; ``solve``'s default portfolio runs its two members side by side, each serially in
    its own worker, so a round of both costs about horizon x that (twice that on one worker).
    """
    jac, step = jacobian_time(dynamics, x, u)
    rows = contact_pair_costs(dynamics, x, u)
    workers = max(1, workers)
    return {
        "jacobian_seconds_per_knot": round(jac, 5),
        "step_seconds_per_knot": round(step, 6),
        "horizon": horizon, "workers": workers,
        "estimated_seconds_per_iteration": round(horizon * jac / workers, 3),
        "estimated_seconds_per_portfolio_round": round(horizon * jac * 2 / min(2, workers), 3),
        "contact_pairs_that_can_touch": len(rows),
        "contact_faces_at_x0": sum(r["faces_at_x0"] for r in rows),
        "dearest_contact_pairs": rows[:LISTED_PAIRS],
    }
