"""Whole-arm manipulation: a Kinova Gen3 moves a large ball (Kurtz & Lin, Sec. V-B).

The 7-DoF arm (Robotiq 2F-85 fixed open on the end effector, rigid hydroelastic primitives) pushes
a compliant hollow ball (r = 0.1 m, 0.258 kg, 5e6 Pa, dissipation 5 s/m, friction 0.2/0.3) on a
compliant ground. State x = [q_arm (7), ball quaternion (4), ball position (3), v_arm (7), ball
angular (3), ball linear (3)]; tangent dx replaces the quaternion by a rotation vector (ndx = 26).
dt = 0.01 s and T = 0.5 s (50 knots, 49 steps, as in the authors' code). Costs (paper, running
terms times dt): Q = diag(q_arm 0, ball rotation 0, ball position 100, v_arm 0.1, ball angular
0.1, ball linear 0.1); Qf the same with ball velocities 1.0; R = 0.01 I. x_nom: the arm at its
start pose, the ball at the target, zero velocity. Initial guess: gravity compensation.

Scenarios: ``forward`` (+0.2 m in x), ``left`` (+0.15 m in y), ``lift`` (+0.2 m in z, no penalty
on the ball's horizontal position).

``control_reference``: the paper's R penalizes the whole torque (``zero``), gravity holding torque
included, which pays the arm to lean on the ball; ``gravity`` penalizes the deviation from the
gravity-compensation torque at the start pose instead (as Crocoddyl's examples do). Starting from
gravity compensation, the ``gravity`` cost has no gradient towards contact when the arm does not
touch the ball (left/forward), so ``solve`` first solves the ``zero`` cost as a warm-start stage
unless ``--init`` gives a warm start.

``target_weight``: the terminal ball-position weight (the paper's Qf: 100). With the paper's value
the optimum trades the final miss against the ball-position error along the way (the running term
dominates: left stops 2.5 cm short at a lower cost than plans that reach the target); a larger
value (e.g. 1000) asks for the ball at the target at T.
"""

from __future__ import annotations

import argparse
import math
from dataclasses import asdict, dataclass, field, replace

import numpy as np
from pydrake.geometry import Box, Sphere
from pydrake.math import RigidTransform
from pydrake.multibody.tree import SpatialInertia, UnitInertia

from hydroilqr.core.errors import InputError, check_choice
from hydroilqr.costs.quadratic import QuadraticRunningCost, QuadraticTerminalCost
from hydroilqr.model.contact import ContactProperties
from hydroilqr.model.dynamics import DrakeDynamics, DynamicsConfig
from hydroilqr.model.statics import gravity_compensation_input
from hydroilqr.models.kinova import BASE_LINK, KINOVA_URDF, add_arm_model
from hydroilqr.problem import Problem
from hydroilqr.tasks.base import Example

BALL_BODY = "ball"
CONTROL_REFERENCES: tuple[str, ...] = ("zero", "gravity")
GROUND_SIZE = (25.0, 25.0, 1.0)
PUSH_POSE = (0.0, np.pi / 4 + 0.13, np.pi, 4.4 - 2 * np.pi, 0.0, 1.2, np.pi / 2)
# The authors' wrap pose is [55, 125, 114, 244, 217, 45, 8] deg. Joint 4 is limited to +-2.66 rad,
# so 244 deg is taken as the same angle -116 deg; Drake's joint-limit constraint would otherwise
# throw the arm on the first step.
WRAP_POSE = tuple(np.deg2rad([55.0, 125.0, 114.0, 244.0 - 360.0, 217.0, 45.0, 8.0]))
PAPER_TARGET_WEIGHT = 100.0
PAPER_TIME_STEP = 0.01
PAPER_DURATION = 0.49  # s: 49 steps of 0.01 s, 50 knots


