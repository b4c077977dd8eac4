"""Speculative line search on/off, same solver and pool, in one process.

After a cut-back step the default line search rolls the full step out together with the next
step sizes; the acceptance rule is unchanged, so both runs must end at the same cost in the same
iterations (checked) and only the forward-phase time differs. Prints one JSON line per case.

Usage: python benchmarks/bench_line_search.py [--workers 2] [--cases cart-pole,kinova-left]
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np

from hydroilqr.ilqr import solver as solver_module
from hydroilqr.parallel.pool import WorkerPool
from hydroilqr.tasks import kinova_ball
from hydroilqr.tasks.cart_pole_wall import make_problem as cart_pole_problem


def problems(names):
    for name in names:
        if name == "cart-pole":
            p = cart_pole_problem()
            yield name, p, np.zeros((p.horizon, p.nu))
        else:
            p = kinova_ball.make_problem(scenario=name.removeprefix("kinova-"))
            yield name, p, kinova_ball.gravity_compensation(p)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--cases", default="cart-pole,kinova-left,kinova-forward")
    args = parser.parse_args()
    original = solver_module._line_search

    def without_speculation(*a, speculate=False, **k):
        return original(*a, speculate=False, **k)

    with WorkerPool(args.workers) as pool:
        for name, problem, us0 in problems(args.cases.split(",")):
            pool.warm_up(problem.dynamics)
            runs = {}
            for label, search in (("speculative", original), ("plain", without_speculation)):
                solver_module._line_search = search
                try:
                    start = time.perf_counter()
                    result = solver_module.ILQR(solver_module.SolverOptions(), pool=pool).solve(
                        problem, us0)
                    runs[label] = (time.perf_counter() - start, result)
                finally:
                    solver_module._line_search = original
            (t_s, r_s), (t_p, r_p) = runs["speculative"], runs["plain"]
            print(json.dumps({
                "case": name, "workers": args.workers, "cost": r_s.cost,
                "same_outcome": r_s.cost == r_p.cost and r_s.iterations == r_p.iterations,
                "iterations": r_s.iterations, "time_speculative_s": t_s, "time_plain_s": t_p,
                "forward_speculative_s": r_s.phase_times()["forward"],
                "forward_plain_s": r_p.phase_times()["forward"],
                "speedup": t_p / t_s,
            }), flush=True)


if __name__ == "__main__":
    main()
