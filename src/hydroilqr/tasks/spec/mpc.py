"""A spec in receding horizon (``hydroilqr mpc model --spec X.toml``): the ``[mpc]`` table, the
window problems it defines and the gait summary of a run.

    [mpc]
    window = 40                    # steps per window
    shift = 4                      # steps executed per resolve
    resolves = 100
    iterations = 5                 # iteration cap per resolve
    base_velocity = [0.3, 0, 0]    # world-frame target (vx, vy, wz) of the floating base
    ramp = 0.4                     # s: the target rises linearly from 0 over this time
    [mpc.gait]                     # optional: a gait-clock prior on the feet's heights
    feet = ["FL_FOOT", "FR_FOOT", "HL_FOOT", "HR_FOOT"]   # front-left, front-right, hind-...
    pattern = "trot"               # trot, pace, bound, walk, or one phase offset per foot
    period = 0.3                   # s
    swing_height = 0.04            # m
    weight = 1000.0                # per m^2 s

Each window tracks ``[problem]``'s costs about a moving nominal: ``x_nom`` with the floating
base's position advanced by the integral of the (ramped) target velocity, its yaw by that of
``wz``, and its velocity equal to the target (the Mini Cheetah's rule, :mod:`hydroilqr.tasks.
mini_cheetah.task`). The gait prior (:mod:`hydroilqr.costs.gait`) prices each foot frame's height
against its height at x0 plus the clock's swing lift.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from pydrake.math import RotationMatrix

from hydroilqr.core.errors import InputError, as_vector
from hydroilqr.costs.base import CostSum
from hydroilqr.costs.frame import find_frame
from hydroilqr.costs.gait import GaitClock, foot_height_terms
from hydroilqr.costs.quadratic import (
    InputTerm,
    QuadraticRunningCost,
    QuadraticTerminalCost,
    StateTerm,
)
from hydroilqr.problem import Problem
from hydroilqr.tasks.footfall import foot_forces, gait_metrics, longest_flight
from hydroilqr.tasks.spec.parse import _nonnegative, _positive, _string, _table
from hydroilqr.tasks.spec.problem import add_frame_terms, problem_from_spec

MPC_KEYS = ("window", "shift", "resolves", "iterations", "base_velocity", "ramp", "gait")
GAIT_KEYS = ("feet", "pattern", "period", "swing_height", "weight")
#: A foot is in contact when the ground pushes it with more than this fraction of the robot's
#: weight (a compliant ground reports a surface for a foot that only grazes it).
CONTACT_FRACTION = 0.02
#: Velocity tracking: the mean forward velocity over the last ``TAIL`` s within this fraction.
VELOCITY_TOLERANCE = 0.3
TAIL = 0.5


@dataclass(frozen=True)
class GaitSpec:
    """``[mpc.gait]``: the feet's frames, the clock and the prior's weight (per m^2 s)."""

    feet: tuple[str, ...]
    clock: GaitClock
    weight: float
    pattern: str | None = None


@dataclass(frozen=True)
class MpcSpec:
    """``[mpc]``: window and shift (steps), resolves, iterations per resolve, the floating
    base's target velocity (vx, vy in m/s, wz in rad/s; world frame), its ramp (s), the gait."""

    window: int = 40
    shift: int = 4
    resolves: int = 100
    iterations: int = 5
    base_velocity: tuple[float, float, float] = (0.0, 0.0, 0.0)
    ramp: float = 0.0
    gait: GaitSpec | None = None


def mpc_from_spec(table: dict | None) -> MpcSpec:
    """The ``[mpc]`` table as an :class:`MpcSpec` (its defaults if absent)."""
    table = dict(_table(table or {}, "mpc", MPC_KEYS))
    values = {k: _positive(f"[mpc] {k}", table[k], int)
              for k in ("window", "shift", "resolves", "iterations") if k in table}
    if "base_velocity" in table:
        values["base_velocity"] = tuple(as_vector("[mpc] base_velocity", table["base_velocity"],
                                                  3))
    if "ramp" in table:
        values["ramp"] = _nonnegative("[mpc] ramp", table["ramp"])
    if "gait" in table:
        values["gait"] = _gait(table["gait"])
    spec = MpcSpec(**values)
    if spec.shift > spec.window:
        raise InputError(f"[mpc] shift ({spec.shift}) must not exceed the window "
                         f"({spec.window})")
    return spec


