"""Quadruped gait discovery: the Mini Cheetah in receding horizon (Kurtz & Lin, Sec. V-A).

Floating base + 12 actuated joints; rigid hydroelastic foot spheres, a compliant body box
(1e4 Pa), no leg collision, a compliant ground (5e6 Pa, dissipation 0, friction 0.5/0.6; a half
space with the pressure field of the paper's box unless ``ground='box'``);
dt = 5 ms. The robot starts standing (base at 0.29 m, legs at [0, -0.8, 1.6]) with holding torques
from a static balance as the initial guess. Each 0.2 s window (40 steps) tracks x_nom: a level
body whose x advances at v_des, the standing joint angles, base velocity [v_des, 0, 0] (by
default the target speed is ramped up from 0 over 0.4 s; the paper's starts at v_des). Costs
(paper; running terms times dt) by group (orientation, position, joints, angular velocity, linear
velocity, joint velocity): Q = (2, 1, 0, 0.01, 0.01, 0.01), Qf = (10, 5, 0.1, 1, 1, 0.01),
R = 0.01 I. The paper weights the 4 quaternion entries; on the 3-entry rotation vector of the
tangent space the same small-angle cost is a quarter of that weight (|dq|^2 ~ |theta|^2 / 4).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field

import numpy as np

from hydroilqr.core.errors import MAX_WEIGHT, InputError, check_choice, positive_int
from hydroilqr.costs.base import CostSum
from hydroilqr.costs.frame import FramePositionTerm
from hydroilqr.costs.gait import GAIT_PATTERNS, GaitClock, foot_height_terms
from hydroilqr.costs.quadratic import QuadraticRunningCost, QuadraticTerminalCost
from hydroilqr.model.contact import ContactProperties
from hydroilqr.model.dynamics import DrakeDynamics, DynamicsConfig
from hydroilqr.model.statics import holding_torques
from hydroilqr.models.ground import GROUND_SHAPES, add_ground
from hydroilqr.models.mini_cheetah import (
    BODY_MODULUS,
    FOOT_FRAMES,
    FOOT_RADIUS,
    FOOT_RESOLUTION_HINT,
    LEGS,
    ROBOT_FRICTION,
    STANDING_BASE_HEIGHT,
    STANDING_LEG_ANGLES,
    add_mini_cheetah,
    check_contact_properties,
    set_contact_properties,
    standing_state,
)
from hydroilqr.problem import Problem, check_horizon_fits

#: Bounds of the run's numbers, far past the robot (3.7 m/s at most, legs 0.4 m long) and far
#: below where the targets or the prior's cost overflow. The prior's weight has Q's cap.
MAX_SPEED, MAX_DURATION, MAX_SWING = 100.0, 1e4, 10.0
Q_GROUPS = (2.0, 1.0, 0.0, 0.01, 0.01, 0.01)
QF_GROUPS = (10.0, 5.0, 0.1, 1.0, 1.0, 0.01)


@dataclass(frozen=True)
class MiniCheetahBuilder:
    """Robot + ground (picklable).

    Attributes:
        ground_modulus, ground_dissipation, mu_dynamic, mu_static: the ground's contact
            parameters (Pa, s/m, friction).
        ground: ``halfspace``, or the paper's ``box`` (the same pressure field, see
            ``models.mini_cheetah``).
        body_modulus: Modulus of the robot's compliant body box, Pa (the paper's 1e4).
        foot_resolution_hint: Mesh size of the rigid foot spheres, m (the radius, 0.0175).
        robot_friction: (dynamic, static) friction of the feet and body (0.5, 0.6). Drake
            combines two coefficients as 2 a b / (a + b): set it equal to the ground's for a
            contact with the ground's coefficients.
    """

    ground_modulus: float = 5e6
    ground_dissipation: float = 0.0
    mu_dynamic: float = 0.5
    mu_static: float = 0.6
    ground: str = "halfspace"
    body_modulus: float = BODY_MODULUS
    foot_resolution_hint: float = FOOT_RESOLUTION_HINT
    robot_friction: tuple[float, float] = ROBOT_FRICTION

    def __post_init__(self) -> None:
        check_choice("ground shape", self.ground, GROUND_SHAPES)
        check_contact_properties(self.body_modulus, self.foot_resolution_hint,
                                 self.robot_friction)
        try:  # the ground's numbers now, not while the plant is built
            ContactProperties("compliant", self.ground_modulus, None, self.ground_dissipation,
                              self.mu_static, self.mu_dynamic)
        except InputError as exc:
            raise InputError(f"ground {exc}") from exc
        # From JSON a pair comes back as a list; a tuple keeps the builder hashable.
        object.__setattr__(self, "robot_friction", tuple(self.robot_friction))

    def __call__(self, plant, scene_graph) -> None:
        model = add_mini_cheetah(plant)
        set_contact_properties(plant, scene_graph, model, body_modulus=self.body_modulus,
                               foot_resolution_hint=self.foot_resolution_hint,
                               friction=self.robot_friction)
        add_ground(plant, self.ground_modulus, self.ground_dissipation, self.mu_dynamic,
                   self.mu_static, self.ground, scene_graph)


@dataclass(frozen=True)
class MiniCheetahParams:
    """One gait run's numbers (defaults: the paper's, except the ramped start).

    Attributes:
        v_des: Target forward speed, m/s.
        time_step: Planning step, s. window: Steps per window.
        contact_approximation: Drake's discrete contact approximation.
        base_height: Start height of the body origin, m.
        ramp_time: Seconds over which the target velocity rises linearly from 0 to v_des (the
            target position is its integral). 0, the paper's target, asks for v_des from the
            start: its first windows are solved by a leap (vertical velocity 1.35 m/s, 0.25 s
            with all feet off at 1 m/s); the default 0.4 s has no flight phase (measured, see
            README).
        builder: Robot and ground.
        trot_prior: Weight w (per m^2 s) of the optional gait-shaping cost, 0 (the paper's
            prior-free problem) to leave it out: 0.5 w dt (z_foot - z_ref)^2 per foot and knot,
            with z_ref from :func:`trot_foot_heights` (see there).
        trot_period: Stride period of the prior's trot clock, s.
        swing_height: Peak clearance of the prior's swing feet, m.
    """

    v_des: float = 1.0
    time_step: float = 0.005
    window: int = 40
    contact_approximation: str = "lagged"
    base_height: float = STANDING_BASE_HEIGHT
    builder: MiniCheetahBuilder = field(default_factory=MiniCheetahBuilder)
    ramp_time: float = 0.4
    trot_prior: float = 0.0
    trot_period: float = 0.3
    swing_height: float = 0.05

    def __post_init__(self) -> None:
        positive_int("window", self.window)
        if not (np.isfinite(self.v_des) and abs(self.v_des) <= MAX_SPEED):
            raise InputError(f"v_des must be a speed within +-{MAX_SPEED:g} m/s, got "
                             f"{self.v_des!r}")
        if not (np.isfinite(self.ramp_time) and 0 <= self.ramp_time <= MAX_DURATION):
            raise InputError(f"ramp_time must be a duration in [0, {MAX_DURATION:g}] s, got "
                             f"{self.ramp_time!r}")
        for name, most in (("trot_prior", MAX_WEIGHT), ("trot_period", MAX_DURATION),
                           ("swing_height", MAX_SWING)):
            value = getattr(self, name)
            bound = "> 0" if name == "trot_period" else ">= 0"
            if (not (np.isfinite(value) and 0 <= value <= most)
                    or (name == "trot_period" and value == 0)):
                raise InputError(f"{name} must be {bound} and at most {most:g}, got {value!r}")

    def target_velocity(self, k: int) -> float:
        """Target forward speed (m/s) at absolute knot k."""
        t = k * self.time_step
        return self.v_des * t / self.ramp_time if t < self.ramp_time else self.v_des

    def target_distance(self, k: int) -> float:
        """Target forward displacement (m) at knot k: the integral of the target speed."""
        t = k * self.time_step
        if t < self.ramp_time:
            return 0.5 * self.v_des * t * t / self.ramp_time
        # Written so that ramp_time = 0 gives v_des k dt bit for bit (earlier results).
        return self.v_des * k * self.time_step - 0.5 * self.v_des * self.ramp_time


def params_from_dict(data: dict) -> MiniCheetahParams:
    """Inverse of ``asdict(MiniCheetahParams)``."""
    # Results written before the ground became selectable used the box.
    builder = {"ground": "box", **data["builder"]}
    # ... and before the ramp, the paper's step target.
    return MiniCheetahParams(**{"ramp_time": 0.0, **data,
                                "builder": MiniCheetahBuilder(**builder)})


#: Trot phase of each foot (fl, fr, hl, hr) on the prior's clock: diagonal pairs together.
TROT_PHASES = GAIT_PATTERNS["trot"]


def trot_clock(params: MiniCheetahParams) -> GaitClock:
    """The trot prior's clock: period ``params.trot_period``, swing height
    ``params.swing_height``, phases :data:`TROT_PHASES`, half of each cycle in swing."""
    return GaitClock(params.trot_period, TROT_PHASES, params.swing_height, 0.5)


def trot_foot_heights(params: MiniCheetahParams, knots: np.ndarray) -> np.ndarray:
    """(len(knots), 4) reference heights of the foot sphere centres on a trot clock.

    Each foot swings during the first half of its cycle (period ``params.trot_period``,
    phase offsets :data:`TROT_PHASES`: fl and hr together, fr and hl half a period later) along
    z = r + h sin(pi s), s in [0, 1) the swing's progress, h = ``params.swing_height``, and
    stands (z = r, the sphere resting on the ground) during the second half: the gait-clock
    prior of :mod:`hydroilqr.costs.gait`.
    """
    t = np.asarray(knots, dtype=float) * params.time_step
    return FOOT_RADIUS + trot_clock(params).lift(t)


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
        space = self.dynamics.state_space
        check_horizon_fits(params.window, space.nx, space.ndx, self.dynamics.nu, "window")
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
        """x_nom at absolute knot k: standing posture, base x = x0 + v_des t, velocity v_des
        (during ``params.ramp_time`` the ramped speed and its integral)."""
        x = self.x0.copy()
        nq = self.dynamics.state_space.nq
        x[4] += self.params.target_distance(k)
        x[nq + 3] = self.params.target_velocity(k)
        return x

    def window_problem(self, k0: int, x_start: np.ndarray) -> Problem:
        """The window of ``params.window`` steps starting at absolute knot ``k0``."""
        n = self.params.window
        space, nu = self.dynamics.state_space, self.dynamics.nu
        running = QuadraticRunningCost(space, nu, self.Q, self.R,
                                       np.stack([self.nominal(k0 + j) for j in range(n)]))
        if self.params.trot_prior > 0:
            running = CostSum(running, *self.trot_prior_terms(k0))
        terminal = QuadraticTerminalCost(space, self.Qf, self.nominal(k0 + n))
        return Problem(self.dynamics, x_start, n, running, terminal, name="mini-cheetah",
                       metadata={"params": asdict(self.params), "k0": k0})

    def trot_prior_terms(self, k0: int) -> list[FramePositionTerm]:
        """The gait-shaping terms of the window at knot ``k0`` (one per foot, z only)."""
        n = self.params.window
        return foot_height_terms(self.dynamics, FOOT_FRAMES, [FOOT_RADIUS] * len(FOOT_FRAMES),
                                 trot_clock(self.params), self.params.trot_prior,
                                 np.arange(k0, k0 + n),
                                 [f"{leg}_trot_prior" for leg in LEGS])

    def initial_guess(self) -> np.ndarray:
        """Holding torques for every step of the first window."""
        return np.tile(self.u_hold, (self.params.window, 1))
