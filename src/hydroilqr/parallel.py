"""Per-knot work on a pool of worker processes, each holding its own copy of the system.

pydrake holds the GIL, so threads do not help; processes do, but pydrake objects do not pickle.
A :class:`~hydroilqr.dynamics.DrakeDynamics` therefore pickles as its *recipe* (its class, builder
and config), and every process keeps the systems it has rebuilt in :data:`_SYSTEMS`, keyed by
recipe, so a worker builds each system once and reuses it for every later task (iterations,
line-search trials, receding-horizon resolves).

The pool is any ``concurrent.futures.Executor``: a local process pool by default, or e.g. a
``dask.distributed`` client's ``get_executor()``. Work is split into contiguous chunks of knots and
each chunk runs the same code as the serial path, so results are identical bit for bit whatever
the number of workers.
"""

from __future__ import annotations

import itertools
import multiprocessing
import os
import pickle
import time
from concurrent.futures import Executor, ProcessPoolExecutor
from typing import TYPE_CHECKING

import numpy as np

from .derivatives import AutoSelect, Differentiator, KeypointDifferentiator
from .errors import InputError

if TYPE_CHECKING:
    from .dynamics import DrakeDynamics

#: Systems rebuilt in this process, by recipe (the pickled (class, builder, config)).
_SYSTEMS: dict[bytes, DrakeDynamics] = {}


def register_system(recipe: bytes, dynamics: DrakeDynamics) -> None:
    """Makes ``dynamics`` the system this process uses for ``recipe`` (if it has none yet)."""
    _SYSTEMS.setdefault(recipe, dynamics)


def system_from_recipe(recipe: bytes) -> DrakeDynamics:
    """This process's copy of the system described by ``recipe``, built on first use."""
    dynamics = _SYSTEMS.get(recipe)
    if dynamics is None:
        cls, builder, config = pickle.loads(recipe)
        dynamics = cls(builder, config)
        _SYSTEMS[recipe] = dynamics
    return dynamics


def _warm(recipe: bytes) -> int:
    system_from_recipe(recipe)
    return os.getpid()


class WorkerPool:
    """A pool of processes for derivatives and line-search trials, started once and reused.

    Args:
        workers: Number of worker processes (>= 1); ignored when ``executor`` is given, except as
            the number of chunks to split work into.
        executor: Use this executor (e.g. ``dask.distributed.Client(...).get_executor()``)
            instead of starting processes; the caller keeps ownership.
        start_method: ``multiprocessing`` start method of a local pool. ``fork`` starts in
            milliseconds; use ``spawn`` if the parent process runs threads.
    """

    def __init__(
        self,
        workers: int | None = None,
        executor: Executor | None = None,
        start_method: str = "fork",
    ) -> None:
        count = workers if workers is not None else (os.cpu_count() or 1)
        if not isinstance(count, int) or count < 1:
            raise InputError(f"workers must be a positive integer, got {workers!r}")
        self.size = count
        self._owned = executor is None
        if executor is None:
            if start_method not in multiprocessing.get_all_start_methods():
                raise InputError(f"unknown start method {start_method!r}")
            context = multiprocessing.get_context(start_method)
            executor = ProcessPoolExecutor(count, mp_context=context)
        self.executor = executor

    def warm_up(self, dynamics: DrakeDynamics) -> None:
        """Builds ``dynamics`` in the workers now rather than inside the first timed task."""
        recipe = dynamics.recipe
        futures = [self.executor.submit(_warm, recipe) for _ in range(2 * self.size)]
        for f in futures:
            f.result()

    def close(self) -> None:
        """Shuts the processes down (only if this pool started them)."""
        if self._owned:
            self.executor.shutdown(wait=True, cancel_futures=True)

    def __enter__(self) -> WorkerPool:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def contiguous_chunks(count: int, parts: int) -> list[tuple[int, int]]:
    """Splits range(count) into at most ``parts`` contiguous (start, stop) near-equal pieces."""
    parts = max(1, min(parts, count))
    edges = np.linspace(0, count, parts + 1).round().astype(int)
    return [(int(a), int(b)) for a, b in itertools.pairwise(edges) if b > a]


