"""Your own robot from the command line: a URDF/SDF scene, a quadratic cost and a start state in a
TOML problem file (``hydroilqr solve model --spec problem.toml``).

The model files need hydroelastic proximity properties on every collision geometry that can touch
another (contact is strict hydroelastic: an unsupported pair is an error, never a silent point
contact). ``hydroilqr solve model --spec F --describe`` prints the state and input layout to fill
the arrays in. Paths are relative to the spec file::

    [model]
    files = ["arm.urdf"]                 # parsed in order into one plant
    welds = [{ frame = "base_link" }]    # optional: frames welded to the world (xyz, rpy in m/rad)
    time_step = 0.01
    ground = { shape = "box", modulus = 5e6, dissipation = 0.0, mu_dynamic = 0.5, mu_static = 0.6 }

    [problem]
    horizon = 50                          # steps; N + 1 knots
    x0 = [...]                            # nx = nq + nv, Drake's order (quaternions w first)
    x_nom = [...]                         # default x0
    Q = [...]                             # ndx diagonal (or ndx x ndx); running terms times dt
    R = 0.01                              # scalar, nu diagonal or nu x nu; times dt
    Qf = [...]                            # ndx diagonal (or matrix)
    u_nom = "gravity"                     # optional: "zero" (default), "gravity" or nu values
    initial_guess = "gravity"             # "zero" (default), "gravity", or N x nu values
    torque_limits = true                  # the model's effort limits as input bounds

``gravity`` is the actuation that cancels gravity at x0 (B' times the gravity torque), a holding
torque for fixed-base arms; floating-base robots need contact forces, see ``statics.py``.
"""

from __future__ import annotations

import argparse
import json
import tomllib
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from pydrake.math import RigidTransform, RollPitchYaw
from pydrake.multibody.parsing import Parser

from ..costs import QuadraticRunningCost, QuadraticTerminalCost
from ..dynamics import DrakeDynamics, DynamicsConfig
from ..errors import InputError, as_array, as_vector, check_choice, one_line
from ..models.ground import GROUND_SHAPES, add_ground
from ..problem import Problem
from ..statics import gravity_compensation_input
from .base import Example

MODEL_KEYS = ("files", "welds", "time_step", "ground")
PROBLEM_KEYS = ("horizon", "x0", "x_nom", "Q", "R", "Qf", "u_nom", "initial_guess",
                "torque_limits")
GROUND_KEYS = ("shape", "modulus", "dissipation", "mu_dynamic", "mu_static")
WELD_KEYS = ("frame", "xyz", "rpy")


@dataclass(frozen=True)
class Weld:
    """A model frame welded to the world at ``xyz`` (m) with roll-pitch-yaw ``rpy`` (rad)."""

    frame: str
    xyz: tuple[float, float, float] = (0.0, 0.0, 0.0)
    rpy: tuple[float, float, float] = (0.0, 0.0, 0.0)


@dataclass(frozen=True)
class GroundSpec:
    """A compliant ground at z = 0 (see :mod:`hydroilqr.models.ground`)."""

    shape: str = "box"
    modulus: float = 5e6
    dissipation: float = 0.0
    mu_dynamic: float = 0.5
    mu_static: float = 0.6

    def __post_init__(self) -> None:
        check_choice("ground shape", self.shape, GROUND_SHAPES)
        for name, low, strict in (("modulus", 0.0, True), ("dissipation", 0.0, False),
                                  ("mu_dynamic", 0.0, False), ("mu_static", 0.0, False)):
            value = getattr(self, name)
            ok = isinstance(value, int | float) and not isinstance(value, bool)
            if not (ok and np.isfinite(value) and (value > low if strict else value >= low)):
                raise InputError(f"[model] ground {name} must be a finite number "
                                 f"{'>' if strict else '>='} {low:g}, got {value!r}")


@dataclass(frozen=True)
class ModelFileBuilder:
    """Parses model files into the plant, welds frames, adds an optional ground (picklable)."""

    files: tuple[str, ...]
    welds: tuple[Weld, ...] = ()
    ground: GroundSpec | None = None

    def __call__(self, plant, scene_graph) -> None:
        parser = Parser(plant)
        for path in self.files:
            if not Path(path).is_file():
                raise InputError(f"model file not found: {path}")
            parser.AddModels(path)
        for weld in self.welds:
            if not plant.HasFrameNamed(weld.frame):
                raise InputError(f"weld frame {weld.frame!r} is not in the model")
            pose = RigidTransform(RollPitchYaw(weld.rpy), np.asarray(weld.xyz, dtype=float))
            plant.WeldFrames(plant.world_frame(), plant.GetFrameByName(weld.frame), pose)
        if self.ground is not None:
            g = self.ground
            add_ground(plant, g.modulus, g.dissipation, g.mu_dynamic, g.mu_static, g.shape,
                       scene_graph)


