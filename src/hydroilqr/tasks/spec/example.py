"""CLI adapter of a user's own problem file: ``hydroilqr solve model --spec problem.toml``."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from hydroilqr.costs.frame import FramePositionTerm
from hydroilqr.problem import Problem
from hydroilqr.tasks.base import Example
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

    def add_arguments(self, parser: argparse.ArgumentParser) -> None:
        parser.add_argument("--spec", type=Path, required=True,
                            help="TOML problem file (format: docs/own_robot.md)")
        parser.add_argument("--horizon", type=int, default=None,
                            help="steps (overrides the spec's horizon)")
        parser.add_argument("--describe", action="store_true",
                            help="print the model's state and input layout and exit")

    def build(self, args: argparse.Namespace) -> tuple[Problem, np.ndarray]:
        spec = read_spec(args.spec)
        if args.describe:
            dynamics = dynamics_from_spec(spec, args.contact_approximation)
            print(json.dumps(describe(dynamics), indent=1))
            raise SystemExit(0)
        return problem_from_spec(spec, args.contact_approximation, args.horizon)

    def rebuild(self, params: dict) -> Problem:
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
                "max_input_over_limit": float(np.max(np.abs(us) / problem.dynamics.u_upper))}


EXAMPLE = ModelFileExample()
