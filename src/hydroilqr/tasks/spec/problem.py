"""The problem a spec describes: its dynamics, quadratic and ``[[cost.frame]]`` costs, start
and initial guess; what its terminal cost weights, and the layout ``--describe`` prints."""

from __future__ import annotations

import numpy as np

from hydroilqr.core.errors import (
    MAX_WEIGHT,
    InputError,
    as_array,
    as_vector,
    check_choice,
    real_array,
)
from hydroilqr.costs.base import CostSum, RunningCost, TerminalCost, TerminalCostSum
from hydroilqr.costs.frame import (
    FrameOrientationTerm,
    FramePositionTerm,
    frame_names,
    rpy_quaternion,
)
from hydroilqr.costs.quadratic import QuadraticRunningCost, QuadraticTerminalCost, StateTerm
from hydroilqr.model.dynamics import DrakeDynamics, DynamicsConfig
from hydroilqr.model.selection import overlap_message, self_overlaps
from hydroilqr.model.statics import static_balance_input
from hydroilqr.problem import Problem, check_horizon_fits
from hydroilqr.tasks.spec.builder import builder_from_spec
from hydroilqr.tasks.spec.parse import FRAME_COST_KEYS, _nonnegative, _positive, _table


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
    check_horizon_fits(n, space.nx, space.ndx, nu)  # before the initial guess is tiled
    for key in ("x0", "Q", "Qf"):
        if key not in prob:
            raise InputError(f"[problem] needs {key} (see 'hydroilqr solve model --describe')")
    x0 = as_vector("x0", prob["x0"], space.nx)
    x_nom = as_vector("x_nom", prob.get("x_nom", x0), space.nx)
    check_start(dynamics, x0)

    def inputs(key: str, value) -> np.ndarray:
        if isinstance(value, str):
            check_choice(key, value, ("zero", "gravity"))
            if value == "gravity":
                return static_balance_input(dynamics, x0)
            return np.zeros(nu)
        return as_vector(key, value, nu)

    u_nom = inputs("u_nom", prob.get("u_nom", "zero"))
    guess = prob.get("initial_guess", "zero")
    # A string or nu numbers: held over the horizon; otherwise one row per step.
    held = isinstance(guess, str) or (isinstance(guess, list) and len(guess) == nu
                                      and not any(isinstance(g, list) for g in guess))
    us0 = (np.tile(inputs("initial_guess", guess), (n, 1)) if held
           else as_array("initial_guess", guess, (n, nu)))
    running = QuadraticRunningCost(space, nu, time_step * _weight("Q", prob["Q"]),
                                   time_step * _weight("R", prob.get("R", 0.0)), x_nom, u_nom)
    terminal = QuadraticTerminalCost(space, _weight("Qf", prob["Qf"]), x_nom)
    running, terminal = add_frame_terms(spec.get("cost", {}), dynamics, n, running, terminal)
    bounds = {} if limits else {"u_lower": -np.inf, "u_upper": np.inf}
    problem = Problem(dynamics, x0, n, running, terminal, name="model",
                      metadata={"params": {"spec": spec, "horizon": n,
                                           "contact_approximation": contact_approximation}},
                      **bounds)
    return problem, np.clip(us0, problem.u_lower, problem.u_upper)


def check_start(dynamics: DrakeDynamics, x0: np.ndarray) -> None:
    """Refuses a start state where two bodies of one model instance overlap (vendors' meshes
    of neighbouring links often do): each step would start with a large internal force."""
    overlaps = self_overlaps(dynamics, dynamics.state_space.normalize(x0))
    if overlaps:
        raise InputError(overlap_message(overlaps))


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
    for key, value in weights.items():
        if value > MAX_WEIGHT:  # the cap of Q: beyond it the cost overflows to inf
            raise InputError(f"{key} must be at most {MAX_WEIGHT:.0e}, got {value:.3g}")
    if "target" not in entry and "rotation_target" not in entry:
        raise InputError("needs a target or a rotation_target")
    dt, run, end = dynamics.time_step, [], []
    if "target" in entry:
        target = real_array("target", entry["target"])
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


def _weight(name: str, value):
    """A weight as given (scalar, diagonal list or matrix), checked later by the cost."""
    return real_array(name, value)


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