def _gait(table) -> GaitSpec:
    table = _table(table, "mpc.gait", GAIT_KEYS)
    feet = table.get("feet")
    if not isinstance(feet, list) or not feet or not all(isinstance(f, str) for f in feet):
        raise InputError("[mpc.gait] feet must be a list of foot frame names")
    pattern = table.get("pattern", "trot")
    if not isinstance(pattern, str):
        pattern = tuple(as_vector("[mpc.gait] pattern", pattern, len(feet)))
    elif len(feet) != 4:
        raise InputError(f"[mpc.gait] pattern {pattern!r} is for four feet (front-left, "
                         f"front-right, hind-left, hind-right), got {len(feet)}; give one phase "
                         "offset per foot instead")
    clock = GaitClock.pattern(pattern, _positive("[mpc.gait] period", table.get("period", 0.3),
                                                 float),
                              _nonnegative("[mpc.gait] swing_height",
                                           table.get("swing_height", 0.05)))
    return GaitSpec(tuple(_string("[mpc.gait] feet", f) for f in feet), clock,
                    _nonnegative("[mpc.gait] weight", table.get("weight", 0.0)),
                    pattern if isinstance(pattern, str) else None)


def ramped(t: float, ramp: float) -> tuple[float, float]:
    """(fraction of the target speed, distance per unit target speed) at time t, s, for a
    linear ramp over ``ramp`` s (0: the full speed from the start)."""
    if t < ramp:
        return t / ramp, 0.5 * t * t / ramp
    return 1.0, t - 0.5 * ramp


class SpecWindows:
    """The receding-horizon windows of a spec: nominal states, window problems, initial guess
    and the summary of a run.

    Args:
        spec: The spec (as :func:`~hydroilqr.tasks.spec.parse.read_spec` returns it).
        contact_approximation: Drake's discrete contact approximation.
    """

    def __init__(self, spec: dict, contact_approximation: str = "lagged") -> None:
        self.spec = spec
        self.mpc = mpc_from_spec(spec.get("mpc"))
        base, self.us0 = problem_from_spec(spec, contact_approximation, self.mpc.window)
        self.base = base
        self.dynamics = base.dynamics
        self.x0 = base.x0
        terms = {type(t): t for t in base.running_cost.terms if type(t) in (StateTerm,
                                                                             InputTerm)}
        self.Q, self.R, self.u_nom = terms[StateTerm].W, terms[InputTerm].R, terms[InputTerm].u_nom
        self.x_nom = terms[StateTerm].x_nom
        self.Qf = next(t.W for t in base.terminal_cost.terms if isinstance(t, StateTerm))
        self._base_slices = self._floating_base()
        if self.mpc.gait is not None:
            plant = self.dynamics.plant
            context = plant.CreateDefaultContext()
            plant.SetPositionsAndVelocities(context, self.x0)
            self.stance = [find_frame(plant, f).CalcPoseInWorld(context).translation()[2]
                           for f in self.mpc.gait.feet]

    def _floating_base(self) -> tuple[int, int] | None:
        """(position start, velocity start) of the floating base, if the target moves it."""
        plant = self.dynamics.plant
        bases = plant.GetFloatingBaseBodies()
        if not any(self.mpc.base_velocity):
            return None
        if len(bases) != 1:
            raise InputError(f"[mpc] base_velocity needs one floating base, the model has "
                             f"{len(bases)}")
        body = plant.get_body(next(iter(bases)))
        return body.floating_positions_start(), body.floating_velocities_start_in_v()

    @property
    def v_des(self) -> float:
        """The forward (world x) target speed, m/s."""
        return float(self.mpc.base_velocity[0])

    def nominal(self, k: int) -> np.ndarray:
        """x_nom at absolute knot k: the spec's, its floating base moved by the target."""
        x = self.x_nom.copy()
        if self._base_slices is None:
            return x
        q0, v0 = self._base_slices
        nq = self.dynamics.state_space.nq
        speed, distance = ramped(k * self.dynamics.time_step, self.mpc.ramp)
        vx, vy, wz = self.mpc.base_velocity
        x[q0 + 4: q0 + 6] += distance * np.array([vx, vy])
        if wz:
            turn = RotationMatrix.MakeZRotation(wz * distance).ToQuaternion().wxyz()
            w1, v1 = turn[0], turn[1:]
            w2, v2 = x[q0], x[q0 + 1: q0 + 4]
            x[q0: q0 + 4] = np.concatenate([[w1 * w2 - v1 @ v2],
                                            w1 * v2 + w2 * v1 + np.cross(v1, v2)])
        x[nq + v0: nq + v0 + 6] = speed * np.array([0.0, 0.0, wz, vx, vy, 0.0])
        return x

    def window_problem(self, k0: int, x_start: np.ndarray) -> Problem:
        """The window of ``[mpc] window`` steps starting at absolute knot ``k0``."""
        n = self.mpc.window
        space, nu = self.dynamics.state_space, self.dynamics.nu
        running = QuadraticRunningCost(space, nu, self.Q, self.R,
                                       np.stack([self.nominal(k0 + j) for j in range(n)]),
                                       self.u_nom)
        terminal = QuadraticTerminalCost(space, self.Qf, self.nominal(k0 + n))
        running, terminal = add_frame_terms(self.spec.get("cost", {}), self.dynamics, n,
                                            running, terminal)
        gait = self.mpc.gait
        if gait is not None and gait.weight > 0:
            running = CostSum(running, *foot_height_terms(
                self.dynamics, gait.feet, self.stance, gait.clock, gait.weight,
                np.arange(k0, k0 + n)))
        return Problem(self.dynamics, x_start, n, running, terminal, name="model",
                       u_lower=self.base.u_lower, u_upper=self.base.u_upper,
                       metadata={"params": {"spec": self.spec, "k0": k0}})

    def initial_guess(self) -> np.ndarray:
        """(window, nu) the spec's initial guess of the first window."""
        return self.us0

    def summary(self, xs: np.ndarray, us: np.ndarray) -> dict:
        """Base and footfall metrics of a run over the named feet (see :func:`legged_summary`)."""
        feet = self.mpc.gait.feet if self.mpc.gait is not None else ()
        return legged_summary(self, xs, us, feet)


