"""Parameter sweeps: independent solves fanned out over any ``concurrent.futures.Executor``.

The unit of work is a module-level (picklable) function of one parameter record, so the same
sweep runs serially, on a local process pool or on a Dask cluster.
"""

from __future__ import annotations

import csv
import io
from collections.abc import Callable, Iterable, Iterator, Sequence
from concurrent.futures import Executor
from contextlib import contextmanager
from dataclasses import asdict, dataclass, fields

import numpy as np

from hydroilqr.core.errors import InputError, check_choice
from hydroilqr.ilqr.options import SolverOptions
from hydroilqr.ilqr.solver import ILQR
from hydroilqr.parallel.pool import WorkerPool
from hydroilqr.tasks import kinova_ball
from hydroilqr.tasks.cart_pole_wall import make_problem, summarize

EXECUTORS = ("local", "dask")


@contextmanager
def open_executor(kind: str = "local", jobs: int = 1, scheduler: str | None = None
                  ) -> Iterator[Executor | None]:
    """An executor for sweeps: ``local`` (``jobs`` processes; None = serial) or ``dask``.

    Args:
        kind: ``local`` or ``dask``.
        jobs: Local worker processes (1 runs serially in this process).
        scheduler: Address of a running Dask scheduler (e.g. ``tcp://10.0.0.5:8786``); without
            it a ``LocalCluster`` with ``jobs`` single-threaded worker processes is started.
    """
    check_choice("executor", kind, EXECUTORS)
    if kind == "local":
        if scheduler:
            raise InputError("--scheduler needs --executor dask")
        if jobs <= 1:
            yield None
            return
        # A WorkerPool's processes never fork this (threaded) process and die with it.
        with WorkerPool(jobs) as pool:
            yield pool.executor
        return
    with dask_client(jobs, scheduler) as client:
        yield client.get_executor()


@contextmanager
def dask_client(workers: int = 1, scheduler: str | None = None):
    """A ``dask.distributed`` client: of the running scheduler at ``scheduler`` (e.g.
    ``tcp://10.0.0.5:8786``), or of a ``LocalCluster`` with ``workers`` single-threaded worker
    processes started (and stopped) here.

    Raises:
        InputError: ``distributed`` is not installed, or the scheduler cannot be reached.
    """
    try:
        from distributed import Client, LocalCluster
    except ImportError as exc:  # pragma: no cover - depends on the installation
        raise InputError("--executor dask needs 'pip install hydroilqr[dask]'") from exc
    if scheduler:
        try:
            client = Client(scheduler, timeout=10)
        except OSError as exc:
            raise InputError(f"cannot reach the Dask scheduler at {scheduler}: {exc}") from exc
        with client:
            yield client
        return
    # The scheduler serves HTTP whatever the dashboard setting; a free port (":0") keeps two
    # clusters on one machine from fighting over 8787 (and warning about it).
    with LocalCluster(n_workers=max(workers, 1), threads_per_worker=1, processes=True,
                      dashboard_address=":0") as cluster, Client(cluster) as client:
        yield client


def run_grid(
    fn: Callable,
    params: Sequence,
    executor: Executor | None = None,
    on_done: Callable[[int, object], None] | None = None,
) -> list:
    """``[fn(p) for p in params]``, on ``executor`` when given; order is preserved.

    Args:
        fn: Picklable function of one parameter record.
        params: The records.
        executor: Where to run; serial in this process when None.
        on_done: Called as ``on_done(index, output)`` when each item finishes.
    """
    if executor is None:
        out = []
        for i, p in enumerate(params):
            out.append(fn(p))
            if on_done:
                on_done(i, out[-1])
        return out
    futures = [executor.submit(fn, p) for p in params]
    out = []
    for i, fut in enumerate(futures):
        out.append(fut.result())
        if on_done:
            on_done(i, out[-1])
    return out


