"""Parallel efficiency of the per-knot Jacobians on a Mini Cheetah window, by chunking.

Usage:
    python benchmarks/bench_jacobian_chunks.py --from results/mini-cheetah-mpc [--start 200]
        [--workers 2] [--reps 3]

The window is 40 knots of a saved ``mpc`` run's executed trajectory from knot --start (on the
planning model the executed steps are the plans': a rollout, with the run's contacts), or the
standing robot's first window without --from. Each case computes the same Jacobians; cases
alternate within every repetition and the fastest pass counts. One JSON line per case: seconds,
parallel efficiency (serial seconds / (workers x seconds)), and for the parallel cases the bytes
sent and received per round (pickled task arguments and results, the IPC of one call).

Cases: ``serial`` (this process), ``equal`` (one contiguous chunk per worker, equal knot
counts), ``queue`` (``--queue-chunks`` chunks per worker, handed out as workers free up: the
first call of a :class:`ParallelDifferentiator`), ``balanced`` (one chunk per worker split by the
per-knot seconds earlier calls measured: its later calls before issue 22) and ``guided``
(chunks of decreasing measured cost handed out as workers free up: its later calls now).
"""

from __future__ import annotations

import argparse
import json
import pickle
import time
from pathlib import Path

import numpy as np

from hydroilqr.derivatives.methods import AutodiffJacobian
from hydroilqr.derivatives.parallel import ParallelDifferentiator, _jacobian_chunk
from hydroilqr.parallel.chunks import contiguous_chunks
from hydroilqr.parallel.pool import WorkerPool
from hydroilqr.storage.bundles import versions
from hydroilqr.tasks.mini_cheetah.task import MiniCheetahTask, params_from_dict


def window(source: Path | None, start: int, n: int = 40):
    """(dynamics, xs (n+1, nx), us (n, nu)) of the window."""
    if source is None:
        task = MiniCheetahTask(params_from_dict({"builder": {"ground": "halfspace"},
                                                 "ramp_time": 0.4}))
        us = task.initial_guess()[:n]
        return task.dynamics, task.dynamics.rollout(task.x0, us), us
    meta = json.loads((source / "mpc.json").read_text())
    data = np.load(source / "mpc.npz")
    task = MiniCheetahTask(params_from_dict(meta["params"]))
    return task.dynamics, data["xs"][start : start + n + 1], data["us"][start : start + n]


def round_bytes(dynamics, inner, xs, us, chunks) -> tuple[int, int]:
    """Pickled bytes sent (task arguments) and received (results) by one parallel call."""
    sent = received = 0
    for a, b in chunks:
        knots = np.arange(a, b)
        args = (dynamics.recipe, inner, xs[a : b + 1], us[a:b], knots - a)
        sent += len(pickle.dumps(args))
        received += len(pickle.dumps(_jacobian_chunk(*args)))
    return sent, received


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--from", dest="source", type=Path, default=None)
    parser.add_argument("--start", type=int, default=200)
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--queue-chunks", type=int, default=2)
    parser.add_argument("--reps", type=int, default=3)
    args = parser.parse_args()
    dynamics, xs, us = window(args.source, args.start)
    inner = AutodiffJacobian()
    contacts = [len(dynamics.contact_pairs(xs[k], us[k])) for k in range(len(us))]
    best: dict[str, float] = {}
    with WorkerPool(args.workers) as pool:
        pool.warm_up(dynamics)
        cases = {
            "serial": inner,
            "equal": ParallelDifferentiator(inner, pool, chunks_per_worker=1),
            "queue": ParallelDifferentiator(inner, pool, chunks_per_worker=args.queue_chunks),
            "balanced": ParallelDifferentiator(inner, pool, split="balanced"),
            "guided": ParallelDifferentiator(inner, pool, split="guided"),
        }
        for name in ("balanced", "guided"):
            cases[name].jacobians(dynamics, xs, us)  # measures the per-knot seconds
        reference = inner.jacobians(dynamics, xs, us)
        for _ in range(args.reps):
            for name, method in cases.items():
                if name in ("equal", "queue"):
                    method._cost = np.empty(0)  # always the first call's split
                started = time.perf_counter()
                A, B = method.jacobians(dynamics, xs, us)
                best[name] = min(best.get(name, np.inf), time.perf_counter() - started)
                assert np.array_equal(A, reference[0]) and np.array_equal(B, reference[1])
        splits = {"equal": contiguous_chunks(len(us), args.workers),
                  "queue": contiguous_chunks(len(us), args.workers * args.queue_chunks),
                  "balanced": cases["balanced"].chunks(np.arange(len(us)), args.workers),
                  "guided": cases["guided"].chunks(np.arange(len(us)), args.workers)}
    for name, seconds in best.items():
        row = {"case": name, "workers": 1 if name == "serial" else args.workers,
               "knots": len(us), "knots_in_contact": int(np.count_nonzero(contacts)),
               "seconds": round(seconds, 4),
               "efficiency": round(best["serial"] / (args.workers * seconds), 3)
               if name != "serial" else 1.0}
        if name in splits:
            row["chunks"] = len(splits[name])
            row["bytes_sent"], row["bytes_received"] = round_bytes(dynamics, inner, xs, us,
                                                                   splits[name])
        row["versions"] = versions()
        print(json.dumps(row), flush=True)


if __name__ == "__main__":
    main()
