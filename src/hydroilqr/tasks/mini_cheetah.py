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

import argparse
from dataclasses import asdict, dataclass, field
from typing import Literal

import numpy as np

from hydroilqr.core.errors import InputError, check_choice
from hydroilqr.costs.base import CostSum
from hydroilqr.costs.frame import FramePositionTerm
from hydroilqr.costs.quadratic import QuadraticRunningCost, QuadraticTerminalCost
from hydroilqr.model.dynamics import DrakeDynamics, DynamicsConfig
from hydroilqr.model.statics import holding_torques
from hydroilqr.models.ground import GROUND_SHAPES, add_ground
from hydroilqr.models.mini_cheetah import (
    BASE_BODY,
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
from hydroilqr.problem import Problem
from hydroilqr.tasks.base import Example, RecedingHorizonSetup

FOOT_BODIES: dict[str, str] = {leg: f"shank_{leg}" for leg in LEGS}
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
        if not np.isfinite(self.v_des):
            raise InputError(f"v_des must be a finite speed in m/s, got {self.v_des!r}")
        if not (np.isfinite(self.ramp_time) and self.ramp_time >= 0):
            raise InputError(f"ramp_time must be a finite duration >= 0 s, got "
                             f"{self.ramp_time!r}")
        for name in ("trot_prior", "trot_period", "swing_height"):
            value = getattr(self, name)
            bound = "> 0" if name == "trot_period" else ">= 0"
            if not (np.isfinite(value) and value >= 0) or (name == "trot_period" and value == 0):
                raise InputError(f"{name} must be finite and {bound}, got {value!r}")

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


#: Trot phase of each foot (fl, fr, hl, hr) on the prior's clock: diagonal pairs together.
TROT_PHASES = (0.0, 0.5, 0.5, 0.0)


def trot_foot_heights(params: MiniCheetahParams, knots: np.ndarray) -> np.ndarray:
    """(len(knots), 4) reference heights of the foot sphere centres on a trot clock.

    Each foot swings during the first half of its cycle (period ``params.trot_period``,
    phase offsets :data:`TROT_PHASES`: fl and hr together, fr and hl half a period later) along
    z = r + h sin(pi s), s in [0, 1) the swing's progress, h = ``params.swing_height``, and
    stands (z = r, the sphere resting on the ground) during the second half: a contact-timing
    and swing-clearance prior of the kind contact-implicit MPC for quadrupeds adds.
    """
    t = np.asarray(knots, dtype=float)[:, None] * params.time_step
    cycle = (t / params.trot_period - np.array(TROT_PHASES)[None, :]) % 1.0
    swing = cycle < 0.5
    lift = params.swing_height * np.sin(np.pi * np.where(swing, 2.0 * cycle, 0.0))
    return FOOT_RADIUS + lift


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
        heights = trot_foot_heights(self.params, np.arange(k0, k0 + n))
        weight = self.params.time_step * self.params.trot_prior * np.array([0.0, 0.0, 1.0])
        zeros = np.zeros(n)
        return [FramePositionTerm(self.dynamics, frame,
                                  np.column_stack([zeros, zeros, heights[:, j]]), weight,
                                  name=f"{leg}_trot_prior")
                for j, (leg, frame) in enumerate(zip(LEGS, FOOT_FRAMES, strict=True))]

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


def foot_slip(dynamics: DrakeDynamics, xs: np.ndarray, contacts: np.ndarray,
              at: Literal["contact", "centre"] = "contact") -> dict[str, float]:
    """Mean horizontal speed (m/s) of each foot's contact point while it carries load.

    The contact point is the foot sphere's lowest point (centre - r z_W), the material point
    at the centre of a shallow contact patch: a foot that rolls without slipping has zero
    speed there although its centre moves (see :func:`contact_point_velocity`). 0 = no slip.

    Args:
        dynamics: The Mini Cheetah system. xs: (>= len(contacts), nx) states.
        contacts: (n, 4) booleans of :func:`foot_contacts` for the first n states.
        at: ``contact`` (the lowest point) or ``centre`` (the sphere centre, which overstates
            slip when the foot rolls).
    """
    check_choice("slip point", at, ("contact", "centre"))
    radius = FOOT_RADIUS if at == "contact" else 0.0
    plant = dynamics.plant
    context = plant.CreateDefaultContext()
    frames = [plant.GetFrameByName(frame) for frame in FOOT_FRAMES]
    speed = np.zeros(contacts.shape)
    for k in range(len(contacts)):
        plant.SetPositionsAndVelocities(context, xs[k])
        for j, frame in enumerate(frames):
            V = frame.CalcSpatialVelocityInWorld(context)
            v = contact_point_velocity(V.translational(), V.rotational(), radius)
            speed[k, j] = np.linalg.norm(v[:2])
    return {leg: float(speed[contacts[:, j], j].mean()) if contacts[:, j].any() else 0.0
            for j, leg in enumerate(LEGS)}


def body_clearance(dynamics: DrakeDynamics, xs: np.ndarray) -> float:
    """Lowest height (m) of the body box's corners above the ground's top (z = 0) over ``xs``.

    Positive: the compliant body box never reached the ground, so its modulus had no effect
    on the run.
    """
    plant, inspector = dynamics.plant, dynamics.scene_graph.model_inspector()
    body = plant.GetBodyByName(BASE_BODY)
    (geometry,) = plant.GetCollisionGeometriesForBody(body)
    half = np.array(inspector.GetShape(geometry).size()) / 2
    signs = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)])
    corners_B = inspector.GetPoseInFrame(geometry).multiply((signs * half).T)  # (3, 8)
    context = plant.CreateDefaultContext()
    lowest = np.inf
    for x in xs:
        plant.SetPositionsAndVelocities(context, x)
        X_WB = plant.EvalBodyPoseInWorld(context, body)
        lowest = min(lowest, float(X_WB.multiply(corners_B)[2].min()))
    return lowest


