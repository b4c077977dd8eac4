"""Per-knot Jacobians on a :class:`~hydroilqr.parallel.pool.WorkerPool`, identical to serial.

Work is split into contiguous chunks of knots and each chunk runs the same code as the serial
path, so results are identical bit for bit whatever the number of workers.
"""

from __future__ import annotations

import time

import numpy as np

from hydroilqr.derivatives.keypoints import KeypointDifferentiator
from hydroilqr.derivatives.methods import AutoSelect, Differentiator
from hydroilqr.derivatives.reuse import ReuseJacobians
from hydroilqr.model.recipes import system_from_recipe
from hydroilqr.parallel.chunks import balanced_chunks, contiguous_chunks
from hydroilqr.parallel.pool import WorkerPool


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
    A :class:`ReuseJacobians` stays in this process too (a new one around the parallel inner
    method), where the knots it remembers are.
    """
    if isinstance(differentiator, KeypointDifferentiator):
        return differentiator.with_inner(parallelize(differentiator.inner, pool))
    if isinstance(differentiator, ReuseJacobians):
        return ReuseJacobians(parallelize(differentiator.inner, pool), differentiator.windows)
    return ParallelDifferentiator(differentiator, pool)
