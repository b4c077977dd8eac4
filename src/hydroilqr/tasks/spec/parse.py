"""Reading a TOML problem spec: the file, the keys each table knows, value checks, and the
``[model]`` and ``[contact]`` entries as frozen dataclasses (the format is in
:mod:`hydroilqr.tasks.spec`)."""

from __future__ import annotations

import tomllib
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from hydroilqr.core.errors import InputError, check_choice
from hydroilqr.model.contact import MARKER_SIZE, ContactProperties, check_material
from hydroilqr.models.ground import GROUND_SHAPES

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


def read_spec(path: str | Path) -> dict:
    """The spec file as a dict with model paths made absolute (what result metadata stores)."""
    path = Path(path)
    if path.is_dir():
        raise InputError(f"problem spec {path} is a directory, not a TOML file")
    if not path.is_file():
        raise InputError(f"problem spec not found: {path}")
    try:
        spec = tomllib.loads(path.read_bytes().decode("utf-8"))
    except UnicodeDecodeError as exc:
        raise InputError(f"{path} is not UTF-8 text (TOML must be): {exc.reason} at byte "
                         f"{exc.start}") from exc
    except tomllib.TOMLDecodeError as exc:
        raise InputError(f"{path}: {exc}") from exc
    except RecursionError:  # tomllib recurses once per level of nested arrays or tables
        raise InputError(f"{path}: arrays or inline tables nested too deeply to read") from None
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


def _string(name: str, value) -> str:
    if not isinstance(value, str) or not value:
        raise InputError(f"{name} must be a non-empty string, got {value!r}")
    return value


def _number(name: str, value) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float) or not np.isfinite(value):
        raise InputError(f"{name} must be a finite number, got {value!r}")
    return float(value)


def _positive(name: str, value, kind: type):
    """``value`` as a positive int or float (bools and strings are errors, not numbers)."""
    ok = isinstance(value, int | float) and not isinstance(value, bool)
    if kind is int:
        ok = ok and float(value).is_integer()
    if not ok or not np.isfinite(value) or value <= 0:
        raise InputError(f"{name} must be a positive {kind.__name__}, got {value!r}")
    return kind(value)


def _nonnegative(name: str, value) -> float:
    value = _number(name, value)
    if value < 0:
        raise InputError(f"{name} must not be negative, got {value!r}")
    return value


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
        for name, unit in (("modulus", "Pa"), ("dissipation", "s/m"), ("mu_dynamic", ""),
                           ("mu_static", "")):
            check_material(name, getattr(self, name), unit, positive=name == "modulus",
                           label=f"[model] ground {name}")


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
