"""Quadruped gait discovery: the Mini Cheetah in receding horizon (Kurtz & Lin, Sec. V-A).

Floating base + 12 actuated joints; rigid hydroelastic foot spheres, a compliant body box
(1e4 Pa), no leg collision, a compliant ground (5e6 Pa, dissipation 0, friction 0.5/0.6; a half
space with the pressure field of the paper's box unless ``ground='box'``);
dt = 5 ms. The robot starts standing (base at 0.29 m, legs at [0, -0.8, 1.6]) with holding torques
from a static balance as the initial guess. Each 0.2 s window (40 steps) tracks x_nom: a level
body whose x advances at v_des, the standing joint angles, base velocity [v_des, 0, 0]. Costs
(paper; running terms times dt) by group (orientation, position, joints, angular velocity, linear
velocity, joint velocity): Q = (2, 1, 0, 0.01, 0.01, 0.01), Qf = (10, 5, 0.1, 1, 1, 0.01),
R = 0.01 I. The paper weights the 4 quaternion entries; on the 3-entry rotation vector of the
tangent space the same small-angle cost is a quarter of that weight (|dq|^2 ~ |theta|^2 / 4).
"""

from __future__ import annotations

import argparse
from dataclasses import asdict, dataclass, field

import numpy as np

from ..costs import QuadraticRunningCost, QuadraticTerminalCost
from ..dynamics import DrakeDynamics, DynamicsConfig
from ..errors import InputError, check_choice
from ..models.ground import GROUND_SHAPES, add_ground
from ..models.mini_cheetah import (
    FOOT_FRAMES,
    LEGS,
    STANDING_BASE_HEIGHT,
    STANDING_LEG_ANGLES,
    add_mini_cheetah,
    standing_state,
)
from ..problem import Problem
from ..statics import holding_torques
from .base import Example, RecedingHorizonSetup

FOOT_BODIES: dict[str, str] = {leg: f"shank_{leg}" for leg in LEGS}
Q_GROUPS = (2.0, 1.0, 0.0, 0.01, 0.01, 0.01)
QF_GROUPS = (10.0, 5.0, 0.1, 1.0, 1.0, 0.01)


@dataclass(frozen=True)
class MiniCheetahBuilder:
    """Robot + ground (picklable). Attributes are the ground's contact parameters and shape
    (``halfspace``, or the paper's ``box``: the same pressure field, see ``models.mini_cheetah``).
    """

    ground_modulus: float = 5e6
    ground_dissipation: float = 0.0
    mu_dynamic: float = 0.5
    mu_static: float = 0.6
    ground: str = "halfspace"

    def __post_init__(self) -> None:
        check_choice("ground shape", self.ground, GROUND_SHAPES)

    def __call__(self, plant, scene_graph) -> None:
        add_mini_cheetah(plant)
        add_ground(plant, self.ground_modulus, self.ground_dissipation, self.mu_dynamic,
                   self.mu_static, self.ground, scene_graph)


@dataclass(frozen=True)
class MiniCheetahParams:
    """One gait run's numbers (defaults: the paper's)."""

    v_des: float = 1.0
    time_step: float = 0.005
    window: int = 40
    contact_approximation: str = "lagged"
    base_height: float = STANDING_BASE_HEIGHT
    builder: MiniCheetahBuilder = field(default_factory=MiniCheetahBuilder)

    def __post_init__(self) -> None:
        if not np.isfinite(self.v_des):
            raise InputError(f"v_des must be a finite speed in m/s, got {self.v_des!r}")


def group_weights(space, groups) -> np.ndarray:
    """Tangent-space diagonal from the six paper groups (orientation weight / 4, see module)."""
    rot, pos, joints, ang, lin, jvel = groups
    nj = space.nv - 6
    return np.concatenate([[rot / 4.0] * 3, [pos] * 3, [joints] * nj, [ang] * 3, [lin] * 3,
                           [jvel] * nj])


