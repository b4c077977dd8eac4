"""Small picklable test systems (module-level so worker processes can rebuild them)."""

from __future__ import annotations

import pickle
from dataclasses import dataclass

import numpy as np
from pydrake.geometry import (
    AddCompliantHydroelasticPropertiesForHalfSpace,
    AddContactMaterial,
    AddRigidHydroelasticProperties,
    Box,
    HalfSpace,
    ProximityProperties,
    Sphere,
)
from pydrake.math import RigidTransform
from pydrake.multibody.plant import CoulombFriction
from pydrake.multibody.tree import PrismaticJoint, RevoluteJoint, SpatialInertia

from hydroilqr.core.errors import DynamicsError
from hydroilqr.core.state import StateSpace
from hydroilqr.derivatives.methods import Differentiator


@dataclass(frozen=True)
class DoubleIntegrator:
    """A point mass on a frictionless rail, actuated: x_{k+1} = A x_k + B u_k exactly."""

    mass: float = 2.0
    axes: int = 1

    def __call__(self, plant, scene_graph) -> None:
        del scene_graph
        parent = plant.world_frame()
        for i in range(self.axes):
            inertia = SpatialInertia.SolidSphereWithMass(self.mass, 0.01)
            body = plant.AddRigidBody(f"mass{i}", inertia)
            axis = np.eye(3)[i]
            joint = plant.AddJoint(PrismaticJoint(f"slider{i}", parent, body.body_frame(), axis))
            plant.AddJointActuator(f"force{i}", joint)
            parent = body.body_frame()


