"""Contact-stiffness continuation on the cart-pole cases of the robustness suite (issue 21).

Per case, in one process: the paper's algorithm, the damped solver alone, and the damped solver
warm-started from a solve at ``--soften`` times softer a tip (at most ``--pre-iterations``);
one JSON line per case with the costs as ratios to the paper's and the seconds of each, then a
summary line (how often continuation ends lower / higher than the damped solver alone).

Usage: python benchmarks/bench_continuation.py [--soften 10] [--pre-iterations 30]
       [--holdout-seed SEED] [--cases 'cart-pole-0*']
"""

from __future__ import annotations

import argparse
import json
import time

from hydroilqr import ILQR, SolverOptions
from hydroilqr.tasks import cart_pole_wall
from hydroilqr.tasks.robustness import select_cases


def _solve(options: SolverOptions, problem, us0):
    with ILQR(options) as solver:
        start = time.perf_counter()
        result = solver.solve(problem, us0)
        return result, time.perf_counter() - start


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--soften", type=float, default=10.0)
    parser.add_argument("--pre-iterations", type=int, default=30)
    parser.add_argument("--holdout-seed", type=int, default=None)
    parser.add_argument("--cases", default="cart-pole-*", help="globs of cart-pole cases")
    args = parser.parse_args()
    damped = SolverOptions(strategy="single", workers=1)
    lower = higher = 0
    for case in select_cases(args.cases.split(","), holdout_seed=args.holdout_seed):
        problem, us0 = case.build(None)
        modulus = 10.0 ** case.params["log10_modulus"]
        soft = cart_pole_wall.make_problem(x0=tuple(problem.x0), modulus=modulus / args.soften)
        paper, t_paper = _solve(SolverOptions.vanilla(workers=1), problem, us0)
        alone, t_alone = _solve(damped, problem, us0)
        warm, t_warm = _solve(SolverOptions(strategy="single", workers=1,
                                            max_iterations=args.pre_iterations), soft, us0)
        continued, t_continued = _solve(damped, problem, warm.us)
        lower += continued.cost < alone.cost * (1 - 1e-6)
        higher += continued.cost > alone.cost * (1 + 1e-6)
        print(json.dumps({"case": case.name, "modulus": modulus, "paper_cost": paper.cost,
                          "damped_ratio": alone.cost / paper.cost,
                          "continued_ratio": continued.cost / paper.cost,
                          "seconds": {"paper": t_paper, "damped": t_alone,
                                      "continued": t_warm + t_continued}}), flush=True)
    print(json.dumps({"kind": "summary", "soften": args.soften, "continued_lower": lower,
                      "continued_higher": higher}), flush=True)


if __name__ == "__main__":
    main()
