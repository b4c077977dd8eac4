"""Cart-pole with wall: the default solver against the paper's algorithm, in one process.

Prints one JSON line per case:
  - ``solve``: each solver configuration's cost, iterations, wall time and per-phase times;
  - ``solve-comparison``: vanilla time / default time and the cost difference, same run;
  - ``derivatives``: seconds per knot of every derivative method, in contact and in free flight.

Usage: python benchmarks/bench_cart_pole.py [--repeat 3] [--modulus 2e6]
"""

from __future__ import annotations

import argparse
import json
import statistics
import time

import numpy as np

from hydroilqr import ILQR, SolverOptions, make_differentiator
from hydroilqr.derivatives.methods import DERIVATIVE_METHODS
from hydroilqr.tasks.cart_pole_wall import make_problem, wall_overlap


def solve_case(problem, name: str, options: SolverOptions, repeat: int) -> dict:
    times, result = [], None
    for _ in range(repeat):
        start = time.perf_counter()
        result = ILQR(options).solve(problem)
        times.append(time.perf_counter() - start)
    return {
        "case": "solve",
        "example": "cart-pole-wall",
        "solver": name,
        "derivative_method": options.derivative_method,
        "contact_approximation": problem.dynamics.config.contact_approximation,
        "cost": result.cost,
        "status": result.status.value,
        "iterations": result.iterations,
        "time_s": statistics.median(times),
        "times_s": times,
        "time_per_iteration_s": statistics.median(times) / result.iterations,
        "phase_times_s": result.phase_times(),
    }


def derivative_cases(problem, repeat: int) -> list[dict]:
    dyn = problem.dynamics
    us = np.zeros((problem.horizon, problem.nu))
    xs = dyn.rollout(problem.x0, us)
    contact = wall_overlap(xs[:-1]) > 0.006  # comfortably inside the wall: surfaces exist
    out = []
    for method in DERIVATIVE_METHODS:
        diff = make_differentiator(method)
        groups = (("contact", np.flatnonzero(contact)), ("free", np.flatnonzero(~contact)))
        for label, knots in groups:
            if len(knots) == 0:
                continue
            samples = []
            for _ in range(repeat):
                start = time.perf_counter()
                diff.jacobians(dyn, xs, us, knots)
                samples.append((time.perf_counter() - start) / len(knots))
            out.append({"case": "derivatives", "example": "cart-pole-wall", "method": method,
                        "knots": label, "count": len(knots),
                        "time_per_knot_ms": 1e3 * statistics.median(samples)})
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--repeat", type=int, default=3, help="repetitions per case (median)")
    parser.add_argument("--modulus", type=float, default=2e6, help="tip modulus in Pa")
    parser.add_argument("--contact-approximation", default="lagged")
    args = parser.parse_args()
    problem = make_problem(modulus=args.modulus, contact_approximation=args.contact_approximation)
    vanilla = solve_case(problem, "vanilla", SolverOptions.vanilla(), args.repeat)
    print(json.dumps(vanilla), flush=True)
    default = solve_case(problem, "default", SolverOptions(), args.repeat)
    print(json.dumps(default), flush=True)
    print(json.dumps({
        "case": "solve-comparison", "example": "cart-pole-wall",
        "speedup_vs_vanilla": vanilla["time_s"] / default["time_s"],
        "cost_default": default["cost"], "cost_vanilla": vanilla["cost"],
        "default_cost_not_worse": default["cost"] <= vanilla["cost"],
    }), flush=True)
    for line in derivative_cases(problem, args.repeat):
        print(json.dumps(line), flush=True)


if __name__ == "__main__":
    main()
