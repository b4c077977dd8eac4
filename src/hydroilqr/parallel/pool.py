"""Per-knot work on a pool of worker processes, each holding its own copy of the system.

pydrake holds the GIL, so threads do not help; processes do, but pydrake objects do not pickle.
A :class:`~hydroilqr.model.dynamics.DrakeDynamics` therefore pickles as its *recipe*, which
every worker rebuilds once (:mod:`hydroilqr.model.recipes`) and reuses for every later task
(iterations, line-search trials, receding-horizon resolves).

The pool is any ``concurrent.futures.Executor``: a local process pool by default, or e.g. a
``dask.distributed`` client's ``get_executor()``; what runs on it (per-knot Jacobians in
:mod:`hydroilqr.derivatives.parallel`, line-search trials, portfolio members) gives the same
results bit for bit whatever the number of workers.

Local workers are started with ``forkserver`` (``spawn`` where that is unavailable), never by
forking this process: it runs threads (numpy's BLAS pool, pydrake's, a progress bar), and a fork
copies their locks in whatever state they are. Each worker dies with its parent however the
parent ends (SIGKILL included): on Linux through ``PR_SET_PDEATHSIG``, elsewhere (and as a
backstop) through a thread that notices the worker has been re-parented. As with any non-fork
pool, a script that starts workers needs the ``if __name__ == "__main__":`` guard: each worker
re-runs the main script's unguarded code, so a pool started from it would start pools in its
workers. :func:`process_executor` refuses that up front with a one-line :class:`InputError`
rather than letting every worker die and the pool break.
"""

from __future__ import annotations

import itertools
import multiprocessing
import os
import sys
from collections.abc import Iterable
from concurrent.futures import Executor, Future, ProcessPoolExecutor
from typing import TYPE_CHECKING

from hydroilqr.core.errors import InputError, positive_int
from hydroilqr.model.recipes import system_from_recipe
from hydroilqr.parallel.guard import check_main_guard
from hydroilqr.parallel.lifecycle import _init_worker

if TYPE_CHECKING:
    from hydroilqr.model.dynamics import DrakeDynamics


def _warm(recipe: bytes) -> int:
    system_from_recipe(recipe)
    return os.getpid()


#: Slots of a pool's table of cancelled batches (a batch's slot is its id modulo this): more
#: than any number of batches in flight at once.
CANCEL_SLOTS = 64

#: In a worker of a local pool: that pool's table of cancelled batch ids (shared memory).
_cancelled_batches = None


def _init_pool_worker(owner: int, start_method: str, cancelled) -> None:
    global _cancelled_batches
    _cancelled_batches = cancelled
    _init_worker(owner, start_method)


def batch_cancelled(batch: int) -> bool:
    """In a worker: whether the owner cancelled ``batch`` (:meth:`WorkerPool.cancel`); always
    False in the owner's process and on executors without a cancel table (e.g. Dask)."""
    table = _cancelled_batches
    return batch > 0 and table is not None and table[batch % CANCEL_SLOTS] == batch


#: Start methods a local pool may use, safest first; ``fork`` only when asked for by name.
SAFE_START_METHODS = ("forkserver", "spawn")


def default_start_method() -> str:
    """``forkserver`` where the platform has it, else ``spawn``."""
    available = multiprocessing.get_all_start_methods()
    return next(m for m in SAFE_START_METHODS if m in available)


def process_executor(workers: int, start_method: str | None = None,
                     cancelled=None) -> ProcessPoolExecutor:
    """A local process pool whose workers never fork this process and die with it.

    Args:
        workers: Number of processes (>= 1).
        start_method: ``forkserver`` (default where available), ``spawn`` or ``fork``.
        cancelled: A shared array of :data:`CANCEL_SLOTS` int64 made by the same start
            method's context, the workers' table for :func:`batch_cancelled` (None: none).

    Raises:
        InputError: Unknown start method, or called from a script's unguarded top-level code
            (see :func:`check_main_guard`).
    """
    method = start_method or default_start_method()
    if method not in multiprocessing.get_all_start_methods():
        raise InputError(f"unknown start method {method!r}; choose one of: "
                         f"{', '.join(multiprocessing.get_all_start_methods())}")
    check_main_guard(method)
    context = multiprocessing.get_context(method)
    if method == "forkserver":
        # By default the fork server imports the main script, and with it numpy and pydrake,
        # which start threads: it would fork a threaded process after all, and take seconds to
        # exit when its owner dies. Preloading nothing keeps it a bare, single-threaded Python.
        # (Only takes effect if this process has not started its fork server yet.)
        context.set_forkserver_preload([])
    return ProcessPoolExecutor(workers, mp_context=context, initializer=_init_pool_worker,
                               initargs=(os.getpid(), method, cancelled))