def contact_point_velocity(v_center: np.ndarray, omega: np.ndarray,
                           radius: float) -> np.ndarray:
    """Velocity (..., 3) of a sphere's lowest point: v_C = v_centre + omega x (-r z_W).

    Args:
        v_center: (..., 3) world velocity of the sphere's centre, m/s.
        omega: (..., 3) world angular velocity of the sphere's body, rad/s.
        radius: Sphere radius r, m.
    """
    offset = np.array([0.0, 0.0, -radius])
    return np.asarray(v_center, float) + np.cross(np.asarray(omega, float), offset)


#: The ``trot_like`` criterion (stated in mpc.json): diagonal pairs in phase and clearly more
#: so than lateral and front/back pairs, every foot both in stance and in swing.
TROT_MIN_DIAGONAL = 0.3
TROT_MARGIN = 0.2
TROT_DUTY_RANGE = (0.2, 0.8)
TROT_CRITERION = (
    f"correlation_diagonal > {TROT_MIN_DIAGONAL} and correlation_diagonal exceeds both "
    f"correlation_lateral and correlation_front_back by more than {TROT_MARGIN}, and every "
    f"duty factor in [{TROT_DUTY_RANGE[0]}, {TROT_DUTY_RANGE[1]}]"
)


def pair_correlations(contacts: np.ndarray) -> dict[str, float]:
    """Pearson correlations of the feet's contact signals, averaged over the pairs of a kind.

    Args:
        contacts: (n, 4) booleans, feet in the order fl, fr, hl, hr.

    Returns:
        ``diagonal`` (fl-hr, fr-hl), ``lateral`` (fl-fr, hl-hr) and ``front_back`` (fl-hl,
        fr-hr), each in [-1, 1]; a pair with a foot that never changes is left out (NaN if
        both are). A trot has diagonal near +1 and the others near -1; a pace has front/back
        near +1, a bound lateral near +1, a pronk all near +1.
    """
    c = _contact_array(contacts).astype(float)

    def corr(i: int, j: int) -> float:
        a, b = c[:, i], c[:, j]
        if a.std() == 0 or b.std() == 0:
            return float("nan")
        return float(np.corrcoef(a, b)[0, 1])

    def mean(values: list[float]) -> float:
        finite = [v for v in values if np.isfinite(v)]
        return float(np.mean(finite)) if finite else float("nan")

    fl, fr, hl, hr = range(4)
    return {"diagonal": mean([corr(fl, hr), corr(fr, hl)]),
            "lateral": mean([corr(fl, fr), corr(hl, hr)]),
            "front_back": mean([corr(fl, hl), corr(fr, hr)])}


