"""The pool size rule: a solve with its own 2-worker pool against the same solve serially.

Per case, alternating which goes first, in one process: the default solver with ``workers``
processes of its own (started for the solve, in the background, as the CLI does), once with
``pool_min_work=0`` (always use them) and once with the pool never used (serial). Results are
identical (checked); the wall times give the size below which the pool does not pay. Prints
one JSON line per case with both times, the ratio and the case's size N (ndx + nu).

Usage: python benchmarks/bench_pool_rule.py [--workers 2] [--rounds 2] [--cases GLOBS]
"""

from __future__ import annotations

import argparse
import json
import statistics
import time

import numpy as np

from hydroilqr import ILQR, SolverOptions
from hydroilqr.ilqr.options import problem_work
from hydroilqr.tasks.robustness import select_cases, with_case_changes

DEFAULT_CASES = ("cart-pole-00,cart-pole-06,pusher-ahead-y+0.00,pusher-right-y+0.06,"
                 "acrobot-wall,push-box-short,kinova-forward-short")


def _timed(problem, us0, options: SolverOptions):
    start = time.perf_counter()
    with ILQR(options) as solver:
        result = solver.solve(problem, us0)
    return time.perf_counter() - start, result


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--rounds", type=int, default=2)
    parser.add_argument("--cases", default=DEFAULT_CASES)
    args = parser.parse_args()
    for i, case in enumerate(select_cases(args.cases.split(","))):
        problem, us0 = case.build(None)
        base = with_case_changes(SolverOptions(workers=args.workers), case)
        variants = {"pool": base.__class__(**{**base.to_dict(), "pool_min_work": 0}),
                    "serial": base.__class__(**{**base.to_dict(), "pool_min_work": 10**12})}
        times = {label: [] for label in variants}
        results = {}
        for r in range(args.rounds):
            order = list(variants) if (i + r) % 2 == 0 else list(variants)[::-1]
            for label in order:
                seconds, results[label] = _timed(problem, us0, variants[label])
                times[label].append(seconds)
        same = (np.array_equal(results["pool"].xs, results["serial"].xs)
                and results["pool"].cost == results["serial"].cost)
        pool, serial = (statistics.median(times[k]) for k in ("pool", "serial"))
        print(json.dumps({"case": case.name, "work": problem_work(problem),
                          "partials": problem.dynamics.ndx + problem.nu,
                          "horizon": problem.horizon, "pool_s": pool, "serial_s": serial,
                          "pool_over_serial": pool / serial, "identical": bool(same),
                          "cost": results["pool"].cost, "samples": times}), flush=True)


if __name__ == "__main__":
    main()