def _stop_now(executor: ProcessPoolExecutor) -> None:
    """Cancels queued work and terminates the workers without waiting for running tasks."""
    executor.shutdown(wait=False, cancel_futures=True)
    terminate = getattr(executor, "terminate_workers", None)  # Python >= 3.14
    if terminate is not None:
        terminate()
        return
    processes = list((getattr(executor, "_processes", None) or {}).values())
    for process in processes:
        process.terminate()
    for process in processes:
        process.join(timeout=5)


class WorkerPool:
    """A pool of processes for derivatives and line-search trials, started once and reused.

    Args:
        workers: Number of worker processes (>= 1); ignored when ``executor`` is given, except as
            the number of chunks to split work into.
        executor: Use this executor (e.g. ``dask.distributed.Client(...).get_executor()``)
            instead of starting processes; the caller keeps ownership.
        start_method: ``multiprocessing`` start method of a local pool: ``forkserver`` (the
            default where available, else ``spawn``) or ``spawn``; ``fork`` starts fastest but
            forks a multi-threaded process (deadlock-prone, warned about from Python 3.12).

    Workers die with this process whatever ends it. Closing the pool while a
    ``KeyboardInterrupt`` or ``SystemExit`` propagates (Ctrl-C, or SIGTERM turned into one by
    the CLI) terminates the workers at once instead of waiting for their running tasks.

    Work whose result may turn out unneeded (line-search trials after one is accepted) is
    submitted as a *batch* (:meth:`batch`); :meth:`cancel` drops its queued tasks and tells a
    local pool's running ones to stop early through shared memory (:func:`batch_cancelled`).
    """

    def __init__(
        self,
        workers: int | None = None,
        executor: Executor | None = None,
        start_method: str | None = None,
    ) -> None:
        count = positive_int("workers", workers if workers is not None else (os.cpu_count() or 1))
        self.size = count
        self._owned = executor is None
        self._cancelled = None
        self._batches = itertools.count(1)
        self._warming: dict[bytes, list[Future]] = {}
        if executor is None:
            method = start_method or default_start_method()
            if method in multiprocessing.get_all_start_methods():
                self._cancelled = multiprocessing.get_context(method).RawArray(
                    "q", CANCEL_SLOTS)
            executor = process_executor(count, method, self._cancelled)
        self.executor = executor

    def batch(self) -> int:
        """A new batch id (> 0) for tasks :meth:`cancel` may stop together."""
        return next(self._batches)

    def cancel(self, batch: int, futures: Iterable[Future] = ()) -> None:
        """Cancels ``futures`` not yet started and asks the running tasks of ``batch`` to stop
        (they poll :func:`batch_cancelled`); their results must not be used."""
        for future in futures:
            future.cancel()
        if self._cancelled is not None:
            self._cancelled[batch % CANCEL_SLOTS] = batch

    def prepare(self, dynamics: DrakeDynamics) -> None:
        """Starts the workers building ``dynamics`` (starting the workers themselves if need
        be) and returns at once; :meth:`ready` says when they are done. Does nothing if that
        is under way or done."""
        recipe = dynamics.recipe
        if recipe not in self._warming:
            # Twice the workers: a worker that answers first takes a second task, so every
            # worker most likely gets one.
            self._warming[recipe] = [self.executor.submit(_warm, recipe)
                                     for _ in range(2 * self.size)]

    def ready(self, dynamics: DrakeDynamics) -> bool:
        """Whether the workers have built ``dynamics`` (after :meth:`prepare`)."""
        futures = self._warming.get(dynamics.recipe)
        return futures is not None and all(f.done() for f in futures)

    def warm_up(self, dynamics: DrakeDynamics) -> None:
        """Builds ``dynamics`` in the workers now rather than inside the first timed task."""
        self.prepare(dynamics)
        for f in self._warming[dynamics.recipe]:
            f.result()

    def close(self) -> None:
        """Shuts the processes down (only if this pool started them)."""
        if not self._owned:
            return
        # Called from __exit__ (ours or a solver's) while an interrupt propagates: the user
        # wants out now, not after the running chunks finish.
        if isinstance(sys.exc_info()[1], KeyboardInterrupt | SystemExit) and isinstance(
                self.executor, ProcessPoolExecutor):
            _stop_now(self.executor)
        else:
            self.executor.shutdown(wait=True, cancel_futures=True)

    def __enter__(self) -> WorkerPool:
        return self

    def __exit__(self, *exc) -> None:
        self.close()