@dataclass(frozen=True)
class BallParams:
    """The ball (paper values): a compliant hollow sphere.

    Attributes:
        radius: m. mass: kg. modulus: hydroelastic modulus, Pa. dissipation: Hunt-Crossley, s/m.
        mu_dynamic, mu_static: friction. resolution_hint: mesh size of the ball, m.
    """

    radius: float = 0.1
    mass: float = 0.258
    modulus: float = 5e6
    dissipation: float = 5.0
    mu_dynamic: float = 0.2
    mu_static: float = 0.3
    resolution_hint: float = 0.05

    def __post_init__(self) -> None:
        for name in ("radius", "mass", "modulus", "resolution_hint"):
            value = getattr(self, name)
            if not (np.isfinite(value) and value > 0):
                raise InputError(f"ball {name} must be positive, got {value!r}")
        if not (np.isfinite(self.dissipation) and self.dissipation >= 0):
            raise InputError(f"ball dissipation must be >= 0, got {self.dissipation!r}")
        if not (0 <= self.mu_dynamic <= self.mu_static and np.isfinite(self.mu_static)):
            raise InputError("ball friction needs 0 <= mu_dynamic <= mu_static")

    def scaled(self, mass: float = 1.0, friction: float = 1.0, modulus: float = 1.0) -> BallParams:
        """A copy with mass, both friction coefficients and modulus multiplied (model mismatch)."""
        return BallParams(self.radius, self.mass * mass, self.modulus * modulus, self.dissipation,
                          self.mu_dynamic * friction, self.mu_static * friction,
                          self.resolution_hint)


@dataclass(frozen=True)
class KinovaBallBuilder:
    """Arm + ball + ground (picklable).

    Attributes:
        ball: Ball parameters.
        ground_friction_scale: Ground friction relative to the ball's (0.7 in the authors' code).
        arm_model: Path of a URDF/SDF arm to use instead of the authored Gen3 + 2F-85; its
            geometry must be rigid hydroelastic and its self-collisions filtered.
        arm_base_link: Body of ``arm_model`` welded to the world.
        base_height: Height of the base weld in m (0: on the ground plane).
        ground_material: Modulus, dissipation and friction (before ``ground_friction_scale``)
            of the ground; None: the ball's, as in the authors' code. A model mismatch of the
            ball sets it to the unchanged ball so that the ground stays as planned.
    """

    ball: BallParams = field(default_factory=BallParams)
    ground_friction_scale: float = 0.7
    arm_model: str | None = None
    arm_base_link: str = BASE_LINK
    base_height: float = 0.0
    ground_material: BallParams | None = None

    def __call__(self, plant, scene_graph) -> None:
        del scene_graph
        path = self.arm_model or KINOVA_URDF
        add_arm_model(plant, path, self.arm_base_link, RigidTransform([0, 0, self.base_height]))
        b = self.ball
        instance = plant.AddModelInstance(BALL_BODY)
        inertia = SpatialInertia(b.mass, np.zeros(3), UnitInertia.HollowSphere(b.radius))
        ball = plant.AddRigidBody(BALL_BODY, instance, inertia)
        props = ContactProperties("compliant", b.modulus, b.resolution_hint, b.dissipation,
                                  b.mu_static, b.mu_dynamic).proximity_properties()
        plant.RegisterCollisionGeometry(ball, RigidTransform(), Sphere(b.radius), "ball", props)
        plant.RegisterVisualGeometry(ball, RigidTransform(), Sphere(b.radius), "ball_visual",
                                     [0.8, 1.0, 0.0, 0.6])
        g = self.ground_material or b
        scale = self.ground_friction_scale
        ground = ContactProperties("compliant", g.modulus, 0.5, g.dissipation,
                                   scale * g.mu_static, scale * g.mu_dynamic).proximity_properties()
        X_WG = RigidTransform([0.0, 0.0, -0.5 * GROUND_SIZE[2]])
        plant.RegisterCollisionGeometry(plant.world_body(), X_WG, Box(*GROUND_SIZE), "ground",
                                        ground)
        plant.RegisterVisualGeometry(plant.world_body(), X_WG, Box(*GROUND_SIZE), "ground_visual",
                                     [0.6, 0.6, 0.6, 1.0])


