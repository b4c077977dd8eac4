"""Which collision geometries can touch which: contact selection on a not-yet-finalized plant.

A quadruped's vendor files give every link collision geometry; contact-implicit optimization pays
for every pair that can touch (each contact-surface face costs about 160 µs of autodiff per
knot), and vendors' meshes of neighbouring links often overlap in the standing pose. Three tools,
all applied as SceneGraph collision filters or role changes before the plant is finalized:

* :func:`exclude_within` -- no contact between any two of a group of bodies;
* :func:`remove_from_contact` -- a body leaves contact altogether (it keeps its visuals);
* :func:`srdf_disabled_pairs` -- the ``<disable_collisions>`` pairs of a vendor's SRDF file
  (MoveIt's list of link pairs that never or always touch), for :func:`exclude_pairs`.

:func:`self_overlaps` reports pairs of one robot (one kinematic tree) that overlap at a state,
the check the spec runs at the start state.
"""

from __future__ import annotations

import logging
import xml.etree.ElementTree as ET
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path

from pydrake.geometry import CollisionFilterDeclaration, GeometrySet, Role, SceneGraph
from pydrake.multibody.plant import MultibodyPlant
from pydrake.multibody.tree import Body, BodyIndex

from hydroilqr.core.errors import InputError

_logger = logging.getLogger("hydroilqr")


def find_body(plant: MultibodyPlant, name: str, where: str) -> Body:
    """The plant's one body called ``name``; an InputError naming ``where`` otherwise."""
    if not isinstance(name, str) or not name:
        raise InputError(f"{where}: a body name must be a non-empty string, got {name!r}")
    if not plant.HasBodyNamed(name):
        raise InputError(f"{where}: body {name!r} is not in the model")
    try:
        return plant.GetBodyByName(name)
    except RuntimeError as exc:  # the name is in several model instances
        raise InputError(f"{where}: body {name!r} is in several model instances") from exc


def _frames(plant: MultibodyPlant, bodies: Iterable[Body]) -> GeometrySet:
    # Body frames, not geometry ids: the set covers geometry added to the bodies later too.
    return GeometrySet([plant.GetBodyFrameIdOrThrow(b.index()) for b in bodies])


def exclude_within(plant: MultibodyPlant, scene_graph: SceneGraph, names: Sequence[str],
                   where: str = "[[contact.exclude]]") -> None:
    """No contact between any two of the bodies ``names`` (at least two)."""
    if len(names) < 2:
        raise InputError(f"{where} bodies must name at least two bodies, got {list(names)}")
    bodies = [find_body(plant, n, where) for n in names]
    scene_graph.collision_filter_manager().Apply(
        CollisionFilterDeclaration().ExcludeWithin(_frames(plant, bodies)))


def exclude_pairs(plant: MultibodyPlant, scene_graph: SceneGraph,
                  pairs: Iterable[tuple[str, str]], source: str) -> int:
    """No contact within each pair of body names; pairs naming a body the plant lacks are
    skipped (an SRDF often lists links of a fuller model). Returns the pairs applied."""
    manager, applied, missing = scene_graph.collision_filter_manager(), 0, set()
    for a, b in pairs:
        absent = [n for n in (a, b) if not plant.HasBodyNamed(n)]
        if absent:
            missing.update(absent)
            continue
        bodies = [find_body(plant, n, source) for n in (a, b)]
        manager.Apply(CollisionFilterDeclaration().ExcludeWithin(_frames(plant, bodies)))
        applied += 1
    if missing:
        _logger.info("%s: %d link name(s) not in the model skipped (%s)", source, len(missing),
                     ", ".join(sorted(missing)[:5]))
    return applied


def remove_from_contact(plant: MultibodyPlant, scene_graph: SceneGraph, name: str,
                        where: str = "[[contact.bodies]]") -> int:
    """Takes body ``name`` out of contact (its collision geometries lose their proximity role;
    its visuals stay). Returns how many geometries it had."""
    body = find_body(plant, name, where)
    geometries = plant.GetCollisionGeometriesForBody(body)
    for geometry in geometries:
        scene_graph.RemoveRole(plant.get_source_id(), geometry, Role.kProximity)
    return len(geometries)