def legged_summary(windows: SpecWindows, xs: np.ndarray, us: np.ndarray, feet) -> dict:
    """What ``mpc model`` reports: the floating base's forward velocity over the last
    :data:`TAIL` s against the target, height and uprightness, and with feet named the
    footfall metrics (contacts: a force above :data:`CONTACT_FRACTION` of the weight)."""
    dynamics, dt = windows.dynamics, windows.dynamics.time_step
    plant = dynamics.plant
    out: dict = {}
    bases = plant.GetFloatingBaseBodies()
    if len(bases) == 1:
        body = plant.get_body(next(iter(bases)))
        q0, v0 = body.floating_positions_start(), body.floating_velocities_start_in_v()
        nq = dynamics.state_space.nq
        tail = xs[-round(TAIL / dt) - 1:]
        mean_v = float(np.mean(tail[:, nq + v0 + 3]))
        v_des = windows.v_des
        error = abs(mean_v - v_des) / abs(v_des) if v_des else abs(mean_v)
        quat = xs[:, q0: q0 + 4]
        up = 1.0 - 2.0 * (quat[:, 1] ** 2 + quat[:, 2] ** 2)
        height = xs[:, q0 + 6]
        out.update({
            "v_des": v_des, "mean_forward_velocity_last_s": mean_v, "tail_s": TAIL,
            "velocity_error_last_s": float(error),
            "velocity_tracked": bool(error <= VELOCITY_TOLERANCE),
            "distance": float(xs[-1, q0 + 4] - xs[0, q0 + 4]),
            "min_base_height": float(np.min(height)), "start_base_height": float(height[0]),
            "min_body_up_z": float(np.min(up)),
            "upright": bool(np.min(up) > 0.7 and np.min(height) > 0.5 * height[0]),
        })
    if feet:
        weight = plant.CalcTotalMass(plant.CreateDefaultContext()) * float(
            np.linalg.norm(plant.gravity_field().gravity_vector()))
        bodies = [find_frame(dynamics.plant, f).body().name() for f in feet]
        contacts = foot_forces(dynamics, xs, us, bodies) > CONTACT_FRACTION * weight
        out["longest_flight_s"] = longest_flight(contacts, dt)
        out["duty_factor"] = {f: float(c) for f, c in zip(feet, contacts.mean(axis=0),
                                                           strict=True)}
        if len(feet) == 4:
            out.update(gait_metrics(contacts, dt, tuple(feet)))
        out["foot_names"] = list(feet)
        out["contacts"] = contacts.astype(int).tolist()
    return out