class MiniCheetahTask:
    """The model, start state, holding torques and window problems of a gait run."""

    def __init__(self, params: MiniCheetahParams) -> None:
        self.params = params
        self.dynamics = DrakeDynamics(params.builder, DynamicsConfig(
            params.time_step, contact_approximation=params.contact_approximation))
        plant = self.dynamics.plant
        self.x0 = standing_state(plant, params.base_height, STANDING_LEG_ANGLES)
        context = plant.CreateDefaultContext()
        plant.SetPositionsAndVelocities(context, self.x0)
        u_hold, _ = holding_torques(plant, context, FOOT_FRAMES)
        self.u_hold = np.clip(u_hold, self.dynamics.u_lower, self.dynamics.u_upper)
        space = self.dynamics.state_space
        dt = params.time_step
        self.Q = dt * group_weights(space, Q_GROUPS)
        self.Qf = group_weights(space, QF_GROUPS)
        self.R = dt * 0.01 * np.eye(self.dynamics.nu)

    def nominal(self, k: int) -> np.ndarray:
        """x_nom at absolute knot k: standing posture, base x = x0 + v_des t, velocity v_des."""
        x = self.x0.copy()
        nq = self.dynamics.state_space.nq
        x[4] += self.params.v_des * k * self.params.time_step
        x[nq + 3] = self.params.v_des
        return x

    def window_problem(self, k0: int, x_start: np.ndarray) -> Problem:
        """The window of ``params.window`` steps starting at absolute knot ``k0``."""
        n = self.params.window
        space, nu = self.dynamics.state_space, self.dynamics.nu
        running = QuadraticRunningCost(space, nu, self.Q, self.R,
                                       np.stack([self.nominal(k0 + j) for j in range(n)]))
        terminal = QuadraticTerminalCost(space, self.Qf, self.nominal(k0 + n))
        return Problem(self.dynamics, x_start, n, running, terminal, name="mini-cheetah",
                       metadata={"params": asdict(self.params), "k0": k0})

    def initial_guess(self) -> np.ndarray:
        """Holding torques for every step of the first window."""
        return np.tile(self.u_hold, (self.params.window, 1))


def foot_forces(dynamics: DrakeDynamics, xs: np.ndarray, us: np.ndarray) -> np.ndarray:
    """(len(us), 4) vertical ground force (N) on each foot (fl, fr, hl, hr) at each step."""
    body_leg = {body: i for i, body in enumerate(FOOT_BODIES.values())}
    out = np.zeros((len(us), len(LEGS)))
    for k in range(len(us)):
        for a, b, _, force in dynamics.contact_forces(xs[k], us[k]):
            for name in (a, b):
                if name in body_leg:
                    out[k, body_leg[name]] += abs(force[2])
    return out


def foot_contacts(dynamics: DrakeDynamics, xs: np.ndarray, us: np.ndarray,
                  threshold: float = 2.0) -> np.ndarray:
    """(len(us), 4) booleans: each foot carries more than ``threshold`` N at that step.

    A force threshold, not mere geometric overlap: a compliant ground reports a contact surface
    for a foot that only grazes it.
    """
    return foot_forces(dynamics, xs, us) > threshold


def foot_slip(dynamics: DrakeDynamics, xs: np.ndarray, contacts: np.ndarray) -> dict[str, float]:
    """Mean horizontal speed (m/s) of each foot while it carries load (0 = no slipping)."""
    plant = dynamics.plant
    context = plant.CreateDefaultContext()
    speed = np.zeros(contacts.shape)
    for k in range(len(contacts)):
        plant.SetPositionsAndVelocities(context, xs[k])
        for j, frame in enumerate(FOOT_FRAMES):
            v = plant.GetFrameByName(frame).CalcSpatialVelocityInWorld(context).translational()
            speed[k, j] = np.linalg.norm(v[:2])
    return {leg: float(speed[contacts[:, j], j].mean()) if contacts[:, j].any() else 0.0
            for j, leg in enumerate(LEGS)}


def gait_metrics(contacts: np.ndarray) -> dict:
    """Duty factor per foot and contact correlations of diagonal, lateral and front/back pairs.

    A trot has diagonal feet (fl-hr, fr-hl) in phase (correlation near +1) and the other pairs
    out of phase (negative correlation).
    """
    c = contacts.astype(float)

    def corr(i: int, j: int) -> float:
        a, b = c[:, i], c[:, j]
        if a.std() == 0 or b.std() == 0:
            return float("nan")
        return float(np.corrcoef(a, b)[0, 1])

    def mean(values: list[float]) -> float:
        finite = [v for v in values if np.isfinite(v)]
        return float(np.mean(finite)) if finite else float("nan")

    fl, fr, hl, hr = range(4)
    diagonal = mean([corr(fl, hr), corr(fr, hl)])
    lateral = mean([corr(fl, fr), corr(hl, hr)])
    front_back = mean([corr(fl, hl), corr(fr, hr)])
    others = [v for v in (lateral, front_back) if np.isfinite(v)]
    return {
        "duty_factor": {leg: float(c[:, i].mean()) for i, leg in enumerate(LEGS)},
        "correlation_diagonal": diagonal,
        "correlation_lateral": lateral,
        "correlation_front_back": front_back,
        "trot_like": bool(np.isfinite(diagonal) and diagonal > 0.3
                          and all(diagonal > v for v in others)),
    }


