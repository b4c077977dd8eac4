"""Reading a TOML problem spec: the file, the keys each table knows, value checks, and the
``[model]`` and ``[contact]`` entries as frozen dataclasses (the format is in
:mod:`hydroilqr.tasks.spec`)."""

from __future__ import annotations

import tomllib
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from hydroilqr.core.errors import InputError, as_vector, check_choice
from hydroilqr.model.contact import MARKER_SIZE, ContactProperties, check_material, primitive_shape
from hydroilqr.models.ground import GROUND_SHAPES

TOP_KEYS = ("model", "contact", "problem", "cost", "mpc")
MODEL_KEYS = ("files", "package_paths", "srdf", "welds", "time_step", "gravity", "ground",
              "bodies", "actuators")
PROBLEM_KEYS = ("horizon", "x0", "x_nom", "Q", "R", "Qf", "u_nom", "initial_guess",
                "torque_limits")
GROUND_KEYS = ("shape", "z", "modulus", "dissipation", "mu_dynamic", "mu_static")
WELD_KEYS = ("frame", "xyz", "rpy")
BODY_KEYS = ("name", "shape", "size", "xyz", "rpy", "mass", "contact")
ACTUATOR_KEYS = ("joint", "effort", "name")
CONTACT_KEYS = (*ContactProperties.keys(), "marker_size", "bodies", "exclude")
CONTACT_BODY_KEYS = ("body", "contact", *ContactProperties.keys(), "shape", "size", "xyz", "rpy")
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
    model["files"] = [_model_path(path, f) for f in files]
    srdf = model.get("srdf", [])
    if not isinstance(srdf, list) or not all(isinstance(f, str) for f in srdf):
        raise InputError("[model] srdf must be a list of SRDF paths")
    if srdf:
        model["srdf"] = [_model_path(path, f) for f in srdf]
    packages = model.get("package_paths")
    if packages is not None:
        model["package_paths"] = _package_paths(packages, path.parent)
    return spec


def _model_path(spec: Path, name: str) -> str:
    """A model file name made absolute (relative to the spec); ``package://`` URLs are kept
    (the builder resolves them through ``package_paths``)."""
    if name.startswith("package://"):
        return name
    return str((spec.parent / name).resolve())


def _package_paths(packages, base: Path) -> list[str] | dict[str, str]:
    """``[model] package_paths`` with every directory absolute: a list of directories (names
    from their package.xml) or a table name -> directory, where a directory may be
    ``{ distribution = "NAME", path = "sub/dir" }``: a folder inside an installed Python
    distribution (pip's data packages, e.g. example-robot-data)."""
    if isinstance(packages, list) and all(isinstance(d, str) for d in packages):
        return [str((base / d).resolve()) for d in packages]
    if not isinstance(packages, dict):
        raise InputError("[model] package_paths must map package names to directories "
                         "({ name = \"dir\" }) or list directories with a package.xml")
    out = {}
    for name, folder in packages.items():
        if isinstance(folder, str):
            out[name] = str((base / folder).resolve())
        elif isinstance(folder, dict):
            out[name] = str(_distribution_dir(name, folder))
        else:
            raise InputError(f"[model] package_paths {name!r} must be a directory or "
                             "{ distribution = \"NAME\", path = \"DIR\" }, got "
                             f"{folder!r}")
    return out


def _distribution_dir(package: str, table: dict) -> Path:
    """The folder ``path`` inside the installed Python distribution ``distribution``."""
    from importlib import metadata

    where = f"[model] package_paths {package!r}"
    _table(table, f"model.package_paths.{package}", ("distribution", "path"))
    name = _string(f"{where} distribution", table.get("distribution"))
    sub = table.get("path", "")
    if not isinstance(sub, str):
        raise InputError(f"{where} path must be a string, got {sub!r}")
    try:
        dist = metadata.distribution(name)
    except metadata.PackageNotFoundError as exc:
        raise InputError(f"{where}: Python distribution {name!r} is not installed "
                         f"(pip install {name})") from exc
    folder = Path(dist.locate_file(sub)).resolve()
    if not folder.is_dir():
        raise InputError(f"{where}: {sub!r} is not a folder of distribution {name!r} "
                         f"(looked at {folder})")
    return folder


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
    """Actuators on joints the model files leave unactuated.

    Attributes:
        joint: A joint name, or a glob (``*_HFE``; ``*``: every unactuated revolute or
            prismatic joint).
        effort: Effort limit, N m or N; ``None``: each joint's own ``<limit effort>`` from the
            model file (unbounded where it has none).
        name: Actuator name (one joint only; default ``JOINT_actuator``).
    """

    joint: str
    effort: float | None = None
    name: str | None = None


@dataclass(frozen=True)
class ContactProxy:
    """A primitive that replaces a body's collision geometry (its visuals stay): a foot sphere
    for a vendor's high-resolution foot mesh, say.

    Attributes:
        shape: ``box``, ``sphere`` or ``cylinder``; size: its dimensions (m, see BodySpec).
        xyz, rpy: Its pose in the body frame (m, rad).
    """

    shape: str
    size: tuple[float, ...]
    xyz: tuple[float, float, float] = (0.0, 0.0, 0.0)
    rpy: tuple[float, float, float] = (0.0, 0.0, 0.0)


