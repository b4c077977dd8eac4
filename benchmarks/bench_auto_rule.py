"""``auto`` derivatives' fixed rule against measuring: forward differences vs autodiff per knot on
each system of the robustness suite and the Mini Cheetah, on trajectories with contact.

Usage: python benchmarks/bench_auto_rule.py [--cases 'cart-pole-00,pusher-*'] [--reps 5]

Per system: a few iterations of the paper's algorithm from the case's initial guess give a
trajectory with contact (the Mini Cheetah stands on its feet); both methods then compute the
Jacobians of the same knots (up to 40, evenly spaced), alternately, ``--reps`` times, and the
fastest pass of each counts (a loaded machine slows passes, it does not speed them up). One JSON
line per system: partials (ndx + nu), the rule's choice, the measured faster method and the
chosen method's time over the faster one's (1.0 when the rule picks the faster).
"""

from __future__ import annotations

import argparse
import fnmatch
import json
import time

import numpy as np

from hydroilqr import ILQR, SolverOptions
from hydroilqr.derivatives.methods import AutodiffJacobian, AutoSelect, ForwardDifference
from hydroilqr.storage.bundles import versions
from hydroilqr.tasks.mini_cheetah.task import MiniCheetahParams, MiniCheetahTask
from hydroilqr.tasks.robustness import select_cases

DEFAULT_CASES = "cart-pole-00,cart-pole-07,pusher-ahead-y+0.00,kinova-right,mini-cheetah"


def _problems(patterns: list[str]):
    suite = [p for p in patterns if p != "mini-cheetah"]
    for case in select_cases(suite) if suite else []:
        problem, us0 = case.build(None)
        yield case.name, problem, us0
    if any(fnmatch.fnmatchcase("mini-cheetah", p) for p in patterns):
        task = MiniCheetahTask(MiniCheetahParams())
        yield "mini-cheetah", task.window_problem(0, task.x0), task.initial_guess()


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--cases", default=DEFAULT_CASES, help="comma-separated globs")
    parser.add_argument("--iterations", type=int, default=8,
                        help="iterations of the paper's algorithm before timing")
    parser.add_argument("--reps", type=int, default=5)
    args = parser.parse_args()
    for name, problem, us0 in _problems(args.cases.split(",")):
        dynamics = problem.dynamics
        options = SolverOptions.vanilla(max_iterations=args.iterations)
        result = ILQR(options).solve(problem, us0)
        xs, us = result.xs, result.us
        n = us.shape[0]
        knots = np.unique(np.linspace(0, n - 1, min(40, n)).round().astype(int))
        contact = np.mean([dynamics.contact_results(xs[k], us[k]).num_hydroelastic_contacts() > 0
                           for k in knots])
        methods = {"forward": ForwardDifference(), "autodiff": AutodiffJacobian()}
        best = dict.fromkeys(methods, np.inf)
        for method in methods.values():
            method.jacobians(dynamics, xs, us, knots[:1])  # first-use set-up untimed
        for _ in range(args.reps):
            for label, method in methods.items():
                start = time.perf_counter()
                method.jacobians(dynamics, xs, us, knots)
                best[label] = min(best[label], (time.perf_counter() - start) / len(knots))
        chosen = AutoSelect().choose(dynamics).name
        faster = min(best, key=best.get)
        print(json.dumps({
            "system": name, "drake": versions()["drake"], "partials": dynamics.ndx + dynamics.nu,
            "knots": len(knots), "contact_fraction": round(float(contact), 2),
            "forward_ms": round(best["forward"] * 1e3, 3),
            "autodiff_ms": round(best["autodiff"] * 1e3, 3), "rule": chosen, "faster": faster,
            "chosen_over_faster": round(best[chosen] / best[faster], 2)}), flush=True)


if __name__ == "__main__":
    main()
