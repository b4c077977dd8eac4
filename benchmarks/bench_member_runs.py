"""Full runs of candidate portfolio members on the robustness suite, for offline scheduling.

Every member runs alone to its own stop rule (no pruning), each serially in one worker of the
pool (as a member side by side does), and one JSON line per (case, member) records its whole
history: cost, expected and actual reduction, step size, mu, trials and seconds per iteration.
``benchmarks/replay_schedules.py`` replays cancellation rules on these lines: which members a
rule cuts, when, whether a cut member would have ended lower, and the time saved.

Usage: python benchmarks/bench_member_runs.py [--workers 2] [--cases GLOBS] [--holdout-seed S]
       [--members damped,paper,...] > results/member-runs/suite.jsonl
"""

from __future__ import annotations

import argparse
import fnmatch
import json
import time
from concurrent.futures import as_completed
from dataclasses import asdict, replace

import numpy as np

from hydroilqr import ILQR, SolverOptions
from hydroilqr.ilqr.portfolio import PAPER_CHANGES
from hydroilqr.parallel.pool import WorkerPool
from hydroilqr.tasks.robustness import select_cases, with_case_changes

#: Candidate members: SolverOptions changes on the case's (user's) options, and the guess.
PAPER_FULL = {**PAPER_CHANGES, "max_iterations": 1000}  # vanilla itself: its whole run
CANDIDATES: dict[str, tuple[dict, str]] = {
    "damped": ({}, "case"),
    "paper": (PAPER_FULL, "case"),
    "light": ({"mu_init": 1e-3}, "case"),
    "damped-kp": ({"keypoints": "adaptive"}, "case"),
    "paper-kp": ({**PAPER_FULL, "keypoints": "adaptive"}, "case"),
    "damped-zero": ({}, "zero"),
    "paper-zero": (PAPER_FULL, "zero"),
}


def _run(problem, us0, options: SolverOptions) -> dict:
    """One member's whole solve, serially in this process."""
    start = time.perf_counter()
    result = ILQR(options).solve(problem, us0)
    return {"wall_s": time.perf_counter() - start, "cost": result.cost,
            "initial_cost": result.initial_cost, "status": result.status.value,
            "iterations": result.iterations, "derivative_method": result.derivative_method,
            "policy_s": result.policy_time,
            "history": {k: v.tolist() for k, v in result.history_arrays().items()},
            "xs_last": result.xs[-1].tolist(), "us": result.us.tolist()}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--cases", default=None)
    parser.add_argument("--holdout-seed", type=int, default=None)
    parser.add_argument("--members", default=",".join(CANDIDATES))
    parser.add_argument("--skip", default=None, metavar="JSONL",
                        help="leave out the (case, member) runs this earlier output holds")
    parser.add_argument("--no-zero", default=None, metavar="GLOBS",
                        help="cases whose zero-guess members are left out")
    args = parser.parse_args()
    done = set()
    if args.skip:
        done = {(r["case"], r["member"]) for r in map(json.loads, open(args.skip))}
    patterns = args.cases.split(",") if args.cases else None
    cases = select_cases(patterns, holdout_seed=args.holdout_seed)
    members = args.members.split(",")
    with WorkerPool(args.workers) as pool:
        jobs = {}
        for case in cases:
            problem, us0 = case.build(None)
            base = with_case_changes(SolverOptions(strategy="single", workers=1), case)
            for name in members:
                changes, guess = CANDIDATES[name]
                if guess == "zero" and not np.any(us0):
                    continue  # the case's guess is zero already
                if guess == "zero" and args.no_zero and any(
                        fnmatch.fnmatchcase(case.name, g) for g in args.no_zero.split(",")):
                    continue
                if (case.name, name) in done:
                    continue
                guess_us = np.zeros_like(us0) if guess == "zero" else us0
                options = replace(base, **changes)
                future = pool.executor.submit(_run, problem, guess_us, options)
                jobs[future] = (case, problem, name, options)
        for future in as_completed(jobs):
            case, problem, name, options = jobs[future]
            run = future.result()
            xs_last = np.asarray(run["xs_last"])
            us = np.asarray(run.pop("us"))
            xs = problem.dynamics.rollout(problem.x0, us)
            assert np.allclose(xs[-1], xs_last)
            print(json.dumps({"case": case.name, "system": case.system, "member": name,
                              "options": asdict(options), "metric": case.metric_name,
                              case.metric_name: case.metric(problem, xs, us), **run}),
                  flush=True)


if __name__ == "__main__":
    main()