@dataclass(frozen=True)
class BodyContact:
    """One ``[[contact.bodies]]`` entry: the bodies a name or glob matches get ``material``
    (None: they leave contact), on ``proxy`` instead of their own geometry if given."""

    pattern: str
    material: ContactProperties | None
    proxy: ContactProxy | None = None


@dataclass(frozen=True)
class ContactSpec:
    """Hydroelastic properties for the model files' bare collision geometry and which bodies
    can touch (``[contact]``).

    Attributes:
        default: The material of bare collision geometry.
        bodies: ``[[contact.bodies]]`` in order; a later entry overrides an earlier one for
            the bodies both match.
        marker_size: Primitives smaller than this (m) leave contact.
        exclude: Groups of body names (or globs) with no contact between any two of a group.
    """

    default: ContactProperties = field(default_factory=ContactProperties)
    bodies: tuple[BodyContact, ...] = ()
    marker_size: float = MARKER_SIZE
    exclude: tuple[tuple[str, ...], ...] = ()

    def resolve(self, names: list[str]) -> dict[str, BodyContact]:
        """Body name -> the last entry matching it, for the plant's body ``names`` (an entry
        matching no body is an error)."""
        chosen: dict[str, BodyContact] = {}
        for entry in self.bodies:
            for name in match_names(entry.pattern, names, "[[contact.bodies]] body"):
                chosen[name] = entry
        return chosen


PROXY_KEYS = ("shape", "size", "xyz", "rpy")


def contact_from_spec(contact: dict | None) -> ContactSpec | None:
    """The ``[contact]`` table as a :class:`ContactSpec` (``None`` if absent)."""
    if contact is None:
        return None
    contact = dict(_table(contact, "contact", CONTACT_KEYS))
    overrides = _tables(contact.pop("bodies", []), "contact.bodies", CONTACT_BODY_KEYS)
    exclude = tuple(_exclude_group(item) for item in
                    _tables(contact.pop("exclude", []), "contact.exclude", ("bodies",)))
    marker = contact.pop("marker_size", MARKER_SIZE)
    if isinstance(marker, bool) or not isinstance(marker, int | float) or not marker >= 0:
        raise InputError(f"[contact] marker_size must be a number >= 0 m, got {marker!r}")
    default = ContactProperties().with_changes(contact, "[contact]")
    bodies, seen = [], set()
    for item in overrides:
        item = dict(item)
        if "body" not in item:
            raise InputError("every [[contact.bodies]] entry needs a body")
        name = _string("[[contact.bodies]] body", item.pop("body"))
        where = f"[[contact.bodies]] {name!r}"
        if name in seen:
            raise InputError(f"[[contact.bodies]] names body {name!r} twice")
        seen.add(name)
        touches = item.pop("contact", True)
        if not isinstance(touches, bool):
            raise InputError(f"{where} contact must be true or false, got {touches!r}")
        proxy = _proxy({k: item.pop(k) for k in PROXY_KEYS if k in item}, where)
        if not touches:
            if item or proxy is not None:
                keys = sorted(item) + ([] if proxy is None else ["shape"])
                raise InputError(f"{where} has contact = false and contact keys "
                                 f"({', '.join(keys)}): a body out of contact has none")
            bodies.append(BodyContact(name, None))
            continue
        bodies.append(BodyContact(name, default.with_changes(item, where), proxy))
    return ContactSpec(default, tuple(bodies), float(marker), exclude)


def _proxy(table: dict, where: str) -> ContactProxy | None:
    """The ``shape``/``size``/``xyz``/``rpy`` keys of a [[contact.bodies]] entry."""
    if not table:
        return None
    if "shape" not in table or "size" not in table:
        raise InputError(f"{where}: a contact proxy needs shape and size "
                         f"(got {', '.join(sorted(table))})")
    shape = _string(f"{where} shape", table["shape"])
    size = tuple(as_vector(f"{where} size", table["size"]))
    primitive_shape(shape, list(size))  # checks the shape and size now
    return ContactProxy(shape, size,
                        tuple(as_vector(f"{where} xyz", table.get("xyz", [0] * 3), 3)),
                        tuple(as_vector(f"{where} rpy", table.get("rpy", [0] * 3), 3)))


def is_glob(text: str) -> bool:
    """Whether a name is a glob pattern (``*``, ``?`` or ``[``)."""
    return any(c in text for c in "*?[")


def match_names(pattern: str, names: list[str], where: str) -> list[str]:
    """The ``names`` a name or glob matches (case-sensitive); none is an error naming
    ``where``."""
    import fnmatch

    matched = [n for n in names if fnmatch.fnmatchcase(n, pattern)]
    if not matched:
        kind = "matches no body" if is_glob(pattern) else "is not in the model"
        raise InputError(f"{where} {pattern!r} {kind}; bodies: {', '.join(names)}")
    return matched


def _exclude_group(item: dict) -> tuple[str, ...]:
    names = item.get("bodies")
    if (not isinstance(names, list) or not names
            or not all(isinstance(n, str) and n for n in names)
            or (len(names) < 2 and not is_glob(names[0]))):
        raise InputError("every [[contact.exclude]] needs bodies = [two or more body names, or "
                         f"globs matching two or more], got {names!r}")
    return tuple(names)