def stride_frequency(contacts: np.ndarray, dt: float) -> dict[str, float]:
    """Touchdowns per second of each foot (Hz; 0 with fewer than two touchdowns).

    A touchdown is a step whose foot is loaded after one where it was not; the frequency is
    (touchdowns - 1) / (time from the first to the last), i.e. one over the mean stride period.

    Args:
        contacts: (n, 4) booleans. dt: Time step, s.
    """
    c = _contact_array(contacts)
    out = {}
    for j, leg in enumerate(LEGS):
        downs = np.flatnonzero(c[1:, j] & ~c[:-1, j]) + 1
        span = (downs[-1] - downs[0]) * dt if len(downs) >= 2 else 0.0
        out[leg] = float((len(downs) - 1) / span) if span > 0 else 0.0
    return out


def longest_flight(contacts: np.ndarray, dt: float) -> float:
    """Longest run of consecutive steps with all four feet unloaded, in s.

    Args:
        contacts: (n, 4) booleans. dt: Time step, s.
    """
    flying = ~_contact_array(contacts).any(axis=1)
    longest = run = 0
    for f in flying:
        run = run + 1 if f else 0
        longest = max(longest, run)
    return float(longest * dt)


def trot_like(correlations: dict[str, float], duty_factor: dict[str, float]) -> bool:
    """Whether a gait meets :data:`TROT_CRITERION`."""
    diagonal = correlations["diagonal"]
    others = [correlations["lateral"], correlations["front_back"]]
    lo, hi = TROT_DUTY_RANGE
    return bool(np.isfinite(diagonal) and diagonal > TROT_MIN_DIAGONAL
                and all(not np.isfinite(v) or diagonal > v + TROT_MARGIN for v in others)
                and all(lo <= d <= hi for d in duty_factor.values()))


def gait_metrics(contacts: np.ndarray, dt: float = 0.005) -> dict:
    """Footfall metrics of a gait from its (n, 4) contact booleans (fl, fr, hl, hr).

    Returns duty factors (fraction of steps loaded), pair correlations
    (:func:`pair_correlations`), stride frequencies (:func:`stride_frequency`, Hz), the longest
    flight with all feet off (s) and ``trot_like`` per :data:`TROT_CRITERION`.
    """
    c = _contact_array(contacts)
    duty = {leg: float(c[:, i].mean()) for i, leg in enumerate(LEGS)}
    correlations = pair_correlations(c)
    strides = stride_frequency(c, dt)
    return {
        "duty_factor": duty,
        "correlation_diagonal": correlations["diagonal"],
        "correlation_lateral": correlations["lateral"],
        "correlation_front_back": correlations["front_back"],
        "stride_frequency_hz": strides,
        "stride_frequency_mean_hz": float(np.mean(list(strides.values()))),
        "longest_flight_s": longest_flight(c, dt),
        "trot_like": trot_like(correlations, duty),
        "trot_criterion": TROT_CRITERION,
    }


def _contact_array(contacts: np.ndarray) -> np.ndarray:
    c = np.asarray(contacts)
    if c.ndim != 2 or c.shape[1] != len(LEGS) or len(c) == 0:
        raise InputError(f"contacts must be (n >= 1, 4) booleans (fl, fr, hl, hr), "
                         f"got shape {c.shape}")
    return c.astype(bool)


#: Velocity tracking tolerance: the mean forward velocity over the last second within this
#: fraction of v_des (issue 13).
VELOCITY_TOLERANCE = 0.15