def _jacobian_chunk(
    recipe: bytes, inner: Differentiator, xs: np.ndarray, us: np.ndarray, knots: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The chunk's Jacobians and the seconds each knot took (to balance the next split)."""
    dynamics = system_from_recipe(recipe)
    A = np.empty((len(knots), dynamics.ndx, dynamics.ndx))
    B = np.empty((len(knots), dynamics.ndx, dynamics.nu))
    seconds = np.empty(len(knots))
    for i, k in enumerate(knots):
        start = time.perf_counter()
        A[i], B[i] = inner.knot(dynamics, xs[k], us[k], xs[k + 1])
        seconds[i] = time.perf_counter() - start
    return A, B, seconds


def balanced_chunks(costs: np.ndarray, parts: int) -> list[tuple[int, int]]:
    """Contiguous (start, stop) pieces of range(len(costs)) with near-equal total cost."""
    n = len(costs)
    parts = max(1, min(parts, n))
    cumulative = np.concatenate([[0.0], np.cumsum(np.maximum(costs, 1e-12))])
    targets = cumulative[-1] * np.arange(1, parts) / parts
    inner = np.searchsorted(cumulative, targets)
    edges = np.unique(np.concatenate([[0], np.clip(inner, 1, n - 1), [n]]))
    return [(int(a), int(b)) for a, b in itertools.pairwise(edges) if b > a]


class ParallelDifferentiator(Differentiator):
    """Runs another differentiator on contiguous chunks of knots across a :class:`WorkerPool`.

    Args:
        inner: The method each worker applies knot by knot (must be picklable).
        pool: The worker pool.
        chunks_per_worker: Chunks per worker (>= 1).

    Attributes:
        workers: Workers a call may use (None: all of ``pool``); a solve sharing the pool with
            others sets its share here.

    Contact knots cost ~10x free-flight ones and cluster in time, so equal-count chunks leave a
    worker idle. Each call therefore times its chunks and the next call over the same knots
    splits them by that measured cost into one chunk per worker (still contiguous; the
    Jacobians do not depend on the split). Only the first call, with nothing measured yet, uses
    ``chunks_per_worker`` smaller chunks so that the workers even out by themselves.
    """

    def __init__(self, inner: Differentiator, pool: WorkerPool, chunks_per_worker: int = 2):
        self.inner = inner
        self.pool = pool
        self.chunks_per_worker = chunks_per_worker
        self.name = inner.name
        self.workers: int | None = None
        self._cost: np.ndarray | None = None  # measured seconds per knot of the last call

    def knot(self, dynamics, x, u, x_next):
        return self.inner.knot(dynamics, x, u, x_next)

    def jacobians(self, dynamics, xs, us, knots=None):
        knots = np.arange(us.shape[0]) if knots is None else np.asarray(knots, dtype=int)
        recipe = dynamics.recipe
        # An AutoSelect decides here, once, so every worker runs the same method.
        inner = self.inner.choose(dynamics, xs, us) if isinstance(self.inner, AutoSelect) else (
            self.inner)
        workers = self.pool.size if self.workers is None else self.workers
        if self._cost is not None and len(self._cost) == len(knots):
            # One round trip per worker: on small systems the IPC is a visible share.
            chunks = balanced_chunks(self._cost, workers)
        else:
            chunks = contiguous_chunks(len(knots), workers * self.chunks_per_worker)
        futures = []
        for start, stop in chunks:
            chunk = knots[start:stop]
            lo, hi = int(chunk[0]), int(chunk[-1])
            futures.append(
                self.pool.executor.submit(
                    _jacobian_chunk,
                    recipe,
                    inner,
                    xs[lo : hi + 2],
                    us[lo : hi + 1],
                    chunk - lo,
                )
            )
        results = [f.result() for f in futures]
        if not results:
            return (
                np.empty((0, dynamics.ndx, dynamics.ndx)),
                np.empty((0, dynamics.ndx, dynamics.nu)),
            )
        measured = np.concatenate([r[2] for r in results])
        # Averaged over calls: one chunk per worker leaves no slack for a noisy timing.
        same = self._cost is not None and len(self._cost) == len(measured)
        self._cost = 0.5 * (self._cost + measured) if same else measured
        return np.concatenate([r[0] for r in results]), np.concatenate([r[1] for r in results])

    def __repr__(self) -> str:
        return f"ParallelDifferentiator({self.inner!r}, workers={self.pool.size})"


def parallelize(differentiator: Differentiator, pool: WorkerPool) -> Differentiator:
    """``differentiator`` with its per-knot work spread over ``pool``.

    Keypoints stay outermost: a :class:`KeypointDifferentiator` selects its knots in this
    process and hands each round to its inner method, so the parallel layer goes around that
    inner method (a copy is returned; the caller's object is left as it was). Wrapped the other
    way round, the workers would call the keypoints' per-knot ``knot`` and compute every knot.
    """
    if isinstance(differentiator, KeypointDifferentiator):
        return differentiator.with_inner(parallelize(differentiator.inner, pool))
    return ParallelDifferentiator(differentiator, pool)
