"""Cart-pole next to a wall (Kurtz & Lin, Sec. V-C).

Drake's cart-pole with a compliant hydroelastic sphere (r = 0.05 m) at the pole tip and a rigid box
wall (0.1 x 1 x 2 m) welded at x = -0.5 m. Starting tilted towards the wall, the pole must end
upright; pushing off the wall is cheaper than swinging with the cart alone. dt = 0.01 s, 99 steps
(T = 1 s of 100 knots, as in the authors' code),
x0 = [0, pi + 0.5, 0, 0], x_nom = [0, pi, 0, 0], Q = dt diag(0.1, 1, 0.01, 0.01), R = dt 0.001,
Qf = diag(200, 200, 10, 10), initial guess u = 0. The tip's hydroelastic modulus is the variable of
the paper's Fig. 8 sweep.
"""

from __future__ import annotations

import argparse
from dataclasses import asdict, dataclass, replace

import numpy as np
from pydrake.geometry import Box, Sphere
from pydrake.math import RigidTransform
from pydrake.multibody.parsing import Parser

from hydroilqr.core.errors import InputError
from hydroilqr.costs.quadratic import QuadraticRunningCost, QuadraticTerminalCost
from hydroilqr.model.contact import ContactProperties
from hydroilqr.model.dynamics import DrakeDynamics, DynamicsConfig
from hydroilqr.model.resources import drake_resource
from hydroilqr.problem import Problem
from hydroilqr.tasks.base import Example

TIP_RADIUS = 0.05
POLE_LENGTH = 0.5
WALL_X = -0.5
WALL_SIZE = (0.1, 1.0, 2.0)


@dataclass(frozen=True)
class CartPoleWallBuilder:
    """Builds the cart-pole and wall into a plant (picklable).

    Attributes:
        modulus: Hydroelastic modulus of the pole tip in Pa (> 0).
        dissipation: Hunt-Crossley dissipation of tip and wall in s/m (>= 0).
        resolution_hint: Tip mesh resolution in m (> 0).
    """

    modulus: float = 2e6
    dissipation: float = 0.0
    resolution_hint: float = 0.05

    def __post_init__(self) -> None:
        if not (np.isfinite(self.modulus) and self.modulus > 0):
            raise InputError(f"modulus must be a positive number of Pa, got {self.modulus!r}")
        if not (np.isfinite(self.dissipation) and self.dissipation >= 0):
            raise InputError(f"dissipation must be >= 0 s/m, got {self.dissipation!r}")
        if not (np.isfinite(self.resolution_hint) and self.resolution_hint > 0):
            raise InputError(f"resolution_hint must be > 0 m, got {self.resolution_hint!r}")

    def __call__(self, plant, scene_graph) -> None:
        del scene_graph
        Parser(plant).AddModels(drake_resource("drake/examples/multibody/cart_pole/cart_pole.sdf"))
        pole = plant.GetBodyByName("Pole")
        # Frictionless, as Drake's default CoulombFriction() in the paper's code.
        tip = ContactProperties("compliant", self.modulus, self.resolution_hint, self.dissipation,
                                mu_static=0.0, mu_dynamic=0.0).proximity_properties()
        plant.RegisterCollisionGeometry(pole, RigidTransform(), Sphere(TIP_RADIUS), "tip", tip)
        plant.RegisterVisualGeometry(
            pole, RigidTransform(), Sphere(TIP_RADIUS), "tip_visual", [1.0, 0.55, 0.0, 0.6]
        )
        wall = ContactProperties("rigid", dissipation=self.dissipation, mu_static=0.0,
                                 mu_dynamic=0.0).proximity_properties()
        X_W = RigidTransform([WALL_X, 0.0, 0.0])
        plant.RegisterCollisionGeometry(plant.world_body(), X_W, Box(*WALL_SIZE), "wall", wall)
        plant.RegisterVisualGeometry(
            plant.world_body(), X_W, Box(*WALL_SIZE), "wall_visual", [0.6, 0.6, 0.7, 0.5]
        )


@dataclass(frozen=True)
class CartPoleWallParams:
    """The task's numbers (defaults are the paper's)."""

    modulus: float = 2e6
    time_step: float = 0.01
    # T = 1 s as in the authors' code: T/dt = 100 knots x_0..x_99, hence 99 steps.
    horizon: int = 99
    contact_approximation: str = "lagged"
    x0: tuple[float, ...] = (0.0, np.pi + 0.5, 0.0, 0.0)
    x_nom: tuple[float, ...] = (0.0, np.pi, 0.0, 0.0)
    Q: tuple[float, ...] = (0.1, 1.0, 0.01, 0.01)
    R: float = 0.001
    Qf: tuple[float, ...] = (200.0, 200.0, 10.0, 10.0)


