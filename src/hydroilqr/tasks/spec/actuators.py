"""Actuators a spec adds to joints the model files leave unactuated: by name or glob, with the
effort limit given or each joint's own from its file (``<limit effort>``)."""

from __future__ import annotations

import fnmatch
import xml.etree.ElementTree as ET
from collections.abc import Iterable, Sequence
from pathlib import Path

import numpy as np
from pydrake.multibody.tree import JointIndex

from hydroilqr.core.errors import InputError, one_line
from hydroilqr.tasks.spec.parse import ActuatorSpec

_GLOB = set("*?[")


def movable_joints(plant) -> list:
    """The plant's joints with velocities, floating joints excepted."""
    joints = [plant.get_joint(JointIndex(i)) for i in range(plant.num_joints())]
    return [j for j in joints if j.num_velocities() > 0 and j.type_name() != "quaternion_floating"]


def file_effort_limits(paths: Iterable[Path]) -> dict[str, float]:
    """Joint name -> the effort limit its model file states (URDF ``<limit effort>``, SDF
    ``<axis><limit><effort>``); joints without one (or with effort <= 0) are left out."""
    limits: dict[str, float] = {}
    for path in paths:
        try:
            root = ET.parse(path).getroot()
        except (ET.ParseError, OSError):
            continue  # Drake's parser reports unreadable files itself
        for joint in root.iter("joint"):
            name = joint.get("name")
            node = joint.find("limit")
            text = node.get("effort") if node is not None else None
            if text is None:
                text = joint.findtext("axis/limit/effort")
            try:
                value = float(text) if text is not None else np.nan
            except ValueError:
                continue
            if name and np.isfinite(value) and value > 0:
                limits.setdefault(name, value)
    return limits


def add_actuators(plant, actuators: Sequence[ActuatorSpec], file_limits: dict[str, float]
                  ) -> None:
    """Adds the actuators of ``[[model.actuators]]`` to a not-yet-finalized plant.

    A name actuates that joint (an error if the file already does); a glob actuates every
    matching revolute or prismatic joint the file leaves unactuated (an error if it matches
    none). A joint named by two entries is an error.
    """
    movable = movable_joints(plant)
    names = [j.name() for j in movable]
    actuated = {plant.get_joint_actuator(i).joint().index() for i in
                plant.GetJointActuatorIndices()}
    taken: dict[str, str] = {}
    for actuator in actuators:
        pattern = actuator.joint
        where = f"[[model.actuators]] joint {pattern!r}"
        if _GLOB & set(pattern):
            joints = [j for j in movable if fnmatch.fnmatchcase(j.name(), pattern)
                      and j.num_velocities() == 1 and j.index() not in actuated]
            if not joints:
                raise InputError(f"{where} matches no unactuated 1-dof joint; joints: "
                                 f"{', '.join(names)}")
            if actuator.name is not None and len(joints) > 1:
                raise InputError(f"{where} matches {len(joints)} joints but gives one name "
                                 f"{actuator.name!r}")
        else:
            joints = [_named_joint(plant, pattern, names, actuated)]
        for joint in joints:
            if joint.name() in taken:
                raise InputError(f"joint {joint.name()!r} is actuated twice, by "
                                 f"[[model.actuators]] {taken[joint.name()]!r} and {pattern!r}")
            taken[joint.name()] = pattern
            effort = actuator.effort
            if effort is None:
                effort = file_limits.get(joint.name(), float("inf"))
            plant.AddJointActuator(actuator.name or f"{joint.name()}_actuator", joint, effort)


def _named_joint(plant, name: str, names: list[str], actuated: set):
    where = f"[[model.actuators]] joint {name!r}"
    if not plant.HasJointNamed(name):
        raise InputError(f"{where} is not in the model; joints: {', '.join(names)}")
    try:
        joint = plant.GetJointByName(name)
    except RuntimeError as exc:
        raise InputError(f"{where}: {one_line(exc)}") from exc
    if joint.num_velocities() != 1:
        raise InputError(f"{where} has {joint.num_velocities()} degrees of freedom; only 1-dof "
                         "joints (revolute, prismatic) can be actuated")
    if joint.index() in actuated:
        raise InputError(f"joint {name!r} is already actuated by the model file")
    return joint
