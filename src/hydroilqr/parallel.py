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

import ast
import contextlib
import ctypes
import ctypes.util
import itertools
import multiprocessing
import os
import pickle
import signal
import sys
import threading
import time
from concurrent.futures import Executor, ProcessPoolExecutor
from multiprocessing import spawn
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from .derivatives import AutoSelect, Differentiator, KeypointDifferentiator
from .errors import InputError, positive_int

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


#: Start methods a local pool may use, safest first; ``fork`` only when asked for by name.
SAFE_START_METHODS = ("forkserver", "spawn")
_PR_SET_PDEATHSIG = 1  # from <linux/prctl.h>
_WATCH_PERIOD = 0.25  # seconds between the fallback watcher's checks of the parent


def default_start_method() -> str:
    """``forkserver`` where the platform has it, else ``spawn``."""
    available = multiprocessing.get_all_start_methods()
    return next(m for m in SAFE_START_METHODS if m in available)


def _set_parent_death_signal() -> bool:
    """Asks Linux to SIGKILL this process when its parent exits; False where unsupported."""
    if not sys.platform.startswith("linux"):
        return False
    try:
        libc = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6", use_errno=True)
        return libc.prctl(_PR_SET_PDEATHSIG, signal.SIGKILL, 0, 0, 0) == 0
    except (OSError, AttributeError):
        return False


def _owner_gone(owner: int) -> bool:
    try:
        os.kill(owner, 0)
    except ProcessLookupError:
        return True
    except PermissionError:
        return False
    try:  # a killed owner nobody has reaped yet is a zombie: dead, though its pid exists
        return Path(f"/proc/{owner}/stat").read_text().rsplit(")", 1)[1].split()[0] == "Z"
    except (OSError, IndexError):
        return False


def _watch_parent(parent: int, owner: int) -> None:
    # Re-parenting (to init or a subreaper) is how a process sees its parent die; the owner is
    # checked as well because under forkserver the direct parent is the fork server.
    while True:
        time.sleep(_WATCH_PERIOD)
        if os.getppid() != parent or _owner_gone(owner):
            os._exit(1)


def _release_fork_server() -> None:
    # The fork server exits when the last holder of its "alive" pipe closes it, but it hands
    # that pipe to every worker it forks; let go of it so that the server, and with it (by
    # the death signal) this worker, end when the owner ends.
    from multiprocessing import forkserver

    server = getattr(forkserver, "_forkserver", None)
    fd = getattr(server, "_forkserver_alive_fd", None)
    if fd is not None:
        with contextlib.suppress(OSError):
            os.close(fd)
        server._forkserver_alive_fd = None


def _init_worker(owner: int, start_method: str) -> None:
    """Worker initializer: die with the parent; leave Ctrl-C to the parent, which shuts down."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    parent = os.getppid()
    # The death signal follows the *thread* that forked this worker; only the fork server's
    # (single, permanent) thread is safe to bind to. spawn and fork workers may have been
    # started from any thread of the owner, so they rely on the watcher alone.
    if start_method == "forkserver":
        _release_fork_server()
        _set_parent_death_signal()
    if parent == 1 or (start_method != "forkserver" and parent != owner):
        os._exit(1)  # the parent died before the death signal was armed
    threading.Thread(target=_watch_parent, args=(parent, owner), daemon=True,
                     name="hydroilqr-parent-watch").start()


_GUARD_FIX = "put the script's code under `if __name__ == '__main__':` (or use workers=1)"


def _is_main_guard(test: ast.expr) -> bool:
    """Whether ``test`` is ``__name__ == "__main__"`` (either way round)."""
    if not (isinstance(test, ast.Compare) and len(test.ops) == 1
            and isinstance(test.ops[0], ast.Eq)):
        return False

    def is_name(node):
        return isinstance(node, ast.Name) and node.id == "__name__"

    def is_main(node):
        return isinstance(node, ast.Constant) and node.value == "__main__"

    left, right = test.left, test.comparators[0]
    return (is_name(left) and is_main(right)) or (is_main(left) and is_name(right))


def _guarded_lines(source: str) -> list[tuple[int, int]]:
    """Line ranges of the ``if __name__ == "__main__":`` blocks of a module's source."""
    return [(node.lineno, node.end_lineno or node.lineno) for node in ast.walk(ast.parse(source))
            if isinstance(node, ast.If) and _is_main_guard(node.test)]


def check_main_guard(start_method: str) -> None:
    """Refuses to start non-fork workers from a main script's unguarded top-level code.

    ``forkserver`` and ``spawn`` workers run the main script again (as ``__mp_main__``) before
    their first task. Started from code that is not under ``if __name__ == "__main__":``, each
    worker would try to start a pool of its own while bootstrapping; multiprocessing kills it
    for that and the pool breaks with an error that does not say why. Detected here from the
    call stack and the script's source, before any process starts; where either is not
    available (an interactive session, a compiled script) nothing is checked.

    Raises:
        InputError: The pool is being started by the main script's unguarded code, or by a
            worker re-running it.
    """
    if start_method == "fork":
        return
    if getattr(multiprocessing.current_process(), "_inheriting", False):
        raise InputError(f"a worker process re-ran the main script and reached code that starts "
                         f"workers: {_GUARD_FIX}")
    main = sys.modules.get("__main__")
    try:
        prep = spawn.get_preparation_data("hydroilqr-check")
    except Exception:  # a best-effort diagnosis must never stop a pool
        return
    # What the workers will re-run (multiprocessing skips a package's __main__ module).
    name = prep.get("init_main_from_name")
    if name is None and "init_main_from_path" not in prep:
        return
    if name is not None and (name == "__main__" or name.endswith(".__main__")):
        return
    frame = sys._getframe(1)
    while frame is not None and not (frame.f_code.co_name == "<module>"
                                     and frame.f_globals is getattr(main, "__dict__", None)):
        frame = frame.f_back
    if frame is None:
        return  # started later, from a thread or callback: the script's top level is past
    try:
        source = Path(frame.f_code.co_filename).read_text(encoding="utf-8")
        guards = _guarded_lines(source)
    except (OSError, UnicodeDecodeError, SyntaxError, ValueError):
        return
    line = frame.f_lineno
    if not any(start <= line <= stop for start, stop in guards):
        script = Path(frame.f_code.co_filename).name
        raise InputError(f"{script} line {line} starts worker processes from top-level code "
                         f"that every worker would re-run: {_GUARD_FIX}")


def process_executor(workers: int, start_method: str | None = None) -> ProcessPoolExecutor:
    """A local process pool whose workers never fork this process and die with it.

    Args:
        workers: Number of processes (>= 1).
        start_method: ``forkserver`` (default where available), ``spawn`` or ``fork``.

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
    return ProcessPoolExecutor(workers, mp_context=context, initializer=_init_worker,
                               initargs=(os.getpid(), method))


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
        if executor is None:
            executor = process_executor(count, start_method)
        self.executor = executor

    def warm_up(self, dynamics: DrakeDynamics) -> None:
        """Builds ``dynamics`` in the workers now rather than inside the first timed task."""
        recipe = dynamics.recipe
        futures = [self.executor.submit(_warm, recipe) for _ in range(2 * self.size)]
        for f in futures:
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
