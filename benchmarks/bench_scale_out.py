"""One Mini Cheetah receding-horizon run's Jacobians on more workers: local processes and a
Dask LocalCluster, measured; and an estimate for larger clusters from the measured parts.

Usage:
    python benchmarks/bench_scale_out.py [--workers 1,2,3,4] [--resolves 6] [--iterations 2]
        [--executors local,dask] [--scheduler ADDRESS]

For each executor and worker count: a run of --resolves windows (the defaults of ``hydroilqr
mpc mini-cheetah`` but --iterations per resolve) and the seconds per resolve over resolves 1..R-1
(resolve 0 starts cold: it linearizes every knot of every iteration and the workers build the
system). One JSON line per case, then one ``parts`` line: per resolve the knots linearized, the
Jacobian rounds, the seconds of one knot's Jacobian and of the serial rest (backward passes,
line-search rollouts, cost expansions), the bytes sent and received per round and the round
trip of an empty Dask task; then one ``estimate`` line per cluster size (8, 32, 64 workers) from

    T(W) = rest + rounds * latency + sum over rounds of ceil(knots_round / W) * t_knot
           + bytes per resolve / bandwidth

(knots split evenly: a round of n knots takes ceil(n / W) knot times; at most one knot per
worker and round, so past 40 workers only latency and the serial rest remain). ``--bandwidth``
(bytes/s, default 1e9 / 8: a 1 Gb/s network) and ``--latency`` (s; default the measured Dask
round trip) set the network's share.
"""

from __future__ import annotations

import argparse
import json
import math
import pickle
import statistics
import time

import numpy as np

from hydroilqr import ILQR, SolverOptions
from hydroilqr.control.receding import RecedingHorizon
from hydroilqr.control.windows import RecedingHorizonConfig
from hydroilqr.derivatives.methods import AutodiffJacobian
from hydroilqr.derivatives.parallel import _jacobian_chunk
from hydroilqr.parallel.pool import WorkerPool
from hydroilqr.storage.bundles import versions
from hydroilqr.tasks.mini_cheetah.task import MiniCheetahParams, MiniCheetahTask
from hydroilqr.tasks.sweeps import dask_client


def run(task: MiniCheetahTask, resolves: int, iterations: int, pool: WorkerPool | None,
        workers: int):
    config = RecedingHorizonConfig(window=task.params.window, shift=4, resolves=resolves,
                                   max_iterations=iterations)
    options = SolverOptions(workers=workers) if pool is None else SolverOptions()
    with ILQR(options, pool=pool) as solver:
        return RecedingHorizon(solver, task.window_problem, config).run(task.x0,
                                                                        task.initial_guess())


def round_trip(executor, count: int = 30) -> float:
    """Median seconds of an empty task's round trip."""
    times = []
    for _ in range(count):
        started = time.perf_counter()
        executor.submit(int, 0).result()
        times.append(time.perf_counter() - started)
    return statistics.median(times)


def knot_seconds(task: MiniCheetahTask, xs: np.ndarray, us: np.ndarray) -> float:
    """Fastest of three passes of one autodiff Jacobian per knot over a window (this process)."""
    inner = AutodiffJacobian()
    best = np.inf
    for _ in range(3):
        started = time.perf_counter()
        inner.jacobians(task.dynamics, xs, us)
        best = min(best, (time.perf_counter() - started) / len(us))
    return best


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--workers", default="1,2,3,4")
    parser.add_argument("--executors", default="local,dask")
    parser.add_argument("--scheduler", default=None)
    parser.add_argument("--resolves", type=int, default=6)
    parser.add_argument("--iterations", type=int, default=2)
    parser.add_argument("--bandwidth", type=float, default=1e9 / 8)
    parser.add_argument("--latency", type=float, default=None)
    parser.add_argument("--sizes", default="8,32,64")
    args = parser.parse_args()
    task = MiniCheetahTask(MiniCheetahParams())
    latency = None
    last = None
    for kind in args.executors.split(","):
        for n in (int(w) for w in args.workers.split(",")):
            if kind == "local":
                result = run(task, args.resolves, args.iterations, None, n)
            else:
                with dask_client(n, args.scheduler) as client:
                    executor = client.get_executor()
                    latency = latency or round_trip(executor)
                    result = run(task, args.resolves, args.iterations, WorkerPool(n, executor), n)
            warm = result.stats[1:]
            print(json.dumps({"case": kind, "workers": n, "resolves": len(warm),
                              "seconds_per_resolve": round(float(np.mean(
                                  [s.solve_time for s in warm])), 3),
                              "jacobian_seconds_per_resolve": round(float(np.mean(
                                  [s.time_derivatives + s.time_policy for s in warm])), 3),
                              "knots_per_resolve": float(np.mean([s.jacobians for s in warm]))}),
                  flush=True)
            last = result
    # The parts of a resolve, from a serial pass over the last run's executed windows.
    xs, us = last.xs[-41:], last.us[-40:]
    t_knot = knot_seconds(task, xs, us)
    warm = last.stats[1:]
    knots = float(np.mean([s.jacobians for s in warm]))
    rounds = float(np.mean([s.iterations + 1 for s in warm]))  # each iteration's and the final
    seconds = float(np.mean([s.solve_time for s in warm]))
    jac_seconds = float(np.mean([s.time_derivatives + s.time_policy for s in warm]))
    rest = seconds - jac_seconds
    args_bytes = len(pickle.dumps((task.dynamics.recipe, AutodiffJacobian(), xs, us,
                                   np.arange(40))))
    result_bytes = len(pickle.dumps(_jacobian_chunk(task.dynamics.recipe, AutodiffJacobian(),
                                                    xs[:2], us[:1], np.arange(1)))) * 40
    per_resolve_bytes = (args_bytes + result_bytes) * knots / 40
    latency = args.latency if args.latency is not None else (latency or 0.0)
    print(json.dumps({"case": "parts", "knots_per_resolve": knots, "rounds_per_resolve": rounds,
                      "knot_seconds": round(t_knot, 4), "rest_seconds": round(rest, 3),
                      "bytes_sent_per_40_knots": args_bytes,
                      "bytes_received_per_40_knots": result_bytes,
                      "round_trip_seconds": round(latency, 5), "versions": versions()}),
          flush=True)
    tail = knots - (rounds - 1) * 40  # the first round linearizes only the new knots
    for size in (int(s) for s in args.sizes.split(",")):
        compute = (math.ceil(tail / size) + (rounds - 1) * math.ceil(40 / size)) * t_knot
        estimate = rest + rounds * latency + compute + per_resolve_bytes / args.bandwidth
        print(json.dumps({"case": "estimate", "workers": size,
                          "seconds_per_resolve": round(estimate, 3),
                          "real_time_factor": round(estimate / (4 * task.params.time_step), 2),
                          "bandwidth_bytes_per_s": args.bandwidth}), flush=True)


if __name__ == "__main__":
    main()
