"""Per-knot Jacobians on a :class:`~hydroilqr.parallel.pool.WorkerPool`, identical to serial.

Work is split into contiguous chunks of knots and each chunk runs the same code as the serial
path, so results are identical bit for bit whatever the number of workers.
"""

from __future__ import annotations

import time

import numpy as np

from hydroilqr.core.errors import check_choice
from hydroilqr.derivatives.keypoints import KeypointDifferentiator
from hydroilqr.derivatives.methods import AutoSelect, Differentiator
from hydroilqr.derivatives.reuse import ReuseJacobians
from hydroilqr.model.recipes import system_from_recipe
from hydroilqr.parallel.chunks import balanced_chunks, contiguous_chunks, guided_chunks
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


#: How a call splits its knots: see :class:`ParallelDifferentiator`.
SPLITS = ("guided", "balanced")


class ParallelDifferentiator(Differentiator):
    """Runs another differentiator on contiguous chunks of knots across a :class:`WorkerPool`.

    Args:
        inner: The method each worker applies knot by knot (must be picklable).
        pool: The worker pool.
        chunks_per_worker: Chunks per worker of a call with nothing measured yet (>= 1).
        split: ``balanced`` (default): one chunk per worker of equal measured cost;
            ``guided``: chunks of decreasing measured cost, handed out as workers free up
            (:func:`~hydroilqr.parallel.chunks.guided_chunks`).

    Attributes:
        workers: Workers a call may use (None: all of ``pool``); a solve sharing the pool with
            others sets its share here.

    Contact knots cost ~10x free-flight ones and cluster in time, so equal-count chunks leave a
    worker idle. Each call therefore times its knots, and a later call over knots already
    timed (by their index in the trajectory: a receding horizon's calls cover all of a window
    or only its new tail) splits them by that measured cost (averaged over calls). The Jacobians
    do not depend on the split. A call with a knot not timed yet uses ``chunks_per_worker``
    equal-count chunks per worker, so that the workers even out by themselves. One chunk per
    worker (``balanced``) has the fewest round trips but leaves the others idle while a worker
    that a busy core slows finishes; ``guided`` ends on small chunks instead.
    """

    def __init__(self, inner: Differentiator, pool: WorkerPool, chunks_per_worker: int = 2,
                 split: str = "balanced"):
        check_choice("chunk split", split, SPLITS)
        self.inner = inner
        self.pool = pool
        self.chunks_per_worker = chunks_per_worker
        self.split = split
        self.name = inner.name
        self.workers: int | None = None
        self._cost = np.empty(0)  # measured seconds per knot index (NaN: not measured yet)

    def knot(self, dynamics, x, u, x_next):
        return self.inner.knot(dynamics, x, u, x_next)

    def chunks(self, knots: np.ndarray, workers: int) -> list[tuple[int, int]]:
        """The (start, stop) pieces of ``knots`` (indices into it) a call hands out."""
        cost = self._cost[knots] if len(knots) and knots.max() < len(self._cost) else None
        if cost is None or np.isnan(cost).any():
            return contiguous_chunks(len(knots), workers * self.chunks_per_worker)
        # One round trip per worker (balanced): on small systems the IPC is a visible share.
        return (guided_chunks(cost, workers) if self.split == "guided" else
                balanced_chunks(cost, workers))

    def jacobians(self, dynamics, xs, us, knots=None):
        knots = np.arange(us.shape[0]) if knots is None else np.asarray(knots, dtype=int)
        if not len(knots):
            return np.empty((0, dynamics.ndx, dynamics.ndx)), np.empty((0, dynamics.ndx,
                                                                         dynamics.nu))
        recipe = dynamics.recipe
        # An AutoSelect decides here, once, so every worker runs the same method.
        inner = self.inner.choose(dynamics, xs, us) if isinstance(self.inner, AutoSelect) else (
            self.inner)
        workers = self.pool.size if self.workers is None else self.workers
        futures = []
        for start, stop in self.chunks(knots, workers):
            chunk = knots[start:stop]
            lo, hi = int(chunk.min()), int(chunk.max())
            futures.append(self.pool.executor.submit(
                _jacobian_chunk, recipe, inner, xs[lo : hi + 2], us[lo : hi + 1], chunk - lo))
        results = [f.result() for f in futures]
        self._remember(knots, np.concatenate([r[2] for r in results]))
        return np.concatenate([r[0] for r in results]), np.concatenate([r[1] for r in results])

    def _remember(self, knots: np.ndarray, seconds: np.ndarray) -> None:
        """Averages the measured seconds into the per-knot costs (one call is noisy)."""
        if knots.max() >= len(self._cost):
            grown = np.full(knots.max() + 1, np.nan)
            grown[: len(self._cost)] = self._cost
            self._cost = grown
        old = self._cost[knots]
        self._cost[knots] = np.where(np.isnan(old), seconds, 0.5 * (old + seconds))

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
