"""Worker-pool start-up cost of each start method, interleaved in one process.

For every round and start method: seconds from creating a :class:`WorkerPool` until every worker
has answered a first task (``ready_s``), then until each has built the cart-pole system
(``warm_s``, what a solve pays before its first parallel task), and to close it (``close_s``).
Prints one JSON line per method with the medians over rounds.

Usage: python benchmarks/bench_pool_start.py [--rounds 3] [--workers 2]
"""

from __future__ import annotations

import argparse
import json
import multiprocessing
import os
import statistics
import time

from hydroilqr.parallel.pool import WorkerPool
from hydroilqr.tasks.cart_pole_wall import make_problem


def one_start(method: str, workers: int, dynamics) -> dict:
    start = time.perf_counter()
    pool = WorkerPool(workers, start_method=method)
    futures = [pool.executor.submit(os.getpid) for _ in range(workers)]
    pids = {f.result() for f in futures}
    ready = time.perf_counter() - start
    pool.warm_up(dynamics)
    warm = time.perf_counter() - start
    pool.close()
    return {"ready_s": ready, "warm_s": warm, "close_s": time.perf_counter() - start - warm,
            "distinct_workers": len(pids)}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rounds", type=int, default=3)
    parser.add_argument("--workers", type=int, default=2)
    args = parser.parse_args()
    dynamics = make_problem(horizon=10).dynamics
    methods = [m for m in ("fork", "forkserver", "spawn")
               if m in multiprocessing.get_all_start_methods()]
    samples: dict[str, list[dict]] = {m: [] for m in methods}
    for _ in range(args.rounds):
        for method in methods:  # interleaved: the machine's load hits every method alike
            samples[method].append(one_start(method, args.workers, dynamics))
    for method, runs in samples.items():
        print(json.dumps({"case": "pool-start", "method": method, "workers": args.workers,
                          "rounds": args.rounds,
                          **{k: round(statistics.median(r[k] for r in runs), 3)
                             for k in ("ready_s", "warm_s", "close_s")}}))


if __name__ == "__main__":
    main()