def linear_matrices(mass: float, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """A, B of a single-axis DoubleIntegrator under Drake's semi-implicit Euler step."""
    A = np.array([[1.0, dt], [0.0, 1.0]])
    B = np.array([[dt * dt / mass], [dt / mass]])
    return A, B


@dataclass(frozen=True)
class FloatingBodyOnGround:
    """A free rigid box with an actuated pendulum, resting on a compliant ground."""

    ground_modulus: float = 1e6

    def __call__(self, plant, scene_graph) -> None:
        del scene_graph
        box = plant.AddRigidBody("box", SpatialInertia.SolidBoxWithMass(1.5, 0.3, 0.2, 0.1))
        props = ProximityProperties()
        AddRigidHydroelasticProperties(0.1, props)
        AddContactMaterial(friction=CoulombFriction(0.6, 0.5), properties=props)
        plant.RegisterCollisionGeometry(box, RigidTransform(), Box(0.3, 0.2, 0.1), "box", props)
        arm = plant.AddRigidBody("arm", SpatialInertia.SolidSphereWithMass(0.3, 0.05))
        plant.AddJoint(
            RevoluteJoint("hinge", box.body_frame(), arm.body_frame(), [0.0, 1.0, 0.0])
        )
        plant.AddJointActuator("hinge_motor", plant.GetJointByName("hinge"))
        ground = ProximityProperties()
        AddCompliantHydroelasticPropertiesForHalfSpace(1.0, self.ground_modulus, ground)
        AddContactMaterial(dissipation=2.0, friction=CoulombFriction(0.6, 0.5), properties=ground)
        plant.RegisterCollisionGeometry(plant.world_body(), RigidTransform(), HalfSpace(),
                                        "ground", ground)


@dataclass(frozen=True)
class NonHydroelasticPair:
    """A sphere without hydroelastic properties dropped on a rigid box: unsupported when strict
    (``rigid``: a rigid sphere, a pair strict hydroelastic contact cannot compute either)."""

    rigid: bool = False

    def __call__(self, plant, scene_graph) -> None:
        del scene_graph
        ball = plant.AddRigidBody("ball", SpatialInertia.SolidSphereWithMass(1.0, 0.1))
        plain = ProximityProperties()
        if self.rigid:
            AddRigidHydroelasticProperties(0.1, plain)
        AddContactMaterial(friction=CoulombFriction(0.5, 0.5), properties=plain)
        plant.RegisterCollisionGeometry(ball, RigidTransform(), Sphere(0.1), "ball", plain)
        rigid = ProximityProperties()
        AddRigidHydroelasticProperties(0.1, rigid)
        plant.RegisterCollisionGeometry(plant.world_body(), RigidTransform([0, 0, -0.5]),
                                        Box(2, 2, 1), "floor", rigid)
        joint = plant.AddJoint(PrismaticJoint("lift", plant.world_frame(), ball.body_frame(),
                                              [0.0, 0.0, 1.0]))
        plant.AddJointActuator("lift", joint)


class FakeDynamics:
    """A cheap system with the interface the solver uses (no Drake), for control-flow tests.

    x_{k+1} = A x_k + B u_k + dt * c * [0, sin(x_k[0])] (per position/velocity pair): linear for
    c = 0, mildly nonlinear otherwise, so Newton steps are exact or nearly so. ``step`` raises
    :class:`DynamicsError` like Drake's contact solver would whenever |u| exceeds
    ``fail_above``. Picklable, so line-search trials can run on a pool.
    """

    def __init__(self, pairs: int = 1, dt: float = 0.1, mass: float = 2.0, c: float = 0.0,
                 fail_above: float = np.inf, u_lower=-np.inf, u_upper=np.inf) -> None:
        A1, B1 = linear_matrices(mass, dt)
        self.A = np.kron(np.eye(pairs), A1)
        self.B = np.kron(np.eye(pairs), B1)
        self.state_space = StateSpace(pairs, pairs)
        self.nx = self.ndx = 2 * pairs
        self.nu = pairs
        self.time_step = dt
        self.c = c
        self.fail_above = fail_above
        self.u_lower = np.full(pairs, u_lower, dtype=float)
        self.u_upper = np.full(pairs, u_upper, dtype=float)
        # What parallel.system_from_recipe rebuilds in a worker: cls(builder, config).
        self.recipe = pickle.dumps((_rebuild_fake, (pairs, dt, mass, c, fail_above), None))

    def _drift(self, x: np.ndarray) -> np.ndarray:
        out = np.zeros(self.nx)
        out[1::2] = self.time_step * self.c * np.sin(x[0::2])
        return out

    def step(self, x, u) -> np.ndarray:
        if np.max(np.abs(u)) > self.fail_above:
            raise DynamicsError("solver failed to converge (fake)")
        return self.A @ x + self.B @ u + self._drift(x)

    def rollout(self, x0, us) -> np.ndarray:
        xs = np.empty((len(us) + 1, self.nx))
        xs[0] = x0
        for k, u in enumerate(us):
            xs[k + 1] = self.step(xs[k], u)
        return xs

    def jacobians_at(self, x) -> tuple[np.ndarray, np.ndarray]:
        """Exact (A_k, B_k) at state x."""
        A = self.A.copy()
        for i in range(self.nu):
            A[2 * i + 1, 2 * i] += self.time_step * self.c * np.cos(x[2 * i])
        return A, self.B.copy()


def _rebuild_fake(args: tuple, config: None) -> FakeDynamics:
    del config
    return FakeDynamics(*args)


class FakeJacobian(Differentiator):
    """Exact Jacobians of a :class:`FakeDynamics`, with B multiplied by ``scale``.

    1: exact; 0.4: the model underrates the inputs, so full steps overshoot; -1: every model
    step goes uphill; 0: Q_uu = R, singular when R = 0.
    """

    name = "exact"

    def __init__(self, scale: float = 1.0) -> None:
        self.scale = scale
        self.calls = 0

    def knot(self, dynamics, x, u, x_next):
        A, B = dynamics.jacobians_at(x)
        return A, self.scale * B

    def jacobians(self, dynamics, xs, us, knots=None):
        self.calls += 1
        return super().jacobians(dynamics, xs, us, knots)


@dataclass(frozen=True)
class SpinningBody:
    """A free box in zero gravity with an actuated hinge whose arm sits on the hinge's axis
    (so spinning the box about a principal axis leaves the hinge unloaded); no contact."""

    def __call__(self, plant, scene_graph) -> None:
        del scene_graph
        plant.mutable_gravity_field().set_gravity_vector([0.0, 0.0, 0.0])
        box = plant.AddRigidBody("box", SpatialInertia.SolidBoxWithMass(1.5, 0.3, 0.2, 0.1))
        arm = plant.AddRigidBody("arm", SpatialInertia.SolidSphereWithMass(0.3, 0.05))
        plant.AddJoint(
            RevoluteJoint("hinge", box.body_frame(), arm.body_frame(), [0.0, 1.0, 0.0])
        )
        plant.AddJointActuator("hinge_motor", plant.GetJointByName("hinge"))


def tiny_problem(k0: int, x_start: np.ndarray):
    """A 6-knot window on :class:`DoubleIntegrator` (dt 50 ms) towards a target that moves with
    the absolute knot ``k0``: the checkpoint and run-record tests' receding horizon."""
    from hydroilqr import (
        DrakeDynamics,
        DynamicsConfig,
        Problem,
        QuadraticRunningCost,
        QuadraticTerminalCost,
    )

    dynamics = DrakeDynamics(DoubleIntegrator(), DynamicsConfig(0.05))
    space = dynamics.state_space
    target = np.array([1.0 + 0.01 * k0, 0.0])
    return Problem(dynamics, x_start, 6,
                   QuadraticRunningCost(space, 1, np.eye(2), 0.1 * np.eye(1), target),
                   QuadraticTerminalCost(space, 10 * np.eye(2), target))


def hinge_problem(k0: int, x_start: np.ndarray, window: int = 8):
    """A window of a receding horizon on :class:`FloatingBodyOnGround` (dt 10 ms): the box on
    the ground swings its arm towards an angle that moves with the absolute knot ``k0``. In
    contact, so every knot's Jacobians differ."""
    from hydroilqr import (
        DrakeDynamics,
        DynamicsConfig,
        Problem,
        QuadraticRunningCost,
        QuadraticTerminalCost,
    )

    dynamics = DrakeDynamics(FloatingBodyOnGround(), DynamicsConfig(0.01))
    space = dynamics.state_space
    target = dynamics.default_state()
    target[6] = 0.045
    target[7] = 0.8 + 0.02 * k0
    Q = np.diag([0.0] * 6 + [1.0] + [0.0] * 6 + [0.01])
    return Problem(dynamics, x_start, window,
                   QuadraticRunningCost(space, 1, Q, 0.01 * np.eye(1), target),
                   QuadraticTerminalCost(space, 10 * Q, target))


def hinge_start(window: int = 8) -> tuple[np.ndarray, np.ndarray]:
    """(x0, us0) of :func:`hinge_problem`: resting on the ground, no input."""
    return np.r_[1.0, np.zeros(5), 0.045, np.zeros(8)], np.zeros((window, 1))


class SlowInWorkers(FakeDynamics):
    """A :class:`FakeDynamics` whose steps in any process but its creator's take ``delay``
    seconds and are logged, one line each, to ``log`` (to count the work a pool did); in the
    creator's they take ``owner_delay``."""

    def __init__(self, log: str, delay: float = 0.02, owner_delay: float = 0.0,
                 owner: int | None = None, **fields) -> None:
        import os

        super().__init__(**fields)
        self.log, self.delay, self.owner_delay = log, delay, owner_delay
        self.owner = os.getpid() if owner is None else owner
        self.recipe = pickle.dumps(
            (_rebuild_slow, (log, delay, owner_delay, self.owner, fields), None))

    def step(self, x, u) -> np.ndarray:
        import os
        import time

        if os.getpid() != self.owner:
            with open(self.log, "a") as f:
                f.write(f"{os.getpid()}\n")
            time.sleep(self.delay)
        elif self.owner_delay:
            time.sleep(self.owner_delay)
        return super().step(x, u)


def _rebuild_slow(args: tuple, config: None) -> SlowInWorkers:
    del config
    log, delay, owner_delay, owner, fields = args
    return SlowInWorkers(log, delay, owner_delay, owner, **fields)


def wait_for_cancel(batch: int, started: str, timeout: float = 20.0) -> bool:
    """A pool task: says it runs (creates ``started``), then polls until ``batch`` is cancelled
    (True) or ``timeout`` seconds pass (False)."""
    import time
    from pathlib import Path

    from hydroilqr.parallel.pool import batch_cancelled

    Path(started).touch()
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if batch_cancelled(batch):
            return True
        time.sleep(0.001)
    return False