@dataclass(frozen=True)
class ModulusCase:
    """One point of the modulus sweep (picklable work item)."""

    modulus: float
    options: SolverOptions
    contact_approximation: str = "lagged"


@dataclass(frozen=True)
class SweepPoint:
    """Outcome of one modulus: optimal cost, maximum overlap and whether the tip tunnelled."""

    modulus: float
    cost: float
    max_overlap: float
    tunnelled: bool
    final_angle_error: float
    iterations: int
    status: str
    solve_time: float


def solve_modulus_case(case: ModulusCase) -> SweepPoint:
    """Solves the cart-pole-with-wall problem at one tip modulus."""
    problem = make_problem(modulus=case.modulus, contact_approximation=case.contact_approximation)
    with ILQR(case.options) as solver:
        result = solver.solve(problem)
    summary = summarize(result.xs)
    return SweepPoint(
        modulus=case.modulus,
        cost=result.cost,
        max_overlap=summary["max_overlap"],
        tunnelled=summary["tunnelled"],
        final_angle_error=summary["final_angle_error"],
        iterations=result.iterations,
        status=result.status.value,
        solve_time=result.solve_time,
    )


def log_moduli(count: int = 9, low: float = 1e4, high: float = 1e8) -> np.ndarray:
    """``count`` moduli log-spaced from ``low`` to ``high`` Pa."""
    return np.logspace(np.log10(low), np.log10(high), count)


def modulus_sweep(
    moduli: Iterable[float],
    options: SolverOptions,
    contact_approximation: str = "lagged",
    executor: Executor | None = None,
    on_done: Callable[[int, SweepPoint], None] | None = None,
) -> list[SweepPoint]:
    """The paper's Fig. 8 experiment: one cart-pole solve per modulus (cold start each)."""
    cases = [ModulusCase(float(m), options, contact_approximation) for m in moduli]
    return run_grid(solve_modulus_case, cases, executor, on_done)


def tunnelling_onset(points: Sequence[SweepPoint]) -> float | None:
    """The largest modulus at which the tip tunnelled through the wall (None if never)."""
    moduli = [p.modulus for p in points if p.tunnelled]
    return max(moduli) if moduli else None


def points_csv(points: Sequence[SweepPoint]) -> bytes:
    """The sweep as CSV text (one row per modulus)."""
    buffer = io.StringIO()
    writer = csv.DictWriter(buffer, fieldnames=[f.name for f in fields(SweepPoint)])
    writer.writeheader()
    for p in points:
        writer.writerow(asdict(p))
    return buffer.getvalue().encode()


@dataclass(frozen=True)
class KinovaCase:
    """One Kinova-ball solve of a scenario grid (picklable work item)."""

    scenario: str
    torque_limits: bool
    options: SolverOptions


def solve_kinova_case(case: KinovaCase) -> dict:
    """Solves one Kinova scenario; returns its task metrics, cost, iterations and time."""
    problem = kinova_ball.make_problem(scenario=case.scenario, torque_limits=case.torque_limits)
    with ILQR(case.options) as solver:
        result = solver.solve(problem, kinova_ball.gravity_compensation(problem))
    return {
        **kinova_ball.summarize(problem, result.xs, result.us),
        "cost": result.cost,
        "iterations": result.iterations,
        "status": result.status.value,
        "solve_time": result.solve_time,
        "seconds_per_iteration": result.solve_time / max(result.iterations, 1),
        "derivative_method": result.derivative_method,
    }


def kinova_grid(scenarios: Sequence[str], limits: Sequence[bool], options: SolverOptions,
                executor: Executor | None = None,
                on_done: Callable[[int, dict], None] | None = None) -> list[dict]:
    """Every scenario with and/or without torque limits, fanned out over ``executor``."""
    cases = [KinovaCase(s, lim, options) for s in scenarios for lim in limits]
    return run_grid(solve_kinova_case, cases, executor, on_done)