@dataclass(frozen=True)
class Scenario:
    """A ball-moving task: arm start pose, ball start, target displacement."""

    name: str
    arm_start: tuple[float, ...]
    ball_start: tuple[float, float, float]
    displacement: tuple[float, float, float]
    penalize_horizontal: bool = True

    @property
    def target(self) -> np.ndarray:
        """Target ball position (m)."""
        return np.asarray(self.ball_start) + np.asarray(self.displacement)


SCENARIOS: dict[str, Scenario] = {
    "forward": Scenario("forward", PUSH_POSE, (0.6, 0.0, 0.1), (0.2, 0.0, 0.0)),
    "left": Scenario("left", PUSH_POSE, (0.6, 0.0, 0.1), (0.0, 0.15, 0.0)),
    "lift": Scenario("lift", WRAP_POSE, (0.155, 0.0, 0.1), (0.0, 0.0, 0.2),
                     penalize_horizontal=False),
}


@dataclass(frozen=True)
class KinovaBallParams:
    """Everything that defines one Kinova-ball problem (defaults: the paper's)."""

    scenario: str = "forward"
    time_step: float = PAPER_TIME_STEP
    horizon: int = 49  # T = 0.5 s: 50 knots, as in the authors' code
    contact_approximation: str = "lagged"
    torque_limits: bool = True
    control_reference: str = "zero"
    target_weight: float = PAPER_TARGET_WEIGHT
    builder: KinovaBallBuilder = field(default_factory=KinovaBallBuilder)

    def __post_init__(self) -> None:
        check_choice("scenario", self.scenario, SCENARIOS)
        check_choice("control reference", self.control_reference, CONTROL_REFERENCES)
        if not (np.isfinite(self.target_weight) and self.target_weight > 0):
            raise InputError(f"target weight must be a positive number, got {self.target_weight!r}")


def state_of(dynamics: DrakeDynamics, arm_q, ball_position, ball_quaternion=(1, 0, 0, 0)
             ) -> np.ndarray:
    """x = [q; v] with the arm joints at ``arm_q``, the ball at a pose, everything at rest."""
    plant = dynamics.plant
    start = plant.GetBodyByName(BALL_BODY).floating_positions_start()
    q = np.zeros(plant.num_positions())
    arm = np.ones(plant.num_positions(), dtype=bool)
    arm[start : start + 7] = False
    q[arm] = arm_q
    q[start : start + 4] = ball_quaternion
    q[start + 4 : start + 7] = ball_position
    return np.concatenate([q, np.zeros(plant.num_velocities())])


def cost_weights(scenario: Scenario, target_weight: float = PAPER_TARGET_WEIGHT
                 ) -> tuple[np.ndarray, np.ndarray]:
    """Diagonals of Q and Qf in tangent coordinates (26 entries), before the dt factor.

    ``target_weight`` is Qf's ball-position weight (Q's stays the paper's 100).
    """
    axes = np.array([1.0, 1.0, 1.0] if scenario.penalize_horizontal else [0.0, 0.0, 1.0])
    arm_and_rotation = [0.0] * 10
    velocities = [0.1] * 13
    Q = np.array(arm_and_rotation + list(100.0 * axes) + velocities)
    Qf = np.array(arm_and_rotation + list(target_weight * axes) + [0.1] * 7 + [1.0] * 6)
    return Q, Qf


