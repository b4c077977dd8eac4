"""The scale-out flags of one run (``mpc`` and ``solve``): its per-knot Jacobians, line-search
trials and portfolio members on a Dask cluster instead of local worker processes.

Each chunk of knots is one Dask task (:class:`~hydroilqr.derivatives.parallel.
ParallelDifferentiator` through :class:`~hydroilqr.parallel.pool.WorkerPool`, which takes any
executor); every worker rebuilds the system from its recipe once. Results are the local pool's
bit for bit. Measured costs and an estimate for larger clusters: ``docs/scale_out.md``.
"""

from __future__ import annotations

import argparse
from collections.abc import Iterator
from contextlib import contextmanager

from hydroilqr.cli.parser import DEFAULT_WORKERS
from hydroilqr.core.errors import InputError
from hydroilqr.parallel.pool import WorkerPool


def add_scale_out_arguments(parser: argparse.ArgumentParser) -> None:
    """``--executor local|dask`` and ``--scheduler ADDRESS``."""
    g = parser.add_argument_group("scale-out")
    g.add_argument("--executor", choices=("local", "dask"), default="local",
                   help="where the per-knot Jacobians and line-search trials run: local worker "
                   "processes (--workers; default) or a Dask cluster (same results)")
    g.add_argument("--scheduler", default=None, metavar="ADDRESS",
                   help="a running Dask scheduler, e.g. tcp://10.0.0.5:8786 (with --executor "
                   "dask; without it a LocalCluster of --workers processes is started here)")


@contextmanager
def open_pool(args: argparse.Namespace) -> Iterator[WorkerPool | None]:
    """The worker pool the flags ask for: None for ``local`` (the solver starts its own), or
    one over a Dask client's executor, split into ``--workers`` chunks (default: the
    cluster's threads)."""
    if args.executor == "local":
        if args.scheduler:
            raise InputError("--scheduler needs --executor dask")
        yield None
        return
    from hydroilqr.tasks.sweeps import dask_client

    with dask_client(args.workers or DEFAULT_WORKERS, args.scheduler) as client:
        size = args.workers or max(1, sum(client.nthreads().values()))
        yield WorkerPool(size, executor=client.get_executor())