def srdf_disabled_pairs(path: str | Path) -> list[tuple[str, str]]:
    """The ``<disable_collisions link1="a" link2="b"/>`` pairs of an SRDF file."""
    path = Path(path)
    if not path.is_file():
        raise InputError(f"SRDF file not found: {path}")
    try:
        root = ET.parse(path).getroot()
    except ET.ParseError as exc:
        raise InputError(f"{path.name}: not a readable SRDF file ({exc})") from exc
    pairs = []
    for node in root.iter("disable_collisions"):
        a, b = node.get("link1"), node.get("link2")
        if not a or not b:
            raise InputError(f"{path.name}: a <disable_collisions> needs link1 and link2")
        pairs.append((a, b))
    return pairs


@dataclass(frozen=True)
class Overlap:
    """Two bodies of one robot that overlap at a state (depth > 0, m)."""

    body_a: str
    body_b: str
    depth: float


def _chains(plant: MultibodyPlant) -> dict[str, list[str]]:
    """Body name -> its ancestors' names, parent first, up to (not including) the world
    (finalized plant)."""
    parent = {}
    for index in plant.GetJointIndices():
        joint = plant.get_joint(index)
        parent[joint.child_body().name()] = joint.parent_body().name()
    world = plant.world_body().name()
    chains = {}
    for i in range(1, plant.num_bodies()):
        name, chain = plant.get_body(BodyIndex(i)).name(), []
        while parent.get(name, world) != world:
            name = parent[name]
            chain.append(name)
        chains[plant.get_body(BodyIndex(i)).name()] = chain
    return chains


def _one_robot(a: str, b: str, chains: dict[str, list[str]], fixed: set[str]) -> bool:
    """Whether bodies a and b belong to one robot: one is the other's ancestor, or they share
    a moving ancestor (two mechanisms on one welded table, or a robot and a free object,
    do not)."""
    up_a, up_b = chains.get(a, []), chains.get(b, [])
    if a in up_b or b in up_a:
        return True
    moving_a = {n for n in [a, *up_a] if n not in fixed}
    return bool(moving_a & {n for n in [b, *up_b] if n not in fixed})


def self_overlaps(dynamics, x, tolerance: float = 1e-4) -> list[Overlap]:
    """Pairs of bodies of one robot that can touch and overlap by more than ``tolerance`` (m)
    at state ``x``, deepest first (one entry per body pair). Objects the robot starts in
    contact with (a box under a finger) are not the robot: not reported."""
    plant = dynamics.plant
    chains = _chains(plant)
    fixed = {plant.get_body(BodyIndex(i)).name() for i in range(1, plant.num_bodies())
             if plant.IsAnchored(plant.get_body(BodyIndex(i)))}
    deepest: dict[tuple[str, str], float] = {}
    for pair in dynamics.signed_distances(x):
        a, b = pair.body_a, pair.body_b
        if a.startswith("world/") or b.startswith("world/") or a == b:
            continue
        if -pair.distance <= tolerance or not _one_robot(a, b, chains, fixed):
            continue
        key = tuple(sorted((a, b)))
        deepest[key] = max(deepest.get(key, 0.0), -pair.distance)
    return [Overlap(a, b, d) for (a, b), d in sorted(deepest.items(), key=lambda kv: -kv[1])]


def overlap_message(overlaps: Sequence[Overlap]) -> str:
    """One line naming the deepest overlap, how many more there are, and the keys that fix it."""
    first = overlaps[0]
    more = f" (and {len(overlaps) - 1} more pairs)" if len(overlaps) > 1 else ""
    return (f"bodies {first.body_a!r} and {first.body_b!r} overlap by "
            f"{1e3 * first.depth:.1f} mm at x0{more}: exclude the pair with [[contact.exclude]] "
            f"bodies = [\"{first.body_a}\", \"{first.body_b}\"], list the vendor's SRDF in "
            "[model] srdf, or take a body out with [[contact.bodies]] contact = false")
