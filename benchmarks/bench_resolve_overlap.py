"""Known steps against none, in lockstep on the Mini Cheetah (issue 22).

Two receding-horizon drivers run the default ``mpc mini-cheetah`` windows (window 40, shift 4,
2 iterations per resolve) on one worker pool, resolve by resolve, alternating which goes first:
``known steps`` as the library runs it (each resolve's first rollout takes the previous plan's
steps and simulates only its last 4) and ``plain`` (it simulates all 40, as before). Both
compute the same trajectory (checked bit for bit), so each resolve's pair does the same work
under nearly the same load: the ratio of their summed seconds is the figure on a shared
machine. One JSON line per case, then one for the check.

Usage:
    python benchmarks/bench_resolve_overlap.py [--resolves 20] [--v-des 1.0] [--workers 2]
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np

from hydroilqr import ILQR, SolverOptions
from hydroilqr.control.checkpoint import RunState
from hydroilqr.control.receding import RecedingHorizon
from hydroilqr.control.windows import RecedingHorizonConfig
from hydroilqr.parallel.pool import WorkerPool
from hydroilqr.tasks.mini_cheetah import MiniCheetahParams, MiniCheetahTask

CASES = ("known steps", "plain")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--resolves", type=int, default=20)
    parser.add_argument("--v-des", type=float, default=1.0)
    parser.add_argument("--workers", type=int, default=2)
    args = parser.parse_args()
    task = MiniCheetahTask(MiniCheetahParams(v_des=args.v_des))
    config = RecedingHorizonConfig(window=task.params.window, shift=4, resolves=args.resolves,
                                   max_iterations=2)
    with WorkerPool(args.workers) as pool:
        pool.warm_up(task.window_problem(0, task.x0).dynamics)
        drivers = {name: RecedingHorizon(ILQR(SolverOptions(workers=args.workers), pool=pool),
                                         task.window_problem, config) for name in CASES}
        states = {name: RunState.start(task.x0, task.initial_guess()) for name in CASES}
        seconds = dict.fromkeys(CASES, 0.0)
        for r in range(config.resolves):
            for name in CASES if r % 2 == 0 else CASES[::-1]:
                if name == "plain":
                    drivers[name]._known = None  # the first rollout simulates every step
                start = time.perf_counter()
                drivers[name]._resolve(r, states[name])  # one resolve, as run() does
                seconds[name] += time.perf_counter() - start
    for name in CASES:
        stats = states[name].stats
        print(json.dumps({"case": name, "resolves": config.resolves,
                          "seconds": round(seconds[name], 3),
                          "ratio_to_plain": round(seconds[name] / seconds["plain"], 3),
                          "jacobians": sum(s.jacobians for s in stats),
                          "reused": sum(s.reused for s in stats)}))
    same = all(np.array_equal(np.array(getattr(states[CASES[0]], f)),
                              np.array(getattr(states[CASES[1]], f)))
               for f in ("xs", "us", "gains"))
    print(json.dumps({"case": "check", "identical_trajectories": same}))


if __name__ == "__main__":
    main()