def base_metrics(task: MiniCheetahTask, xs: np.ndarray, last_seconds: float = 1.0) -> dict:
    """Mean forward velocity over the last ``last_seconds``, height range, and upright check."""
    nq = task.dynamics.state_space.nq
    dt = task.params.time_step
    tail = xs[-round(last_seconds / dt) - 1 :]
    quat = xs[:, :4]
    # Body z axis in world: third column of R(q); its z component is 1 - 2 (qx^2 + qy^2).
    up = 1.0 - 2.0 * (quat[:, 1] ** 2 + quat[:, 2] ** 2)
    return {
        "mean_forward_velocity_last_s": float(np.mean(tail[:, nq + 3])),
        "v_des": task.params.v_des,
        "distance": float(xs[-1, 4] - xs[0, 4]),
        "min_base_height": float(np.min(xs[:, 6])),
        "min_body_up_z": float(np.min(up)),
        "upright": bool(np.min(up) > 0.7 and np.min(xs[:, 6]) > 0.12),
    }


class MiniCheetahExample(Example):
    """``hydroilqr solve mini-cheetah``: one window from standing (the gait needs ``mpc``)."""

    name = "mini-cheetah"
    description = "Mini Cheetah: one 0.2 s window from standing (use 'hydroilqr mpc' for gaits)"
    mpc_description = ("Mini Cheetah gait discovery: windows (0.2 s by default) solved one "
                       "after another, each shifted and warm-started (--resolves of them)")

    def add_arguments(self, parser: argparse.ArgumentParser) -> None:
        parser.add_argument("--v-des", type=float, default=1.0, help="target speed, m/s (1.0)")
        parser.add_argument("--window", type=int, default=40, help="steps per window (40)")
        parser.add_argument("--ground", choices=GROUND_SHAPES, default="halfspace",
                            help="compliant ground: halfspace (default, ~2x faster) or the "
                                 "paper's 25 x 25 x 1 m box (same pressure field)")

    def build(self, args: argparse.Namespace) -> tuple[Problem, np.ndarray]:
        task = MiniCheetahTask(MiniCheetahParams(
            v_des=args.v_des, contact_approximation=args.contact_approximation,
            builder=MiniCheetahBuilder(ground=args.ground)))
        return task.window_problem(0, task.x0), task.initial_guess()

    def receding_horizon(self, args: argparse.Namespace) -> RecedingHorizonSetup:
        params = MiniCheetahParams(v_des=args.v_des, window=args.window,
                                   contact_approximation=args.contact_approximation,
                                   builder=MiniCheetahBuilder(ground=args.ground))
        task = MiniCheetahTask(params)

        def summarize(xs: np.ndarray, us: np.ndarray) -> dict:
            contacts = foot_contacts(task.dynamics, xs, us)
            return {**base_metrics(task, xs), **gait_metrics(contacts),
                    "foot_slip_speed": foot_slip(task.dynamics, xs, contacts),
                    "contacts": contacts.astype(int).tolist()}

        return RecedingHorizonSetup(task.window_problem, task.x0, task.initial_guess(),
                                    task.dynamics, params.window, asdict(params), summarize)

    def rebuild(self, params: dict) -> Problem:
        task = MiniCheetahTask(params_from_dict(params))
        return task.window_problem(0, task.x0)

    def tracked_point(self, problem: Problem, xs: np.ndarray) -> np.ndarray:
        return xs[:, 4:7]


def params_from_dict(data: dict) -> MiniCheetahParams:
    """Inverse of ``asdict(MiniCheetahParams)``."""
    # Results written before the ground became selectable used the box.
    builder = {"ground": "box", **data["builder"]}
    return MiniCheetahParams(**{**data, "builder": MiniCheetahBuilder(**builder)})


EXAMPLE = MiniCheetahExample()