def make_problem(params: CartPoleWallParams | None = None, **changes) -> Problem:
    """The cart-pole-with-wall problem; keyword arguments override :class:`CartPoleWallParams`."""
    params = params or CartPoleWallParams()
    if changes:
        params = replace(params, **changes)
    dynamics = DrakeDynamics(
        CartPoleWallBuilder(modulus=params.modulus),
        DynamicsConfig(params.time_step, contact_approximation=params.contact_approximation),
    )
    space, dt = dynamics.state_space, params.time_step
    running = QuadraticRunningCost(
        space, dynamics.nu, dt * np.diag(params.Q), dt * params.R, params.x_nom
    )
    terminal = QuadraticTerminalCost(space, np.diag(params.Qf), params.x_nom)
    return Problem(
        dynamics,
        np.array(params.x0),
        params.horizon,
        running,
        terminal,
        name="cart-pole-wall",
        metadata={"params": asdict(params)},
    )


def tip_position(xs: np.ndarray) -> np.ndarray:
    """(…, 2) pole-tip (x, z) positions; theta = 0 hangs down, theta = pi is upright."""
    cart, theta = xs[..., 0], xs[..., 1]
    return np.stack([cart + POLE_LENGTH * np.sin(theta), -POLE_LENGTH * np.cos(theta)], axis=-1)


def wall_overlap(xs: np.ndarray) -> np.ndarray:
    """Depth (m) by which the tip sphere passes the wall's face at each state (0 if clear).

    Above 0.1 m (r + half the wall) the tip's centre is past the wall's mid-plane, where the
    contact pushes it on through rather than back: tunnelling (see :func:`summarize`).
    """
    face = WALL_X + 0.5 * WALL_SIZE[0]
    return np.maximum(0.0, face - (tip_position(xs)[..., 0] - TIP_RADIUS))


def summarize(xs: np.ndarray) -> dict:
    """Task metrics: final pole angle error, maximum overlap and whether the tip tunnelled.

    Tunnelling: the tip's centre passes the wall's mid-plane at some knot, so that the pressure
    field drives it through the wall instead of back out.
    """
    overlap = wall_overlap(xs)
    tip_x = tip_position(xs)[:, 0]
    return {
        "final_angle_error": float(abs(xs[-1, 1] - np.pi)),
        "final_cart_position": float(xs[-1, 0]),
        "max_overlap": float(np.max(overlap)),
        "tunnelled": bool(np.any(tip_x < WALL_X)),
    }


class CartPoleWallExample(Example):
    """CLI adapter: ``hydroilqr solve cart-pole-wall``."""

    name = "cart-pole-wall"
    # Planar: seen side-on (along the pole's axis of rotation).
    view_camera = "side"
    description = "cart-pole that pushes off a compliant-tipped wall contact to stand upright"

    def add_arguments(self, parser: argparse.ArgumentParser) -> None:
        parser.add_argument(
            "--modulus",
            type=float,
            default=2e6,
            help="hydroelastic modulus of the pole tip in Pa (default 2e6)",
        )
        parser.add_argument(
            "--horizon",
            type=int,
            default=99,
            help="number of steps N of dt = 0.01 s (default 99: 100 knots, 1 s)",
        )

    def build(self, args: argparse.Namespace) -> tuple[Problem, np.ndarray]:
        problem = make_problem(
            modulus=args.modulus,
            horizon=args.horizon,
            contact_approximation=args.contact_approximation,
        )
        return problem, np.zeros((problem.horizon, problem.nu))

    def summarize(self, problem: Problem, xs: np.ndarray, us: np.ndarray) -> dict:
        return summarize(xs)

    def rebuild(self, params: dict) -> Problem:
        return make_problem(CartPoleWallParams(**{k: tuple(v) if isinstance(v, list) else v
                                                  for k, v in params.items()}))

    def tracked_point(self, problem: Problem, xs: np.ndarray) -> np.ndarray:
        tip = tip_position(xs)
        return np.column_stack([tip[:, 0], np.zeros(len(xs)), tip[:, 1]])


EXAMPLE = CartPoleWallExample()