def make_problem(params: KinovaBallParams | None = None, **changes) -> Problem:
    """The Kinova-ball problem; keyword arguments override :class:`KinovaBallParams` fields."""
    params = replace(params or KinovaBallParams(), **changes)
    scenario = SCENARIOS[params.scenario]
    dynamics = DrakeDynamics(
        params.builder,
        DynamicsConfig(params.time_step, contact_approximation=params.contact_approximation,
                       effort_limits=params.torque_limits),  # else Drake clamps "unlimited" plans
    )
    x0 = state_of(dynamics, scenario.arm_start, scenario.ball_start)
    x_nom = state_of(dynamics, scenario.arm_start, scenario.target)
    Q, Qf = cost_weights(scenario, params.target_weight)
    dt, space = params.time_step, dynamics.state_space
    u_nom = (gravity_compensation_input(dynamics.plant, x0) if params.control_reference == "gravity"
             else np.zeros(dynamics.nu))
    running = QuadraticRunningCost(space, dynamics.nu, dt * Q, dt * 0.01 * np.eye(dynamics.nu),
                                   x_nom, u_nom)
    terminal = QuadraticTerminalCost(space, Qf, x_nom)
    bounds = {} if params.torque_limits else {"u_lower": -np.inf, "u_upper": np.inf}
    return Problem(dynamics, x0, params.horizon, running, terminal, name=f"kinova-{scenario.name}",
                   metadata={"scenario": scenario.name, "target": scenario.target.tolist(),
                             "torque_limits": params.torque_limits, "params": asdict(params)},
                   **bounds)


def params_from_dict(data: dict) -> KinovaBallParams:
    """Inverse of ``asdict(KinovaBallParams)`` (as stored in result metadata)."""
    builder = dict(data["builder"])
    builder["ball"] = BallParams(**builder["ball"])
    if builder.get("ground_material") is not None:
        builder["ground_material"] = BallParams(**builder["ground_material"])
    return KinovaBallParams(**{**data, "builder": KinovaBallBuilder(**builder)})


MISMATCH_KEYS = ("mass", "friction", "modulus")


def gravity_compensation(problem: Problem) -> np.ndarray:
    """Initial guess (N, nu): the actuation that cancels gravity at x0, held for every step."""
    u = gravity_compensation_input(problem.dynamics.plant, problem.x0)
    return np.tile(np.clip(u, problem.u_lower, problem.u_upper), (problem.horizon, 1))


def ball_positions(problem: Problem, xs: np.ndarray) -> np.ndarray:
    """(N+1, 3) ball centre positions along a trajectory."""
    start = problem.dynamics.plant.GetBodyByName(BALL_BODY).floating_positions_start()
    return xs[:, start + 4 : start + 7]


def summarize(problem: Problem, xs: np.ndarray, us: np.ndarray) -> dict:
    """Ball error to target (penalized components), displacement, and torque-limit use."""
    scenario = SCENARIOS[problem.metadata["scenario"]]
    ball = ball_positions(problem, xs)
    error = ball[-1] - scenario.target
    if not scenario.penalize_horizontal:
        error = error * np.array([0.0, 0.0, 1.0])
    limits = problem.dynamics.u_upper
    ratio = np.max(np.abs(us) / limits, axis=0)
    return {
        "scenario": scenario.name,
        "ball_final": ball[-1].tolist(),
        "ball_target": scenario.target.tolist(),
        "ball_error": float(np.linalg.norm(error)),
        "ball_displacement": (ball[-1] - ball[0]).tolist(),
        "max_torque_over_limit": float(np.max(ratio)),
        "joints_over_limit": [int(i) + 1 for i in np.flatnonzero(ratio > 1.0 + 1e-9)],
        "torque_limits": bool(problem.metadata["torque_limits"]),
    }


