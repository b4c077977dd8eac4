"""CLI adapter of the Mini Cheetah: ``hydroilqr solve mini-cheetah`` and ``hydroilqr mpc
mini-cheetah`` (its flags, the run's builder and params, the gait summary of a run)."""

from __future__ import annotations

import argparse
from dataclasses import asdict

import numpy as np

from hydroilqr.model.contact import MATERIAL_LIMITS
from hydroilqr.models.ground import GROUND_SHAPES
from hydroilqr.models.mini_cheetah import BODY_MODULUS, FOOT_RESOLUTION_HINT
from hydroilqr.problem import Problem
from hydroilqr.tasks.base import Example, RecedingHorizonSetup
from hydroilqr.tasks.mini_cheetah.gait import PUSH_TAIL, foot_contacts, gait_summary, push_metrics
from hydroilqr.tasks.mini_cheetah.task import (
    MiniCheetahBuilder,
    MiniCheetahParams,
    MiniCheetahTask,
    params_from_dict,
)


class MiniCheetahExample(Example):
    """``hydroilqr solve mini-cheetah``: one window from standing (the gait needs ``mpc``)."""

    name = "mini-cheetah"
    filmstrip_follow = True
    description = ("Mini Cheetah: one window (0.2 s by default) from standing (use 'hydroilqr "
                   "mpc' for gaits)")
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
            v_des=args.v_des, window=args.window, contact_approximation=args.contact_approximation,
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
    limit = MATERIAL_LIMITS["mu_static"]
    if len(pair) != 2 or not all(0.0 <= v <= limit for v in pair):
        raise argparse.ArgumentTypeError(f"expected MU_D,MU_S (two numbers in [0, {limit:g}]), "
                                         f"got {text!r}")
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


EXAMPLE = MiniCheetahExample()