def base_metrics(task: MiniCheetahTask, xs: np.ndarray, last_seconds: float = 1.0,
                 start_seconds: float = 0.5) -> dict:
    """Velocity tracking over the last ``last_seconds``, the start-up, height and uprightness.

    ``velocity_error_last_s`` is |mean forward velocity - v_des| / |v_des| (the absolute
    error if v_des = 0); ``velocity_tracked`` says it is within :data:`VELOCITY_TOLERANCE`.
    ``max_vertical_velocity_start`` is the largest upward base velocity (m/s) in the first
    ``start_seconds`` (a leap shows up there).
    """
    nq = task.dynamics.state_space.nq
    dt = task.params.time_step
    v_des = task.params.v_des
    tail = xs[-round(last_seconds / dt) - 1 :]
    mean_v = float(np.mean(tail[:, nq + 3]))
    error = abs(mean_v - v_des) / abs(v_des) if v_des != 0 else abs(mean_v)
    quat = xs[:, :4]
    # Body z axis in world: third column of R(q); its z component is 1 - 2 (qx^2 + qy^2).
    up = 1.0 - 2.0 * (quat[:, 1] ** 2 + quat[:, 2] ** 2)
    return {
        "mean_forward_velocity_last_s": mean_v,
        "v_des": v_des,
        "velocity_error_last_s": float(error),
        "velocity_tracked": bool(error <= VELOCITY_TOLERANCE),
        "distance": float(xs[-1, 4] - xs[0, 4]),
        "max_vertical_velocity_start": float(
            np.max(xs[: round(start_seconds / dt) + 1, nq + 5])),
        "min_base_height": float(np.min(xs[:, 6])),
        "min_body_up_z": float(np.min(up)),
        "upright": bool(np.min(up) > 0.7 and np.min(xs[:, 6]) > 0.12),
    }


#: After a push: the last ``PUSH_TAIL`` s are where the gait must have resumed, the lateral
#: velocity decayed below ``PUSH_LATERAL_DECAY`` of the push and the forward velocity be back
#: within :data:`VELOCITY_TOLERANCE` of v_des.
PUSH_TAIL = 0.3
PUSH_LATERAL_DECAY = 0.2
PUSH_CRITERION = (
    f"after the push the body stays upright (body z axis's world z > 0.7, base above 0.12 m); "
    f"over the last {PUSH_TAIL} s every foot is both loaded and unloaded, |mean lateral "
    f"velocity| <= {PUSH_LATERAL_DECAY} |push| and the mean forward velocity is within "
    f"{VELOCITY_TOLERANCE:.0%} of v_des"
)


