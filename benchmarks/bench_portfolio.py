"""The default portfolio with its members taking turns vs side by side, against the paper's
algorithm, on robustness-suite cases, in one process on one worker pool.

Usage: python benchmarks/bench_portfolio.py [--workers 2] [--cases 'cart-pole-06,kinova-right']

Prints one JSON line per solve (``solver``: ``vanilla``, ``turns`` or ``side_by_side``; cost,
winning member, wall seconds) and per case a comparison: ``identical`` (the two portfolio
schedules give the same trajectory and policy, bit for bit) and ``speedup`` (turns / side by
side wall time). The three solves of a case run back to back, in rotating order.
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np

from hydroilqr import ILQR, SolverOptions
from hydroilqr.ilqr.portfolio import Portfolio
from hydroilqr.parallel.pool import WorkerPool
from hydroilqr.tasks.robustness import select_cases

DEFAULT_CASES = "cart-pole-06,cart-pole-11,pusher-right-y+0.06,kinova-right"


def _solve(label: str, pool: WorkerPool, solver: ILQR, problem, us0):
    """One timed solve: the paper's algorithm, or the default portfolio on a schedule."""
    start = time.perf_counter()
    if label == "vanilla":
        result = ILQR(SolverOptions.vanilla(), pool=pool).solve(problem, us0)
    else:
        result = Portfolio(solver, side_by_side=label == "side_by_side").solve(problem, us0)
    return result, time.perf_counter() - start


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--cases", default=DEFAULT_CASES)
    args = parser.parse_args()
    with WorkerPool(args.workers) as pool:
        for i, case in enumerate(select_cases(args.cases.split(","))):
            problem, us0 = case.build(None)
            pool.warm_up(problem.dynamics)
            solver = ILQR(SolverOptions(), pool=pool)
            labels = ("vanilla", "turns", "side_by_side")
            out = {}
            for label in labels[i % 3:] + labels[: i % 3]:
                result, wall = _solve(label, pool, solver, problem, us0)
                out[label] = (result, wall)
                print(json.dumps({"case": case.name, "solver": label, "cost": result.cost,
                                  "member": result.member, "iterations": result.iterations,
                                  "time_s": wall}), flush=True)
            (a, ta), (b, tb) = out["turns"], out["side_by_side"]
            identical = all(np.array_equal(getattr(a, f), getattr(b, f))
                            for f in ("xs", "us", "gains", "feedforward"))
            print(json.dumps({"case": case.name, "kind": "comparison", "identical": identical,
                              "speedup": ta / tb, "time_vanilla_s": out["vanilla"][1],
                              "time_turns_s": ta, "time_side_by_side_s": tb}), flush=True)


if __name__ == "__main__":
    main()
