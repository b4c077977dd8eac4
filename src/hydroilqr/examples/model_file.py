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
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from pydrake.math import RigidTransform, RollPitchYaw
from pydrake.multibody.parsing import Parser

from ..costs import (
    CostSum,
    QuadraticRunningCost,
    QuadraticTerminalCost,
    RunningCost,
    StateTerm,
    TerminalCost,
    TerminalCostSum,
)
from ..dynamics import DrakeDynamics, DynamicsConfig
from ..errors import InputError, as_array, as_vector, check_choice
from ..frame_costs import FrameOrientationTerm, FramePositionTerm, frame_names, rpy_quaternion
from ..models.ground import GROUND_SHAPES, add_ground
from ..problem import Problem
from ..statics import gravity_compensation_input
from .base import Example

MODEL_KEYS = ("files", "welds", "time_step", "ground")
PROBLEM_KEYS = ("horizon", "x0", "x_nom", "Q", "R", "Qf", "u_nom", "initial_guess",
                "torque_limits")
GROUND_KEYS = ("shape", "modulus", "dissipation", "mu_dynamic", "mu_static")
WELD_KEYS = ("frame", "xyz", "rpy")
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
    """A compliant ground at z = 0 (see :mod:`hydroilqr.models.ground`)."""

    shape: str = "box"
    modulus: float = 5e6
    dissipation: float = 0.0
    mu_dynamic: float = 0.5
    mu_static: float = 0.6

    def __post_init__(self) -> None:
        check_choice("ground shape", self.shape, GROUND_SHAPES)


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
        spec = tomllib.loads(path.read_text())
    except tomllib.TOMLDecodeError as exc:
        raise InputError(f"{path}: {exc}") from exc
    _table(spec, "top level", ("model", "problem", "cost"))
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
    for item in model.get("welds", []):
        _table(item, "model.welds", WELD_KEYS)
        if "frame" not in item:
            raise InputError("every [model] weld needs a frame")
        welds.append(Weld(item["frame"], tuple(as_vector("weld xyz", item.get("xyz", [0] * 3), 3)),
                          tuple(as_vector("weld rpy", item.get("rpy", [0] * 3), 3))))
    ground = model.get("ground")
    if ground is not None:
        ground = GroundSpec(**_table(ground, "model.ground", GROUND_KEYS))
    return ModelFileBuilder(tuple(model["files"]), tuple(welds), ground)


def dynamics_from_spec(spec: dict, contact_approximation: str = "lagged") -> DrakeDynamics:
    """The system a spec's ``[model]`` table describes."""
    model = spec["model"]
    time_step = _positive("[model] time_step", model.get("time_step", 0.01), float)
    return DrakeDynamics(builder_from_spec(model),
                         DynamicsConfig(time_step, contact_approximation=contact_approximation))


def problem_from_spec(spec: dict, contact_approximation: str = "lagged",
                      horizon: int | None = None) -> tuple[Problem, np.ndarray]:
    """The problem and initial guess (N, nu) a spec describes."""
    prob = spec.get("problem", {})
    dynamics = dynamics_from_spec(spec, contact_approximation)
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
    running, terminal = add_frame_terms(spec.get("cost", {}), dynamics, n, running, terminal)
    limits = bool(prob.get("torque_limits", True))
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
    weights = {k: _number(k, entry.get(k, 0.0)) for k in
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


def _number(name: str, value) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float) or not np.isfinite(value):
        raise InputError(f"{name} must be a number, got {value!r}")
    if value < 0:
        raise InputError(f"{name} must not be negative, got {value!r}")
    return float(value)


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