def roll_pitch(quaternions: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Roll and pitch (rad) of (n, 4) unit quaternions (w, x, y, z), z-y-x Euler angles."""
    w, x, y, z = np.asarray(quaternions, float).T
    roll = np.arctan2(2.0 * (w * x + y * z), 1.0 - 2.0 * (x * x + y * y))
    pitch = np.arcsin(np.clip(2.0 * (w * y - z * x), -1.0, 1.0))
    return roll, pitch


def push_metrics(task: MiniCheetahTask, xs: np.ndarray, contacts: np.ndarray, push_time: float,
                 push_lateral: float) -> dict:
    """Recovery from a sideways push of ``push_lateral`` m/s at ``push_time`` s.

    Args:
        task: The gait run's task. xs: (n + 1, nx) executed states at the knots.
        contacts: (n, 4) foot contacts (:func:`foot_contacts`).
        push_time: When the push acted, s. push_lateral: The lateral velocity it added, m/s.

    Returns:
        Peak roll/pitch (deg) and the lowest base height after the push, the peak and final
        (last :data:`PUSH_TAIL` s mean) lateral velocity, the final forward velocity, the gait
        metrics of the last :data:`PUSH_TAIL` s and the verdicts of :data:`PUSH_CRITERION`
        (``recovered`` is all of them).
    """
    dt = task.params.time_step
    nq = task.dynamics.state_space.nq
    k = min(round(push_time / dt), len(xs) - 1)
    tail = round(PUSH_TAIL / dt)
    if len(xs) - 1 - k < tail:
        raise InputError(f"a push at {push_time} s leaves less than {PUSH_TAIL} s of the run "
                         f"({(len(xs) - 1) * dt:g} s) to recover in")
    after = xs[k:]
    roll, pitch = roll_pitch(after[:, :4])
    up = 1.0 - 2.0 * (after[:, 1] ** 2 + after[:, 2] ** 2)
    upright = bool(np.min(up) > 0.7 and np.min(after[:, 6]) > 0.12)
    vy, vx = xs[:, nq + 4], xs[:, nq + 3]
    lateral_end = float(np.mean(vy[-tail - 1 :]))
    forward_end = float(np.mean(vx[-tail - 1 :]))
    v_des = task.params.v_des
    forward_error = abs(forward_end - v_des) / abs(v_des) if v_des != 0 else abs(forward_end)
    last = _contact_array(contacts)[-tail:]
    resumed = bool(np.all(last.any(axis=0) & ~last.all(axis=0)))
    decayed = bool(abs(lateral_end) <= PUSH_LATERAL_DECAY * abs(push_lateral))
    forward = bool(forward_error <= VELOCITY_TOLERANCE)
    tail_gait = gait_metrics(last, dt)
    return {
        "push_time": push_time, "push_lateral_velocity": push_lateral,
        "max_roll_deg_after_push": float(np.degrees(np.max(np.abs(roll)))),
        "max_pitch_deg_after_push": float(np.degrees(np.max(np.abs(pitch)))),
        "min_base_height_after_push": float(np.min(after[:, 6])),
        "peak_lateral_velocity_after_push": float(vy[k:][np.argmax(np.abs(vy[k:]))]),
        "lateral_velocity_end": lateral_end,
        "lateral_drift_after_push": float(xs[-1, 5] - xs[k, 5]),
        "forward_velocity_end": forward_end,
        "forward_error_end": float(forward_error),
        "correlation_diagonal_end": tail_gait["correlation_diagonal"],
        "correlation_lateral_end": tail_gait["correlation_lateral"],
        "correlation_front_back_end": tail_gait["correlation_front_back"],
        "duty_factor_end": tail_gait["duty_factor"],
        "upright_after_push": upright, "gait_resumed": resumed, "lateral_decayed": decayed,
        "forward_recovered": forward, "recovered": upright and resumed and decayed and forward,
        "push_criterion": PUSH_CRITERION,
    }


def gait_summary(task: MiniCheetahTask, xs: np.ndarray, us: np.ndarray,
                 start_seconds: float = 0.5) -> dict:
    """Everything ``mpc`` reports of a gait: base, footfall and slip metrics, the contacts."""
    dt = task.params.time_step
    contacts = foot_contacts(task.dynamics, xs, us)
    return {**base_metrics(task, xs, start_seconds=start_seconds),
            **gait_metrics(contacts, dt),
            "longest_flight_start_s": longest_flight(contacts[: round(start_seconds / dt)], dt),
            "foot_slip_speed": foot_slip(task.dynamics, xs, contacts),
            "foot_centre_speed": foot_slip(task.dynamics, xs, contacts, at="centre"),
            "body_clearance_min_m": body_clearance(task.dynamics, xs),
            "contacts": contacts.astype(int).tolist()}


class MiniCheetahExample(Example):
    """``hydroilqr solve mini-cheetah``: one window from standing (the gait needs ``mpc``)."""

    name = "mini-cheetah"
    filmstrip_follow = True
    description = "Mini Cheetah: one 0.2 s window from standing (use 'hydroilqr mpc' for gaits)"
    mpc_description = ("Mini Cheetah gait discovery: windows (0.2 s by default) solved one "
                       "after another, each shifted and warm-started (--resolves of them)")

    def add_arguments(self, parser: argparse.ArgumentParser) -> None:
        parser.add_argument("--v-des", type=float, default=1.0, help="target speed, m/s (1.0)")
        parser.add_argument("--window", type=int, default=40, help="steps per window (40)")
        parser.add_argument("--ground", choices=GROUND_SHAPES, default="halfspace",
                            help="compliant ground: halfspace (default, ~2x faster) or the "
                                 "paper's 25 x 25 x 1 m box (same pressure field)")
        parser.add_argument("--friction", type=_friction_pair, default=None,
                            metavar="MU_D,MU_S",
                            help="dynamic,static Coulomb friction of the ground and the feet "
                                 "(the paper's 0.5,0.6)")
        parser.add_argument("--body-modulus", type=float, default=BODY_MODULUS, metavar="PA",
                            help="hydroelastic modulus of the compliant body box (1e4 Pa)")
        parser.add_argument("--foot-mesh", type=float, default=FOOT_RESOLUTION_HINT,
                            metavar="M", help="mesh resolution hint of the rigid foot spheres "
                                              "(0.0175 m, the radius; finer is slower)")
        parser.add_argument("--ramp", type=float, default=0.4, metavar="SECONDS",
                            help="raise the target speed linearly from 0 to --v-des over "
                                 "SECONDS (0.4; 0: the paper's step to v_des at t = 0, which "
                                 "starts with a leap)")
        parser.add_argument("--trot-prior", type=float, default=0.0, metavar="W",
                            help="weight of an optional gait-shaping cost: foot heights on a "
                                 "trot clock (0: off, the paper's prior-free problem)")
        parser.add_argument("--trot-period", type=float, default=0.3, metavar="S",
                            help="stride period of the trot prior's clock, s (0.3)")
        parser.add_argument("--swing-height", type=float, default=0.05, metavar="M",
                            help="swing-foot clearance of the trot prior, m (0.05)")

    def build(self, args: argparse.Namespace) -> tuple[Problem, np.ndarray]:
        task = MiniCheetahTask(MiniCheetahParams(
            v_des=args.v_des, contact_approximation=args.contact_approximation,
            builder=_builder(args), ramp_time=args.ramp, **_prior_args(args)))
        return task.window_problem(0, task.x0), task.initial_guess()

    def receding_horizon(self, args: argparse.Namespace) -> RecedingHorizonSetup:
        params = MiniCheetahParams(v_des=args.v_des, window=args.window,
                                   contact_approximation=args.contact_approximation,
                                   builder=_builder(args), ramp_time=args.ramp,
                                   **_prior_args(args))
        task = MiniCheetahTask(params)

        def summarize(xs: np.ndarray, us: np.ndarray) -> dict:
            return gait_summary(task, xs, us)

        def summarize_push(xs: np.ndarray, us: np.ndarray, push) -> dict:
            lateral = push.delta_v[lateral_index]
            return push_metrics(task, xs, foot_contacts(task.dynamics, xs, us), push.time,
                                lateral)

        # The floating base's v = (angular, linear) velocity in the world frame; y is lateral.
        lateral_index = task.dynamics.state_space.rotation_starts[0] + 4
        return RecedingHorizonSetup(task.window_problem, task.x0, task.initial_guess(),
                                    task.dynamics, params.window, asdict(params), summarize,
                                    identity_defaults=asdict(params_from_dict({"builder": {}})),
                                    summarize_push=summarize_push,
                                    lateral_velocity_index=lateral_index,
                                    push_recovery_time=PUSH_TAIL)

    def rebuild(self, params: dict) -> Problem:
        task = MiniCheetahTask(params_from_dict(params))
        return task.window_problem(0, task.x0)

    def tracked_point(self, problem: Problem, xs: np.ndarray) -> np.ndarray:
        return xs[:, 4:7]


def _friction_pair(text: str) -> tuple[float, float]:
    try:
        pair = tuple(float(v) for v in text.split(","))
    except ValueError:
        pair = ()
    if len(pair) != 2:
        raise argparse.ArgumentTypeError(f"expected MU_D,MU_S (two numbers), got {text!r}")
    return pair


def _builder(args: argparse.Namespace) -> MiniCheetahBuilder:
    """The robot and ground of the CLI's flags (the friction is the ground's and the feet's)."""
    friction = {} if args.friction is None else {
        "mu_dynamic": args.friction[0], "mu_static": args.friction[1],
        "robot_friction": args.friction}
    return MiniCheetahBuilder(ground=args.ground, body_modulus=args.body_modulus,
                              foot_resolution_hint=args.foot_mesh, **friction)


def _prior_args(args: argparse.Namespace) -> dict:
    return {"trot_prior": args.trot_prior, "trot_period": args.trot_period,
            "swing_height": args.swing_height}


def params_from_dict(data: dict) -> MiniCheetahParams:
    """Inverse of ``asdict(MiniCheetahParams)``."""
    # Results written before the ground became selectable used the box.
    builder = {"ground": "box", **data["builder"]}
    # ... and before the ramp, the paper's step target.
    return MiniCheetahParams(**{"ramp_time": 0.0, **data,
                                "builder": MiniCheetahBuilder(**builder)})


EXAMPLE = MiniCheetahExample()
