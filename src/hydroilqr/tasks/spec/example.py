"""CLI adapter of a user's own problem file: ``hydroilqr solve model --spec problem.toml``."""

from __future__ import annotations

import argparse
import json
import os
from pathlib import Path

import numpy as np

from hydroilqr.core.errors import InputError, as_vector
from hydroilqr.costs.frame import FramePositionTerm
from hydroilqr.problem import Problem
from hydroilqr.tasks.base import Example, RecedingHorizonSetup
from hydroilqr.tasks.spec.estimate import cost_estimate
from hydroilqr.tasks.spec.mpc import SpecWindows, mpc_from_spec
from hydroilqr.tasks.spec.parse import read_spec
from hydroilqr.tasks.spec.problem import (
    describe,
    dynamics_from_spec,
    problem_from_spec,
    terminal_errors,
)


class ModelFileExample(Example):
    """CLI adapter: ``hydroilqr solve model --spec problem.toml``."""

    name = "model"
    description = "your own URDF/SDF scene, quadratic cost and start state from a TOML file"
    mpc_description = ("your own robot in receding horizon: the windows of a TOML spec's [mpc] "
                       "table (a floating base's target velocity, a gait prior)")
    filmstrip_follow = True

    def add_arguments(self, parser: argparse.ArgumentParser) -> None:
        parser.add_argument("--spec", type=Path, required=True,
                            help="TOML problem file (format: docs/own_robot.md)")
        parser.add_argument("--horizon", type=int, default=None,
                            help="steps (overrides the spec's horizon)")
        parser.add_argument("--describe", action="store_true",
                            help="print the model's state and input layout, the Jacobian time "
                                 "of one knot at x0, the estimated time per iteration and the "
                                 "dearest contact pairs, and exit")

    def build(self, args: argparse.Namespace) -> tuple[Problem, np.ndarray]:
        spec = read_spec(args.spec)
        if args.describe:
            self._describe(spec, args)
        return problem_from_spec(spec, args.contact_approximation, args.horizon)

    def _describe(self, spec: dict, args: argparse.Namespace, horizon: int | None = None):
        """Prints the layout and the cost estimate (at x0 if the spec's problem builds) and
        exits."""
        dynamics = dynamics_from_spec(spec, args.contact_approximation)
        info = describe(dynamics)
        try:
            problem, us0 = problem_from_spec(spec, args.contact_approximation,
                                             horizon or args.horizon)
            x, u, n = problem.x0, us0[0], problem.horizon
            dynamics = problem.dynamics
        except InputError as exc:  # a spec still being filled in: the layout is what it needs
            x, u = dynamics.default_state(), np.zeros(dynamics.nu)
            n = horizon or args.horizon or spec.get("problem", {}).get("horizon", 50)
            where = "the model's default state"
            try:
                x = dynamics.state_space.normalize(
                    as_vector("x0", spec.get("problem", {})["x0"], dynamics.nx))
                where = "x0"
            except (InputError, KeyError):
                pass
            info["cost_estimate_note"] = (f"measured at {where} with zero input: the problem "
                                          f"does not build ({exc})")
        # The solve's worker count: --workers, else the CLI's default (the cores, at most 8).
        workers = getattr(args, "workers", None) or max(1, min(os.cpu_count() or 1, 8))
        info["cost_estimate"] = cost_estimate(dynamics, x, u, n, workers)
        print(json.dumps(info, indent=1))
        raise SystemExit(0)

    def receding_horizon(self, args: argparse.Namespace) -> RecedingHorizonSetup:
        """``hydroilqr mpc model --spec X.toml``: the windows of the spec's ``[mpc]`` table."""
        if args.horizon is not None:
            raise InputError("--horizon is the solve's; in mpc the window is [mpc] window")
        spec = read_spec(args.spec)
        if args.describe:
            self._describe(spec, args, mpc_from_spec(spec.get("mpc")).window)
        windows = SpecWindows(spec, args.contact_approximation)
        mpc = windows.mpc
        identity = {"spec": spec, "contact_approximation": args.contact_approximation,
                    "v_des": windows.v_des}
        return RecedingHorizonSetup(windows.window_problem, windows.x0, windows.initial_guess(),
                                    windows.dynamics, mpc.window, identity, windows.summary,
                                    shift=mpc.shift, resolves=mpc.resolves,
                                    iterations=mpc.iterations)

    def rebuild(self, params: dict) -> Problem:
        if "horizon" not in params:  # an mpc run: its first window
            windows = SpecWindows(params["spec"], params["contact_approximation"])
            return windows.window_problem(0, windows.x0)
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
        """The terminal errors and ``max_input_over_limit``: max over steps and inputs of
        |u| / effort limit (1 is at the limit; 0 without limits)."""
        return {**terminal_errors(problem.terminal_cost, xs[-1]),
                "max_input_over_limit": float(np.max(np.abs(us) / problem.dynamics.u_upper)),
                **posture_changes(problem, xs)}


def posture_changes(problem: Problem, xs: np.ndarray) -> dict:
    """How far a floating-base robot left its start over ``xs``: the largest change of the base
    height (m) and of any joint (rad or m); nothing without exactly one floating base."""
    plant = problem.dynamics.plant
    bases = plant.GetFloatingBaseBodies()
    if len(bases) != 1:
        return {}
    q0 = plant.get_body(next(iter(bases))).floating_positions_start()
    joints = [i for i in range(problem.dynamics.state_space.nq) if not q0 <= i < q0 + 7]
    out = {"max_base_height_change": float(np.max(np.abs(xs[:, q0 + 6] - xs[0, q0 + 6])))}
    if joints:
        out["max_joint_change"] = float(np.max(np.abs(xs[:, joints] - xs[0, joints])))
    return out


EXAMPLE = ModelFileExample()