def _table(data: dict, name: str, keys: tuple[str, ...]) -> dict:
    if not isinstance(data, dict):
        raise InputError(f"[{name}] must be a table")
    unknown = sorted(set(data) - set(keys))
    if unknown:
        raise InputError(f"unknown key {unknown[0]!r} in [{name}]; known: {', '.join(keys)}")
    return data


def read_spec(path: str | Path) -> dict:
    """The spec file as a dict with model paths made absolute (what result metadata stores)."""
    path = Path(path)
    if not path.is_file():
        raise InputError(f"problem spec not found: {path}")
    try:
        spec = tomllib.loads(path.read_text(encoding="utf-8"))
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        raise InputError(f"{path}: not a TOML file ({one_line(exc)})") from exc
    _table(spec, "top level", ("model", "problem"))
    model = _table(spec.get("model", {}), "model", MODEL_KEYS)
    _table(spec.get("problem", {}), "problem", PROBLEM_KEYS)
    files = model.get("files")
    if not files or not isinstance(files, list) or not all(isinstance(f, str) for f in files):
        raise InputError("[model] files must be a non-empty list of URDF/SDF paths")
    model["files"] = [str((path.parent / f).resolve()) for f in files]
    return spec


def builder_from_spec(model: dict) -> ModelFileBuilder:
    """The builder described by a spec's ``[model]`` table."""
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
        ground = GroundSpec(**_table(ground, "model.ground", GROUND_KEYS))
    return ModelFileBuilder(tuple(model["files"]), tuple(welds), ground)


def dynamics_from_spec(spec: dict, contact_approximation: str = "lagged",
                       effort_limits: bool = True) -> DrakeDynamics:
    """The system a spec's ``[model]`` table describes (``effort_limits``: see DynamicsConfig)."""
    model = spec["model"]
    time_step = _positive("[model] time_step", model.get("time_step", 0.01), float)
    return DrakeDynamics(builder_from_spec(model),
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
    us0 = (np.tile(inputs("initial_guess", guess), (n, 1)) if isinstance(guess, str)
           else as_array("initial_guess", guess, (n, nu)))
    running = QuadraticRunningCost(space, nu, time_step * _weight(prob["Q"]),
                                   time_step * _weight(prob.get("R", 0.0)), x_nom, u_nom)
    terminal = QuadraticTerminalCost(space, _weight(prob["Qf"]), x_nom)
    bounds = {} if limits else {"u_lower": -np.inf, "u_upper": np.inf}
    problem = Problem(dynamics, x0, n, running, terminal, name="model",
                      metadata={"params": {"spec": spec, "horizon": n,
                                           "contact_approximation": contact_approximation}},
                      **bounds)
    return problem, np.clip(us0, problem.u_lower, problem.u_upper)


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
    """The layout a spec's arrays follow: sizes and names of positions, velocities, inputs."""
    info = dynamics.describe()
    space = dynamics.state_space
    return {"nx": space.nx, "ndx": space.ndx, "nu": dynamics.nu,
            "x = [q; v], q": info["position_names"], "v": info["velocity_names"],
            "inputs": info["actuator_names"],
            "tangent dx": "q with each quaternion replaced by a rotation vector (3), then v",
            "effort_limits": dynamics.u_upper.tolist()}


class ModelFileExample(Example):
    """CLI adapter: ``hydroilqr solve model --spec problem.toml``."""

    name = "model"
    description = "your own URDF/SDF scene, quadratic cost and start state from a TOML file"

    def add_arguments(self, parser: argparse.ArgumentParser) -> None:
        parser.add_argument("--spec", type=Path, required=True,
                            help="TOML problem file (see 'hydroilqr.examples.model_file')")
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

    def summarize(self, problem: Problem, xs: np.ndarray, us: np.ndarray) -> dict:
        error = problem.dynamics.state_space.diff(xs[-1], problem.terminal_cost.x_nom)
        return {"final_state_error": float(np.linalg.norm(error)),
                "max_input_over_limit": float(np.max(np.abs(us) / problem.dynamics.u_upper))}


EXAMPLE = ModelFileExample()