class KinovaBallExample(Example):
    """CLI adapter: ``hydroilqr solve kinova-ball --scenario forward|left|lift``."""

    name = "kinova-ball"
    description = "Kinova Gen3 moves a large ball with whole-arm contact (forward, left, lift)"

    def add_arguments(self, parser: argparse.ArgumentParser) -> None:
        parser.add_argument("--scenario", choices=tuple(SCENARIOS), default="forward",
                            help="forward (+0.2 m x), left (+0.15 m y) or lift (+0.2 m z)")
        parser.add_argument("--no-torque-limits", action="store_true",
                            help="ignore the arm's effort limits (as the paper did)")
        parser.add_argument("--time-step", type=float, default=PAPER_TIME_STEP,
                            help="planning step dt in s (default 0.01, the paper's)")
        parser.add_argument("--horizon", type=int, default=None,
                            help="number of steps (default: 0.49 s / dt, the paper's 50 knots)")
        parser.add_argument("--control-reference", choices=CONTROL_REFERENCES, default="zero",
                            help="R penalizes the torque (zero, the paper's) or its deviation "
                                 "from gravity compensation (gravity; forward/left first solve "
                                 "the paper's cost unless --init is given)")
        parser.add_argument("--target-weight", type=float, default=PAPER_TARGET_WEIGHT,
                            help="terminal ball-position weight (default 100, the paper's; "
                                 "1000 asks for the ball at the target at T)")
        parser.add_argument("--arm-model", default=None,
                            help="URDF/SDF of another arm (rigid hydroelastic, base 'base_link')")

    def build(self, args: argparse.Namespace) -> tuple[Problem, np.ndarray]:
        builder = KinovaBallBuilder(arm_model=args.arm_model)
        if not (np.isfinite(args.time_step) and args.time_step > 0):
            raise InputError(f"--time-step must be a positive number, got {args.time_step!r}")
        horizon = (args.horizon if args.horizon is not None
                   else max(1, round(PAPER_DURATION / args.time_step)))
        problem = make_problem(scenario=args.scenario, horizon=horizon, time_step=args.time_step,
                               contact_approximation=args.contact_approximation,
                               torque_limits=not args.no_torque_limits,
                               control_reference=args.control_reference,
                               target_weight=args.target_weight, builder=builder)
        return problem, gravity_compensation(problem)

    def warm_start_stages(self, problem: Problem) -> list[Problem]:
        """A finer time step starts from the same problem at the paper's 10 ms (from gravity
        compensation lift stalls at 5 ms); forward/left priced from gravity compensation start
        from the paper's cost (the arm does not touch the ball yet, so theirs has no gradient);
        unlimited lift with a raised target weight starts from the limited plan (it stalls too).
        """
        params = params_from_dict(problem.metadata["params"])
        if params.time_step < PAPER_TIME_STEP * (1 - 1e-9):
            duration = params.horizon * params.time_step
            coarse = make_problem(params, time_step=PAPER_TIME_STEP,
                                  horizon=max(1, math.ceil(duration / PAPER_TIME_STEP - 1e-9)))
            return [*self.warm_start_stages(coarse), coarse]
        if params.control_reference == "gravity" and params.scenario != "lift":
            return [make_problem(params, control_reference="zero",
                                 target_weight=PAPER_TARGET_WEIGHT)]
        if params.scenario == "lift" and not params.torque_limits and (
                params.target_weight > PAPER_TARGET_WEIGHT):
            limited = make_problem(params, torque_limits=True)
            return [*self.warm_start_stages(limited), limited]
        return []

    def summarize(self, problem: Problem, xs: np.ndarray, us: np.ndarray) -> dict:
        return summarize(problem, xs, us)

    def rebuild(self, params: dict) -> Problem:
        return make_problem(params_from_dict(params))

    def target(self, problem: Problem) -> np.ndarray:
        return np.asarray(problem.metadata["target"], dtype=float)

    def tracked_point(self, problem: Problem, xs: np.ndarray) -> np.ndarray:
        return ball_positions(problem, xs)

    def playback_system(self, problem: Problem, time_step: float,
                        mismatch: dict[str, float] | None = None) -> DrakeDynamics:
        """The scene at ``time_step`` with the ball's mass/friction/modulus scaled by 1 + x.

        Only the ball changes: the ground keeps the material it was planned with.
        """
        mismatch = mismatch or {}
        for key in mismatch:
            check_choice("mismatch parameter", key, MISMATCH_KEYS)
        builder = problem.dynamics.builder
        scaled = builder.ball.scaled(**{k: 1.0 + v for k, v in mismatch.items()})
        new_builder = replace(builder, ball=scaled,
                              ground_material=builder.ground_material or builder.ball)
        return DrakeDynamics(new_builder, DynamicsConfig(
            time_step, contact_approximation=problem.dynamics.config.contact_approximation))


EXAMPLE = KinovaBallExample()
