"""Speed benchmarks: every example, this library's default solver against the paper's algorithm.

Each case runs the baseline (``SolverOptions.vanilla()``: no regularization, plain backtracking,
serial autodiff) and the default configuration (with ``workers`` processes) on the same problem
in the same process, and reports one JSON-able record per run plus a comparison:

- ``speedup``: baseline wall time / default wall time;
- ``speedup_to_baseline_cost``: baseline wall time / the time the default solver took to first
  reach a cost no higher than the baseline's final cost (same quality, not just done sooner);
- per-phase seconds (derivatives, backward pass, forward pass) and per-iteration times.

For the receding-horizon example the compared cost is the paper's running cost summed along the
stitched, executed trajectory. Worker scaling runs the default solver's derivative phase on the
same trajectory with 1..``max_workers`` processes, its samples interleaved with serial ones.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Iterator
from contextlib import nullcontext
from dataclasses import replace

import numpy as np

from hydroilqr.control.receding import RecedingHorizon
from hydroilqr.control.windows import RecedingHorizonConfig
from hydroilqr.core.result import SolveResult
from hydroilqr.derivatives.methods import make_differentiator
from hydroilqr.derivatives.parallel import ParallelDifferentiator
from hydroilqr.ilqr.options import SolverOptions
from hydroilqr.ilqr.solver import ILQR
from hydroilqr.parallel.pool import WorkerPool
from hydroilqr.problem import Problem
from hydroilqr.tasks import kinova_ball
from hydroilqr.tasks.cart_pole_wall import make_problem as cart_pole_problem
from hydroilqr.tasks.mini_cheetah.task import MiniCheetahBuilder, MiniCheetahParams, MiniCheetahTask

EXAMPLE_CASES = ("cart-pole-wall", "kinova-forward", "kinova-left", "kinova-lift",
                 "kinova-forward-limits", "kinova-left-limits", "kinova-lift-limits",
                 "mini-cheetah")


def _time_to_cost(result: SolveResult, target: float) -> float | None:
    """Solver seconds until the cost first reached ``target`` (None if it never did)."""
    if result.initial_cost <= target:
        return 0.0
    elapsed = 0.0
    for record in result.history:
        elapsed += record.time_total
        if record.cost <= target + 1e-12 * abs(target):
            return elapsed
    return None


class BestSoFar:
    """An iteration callback that records (seconds since it was made, lowest cost so far) after
    every record, of any member: when a solve first reached a cost."""

    def __init__(self, initial_cost: float) -> None:
        self.start = time.perf_counter()
        self.best = float(initial_cost)
        self.trace: list[tuple[float, float]] = [(0.0, self.best)]

    def __call__(self, record) -> None:
        self.best = min(self.best, record.cost)
        self.trace.append((time.perf_counter() - self.start, self.best))

    def time_to(self, target: float) -> float | None:
        """Seconds until the lowest cost was at most ``target`` (None: never)."""
        return next((t for t, c in self.trace if c <= target + 1e-12 * abs(target)), None)


def solve_record(case: str, label: str, problem: Problem, us0, options: SolverOptions,
                 pool: WorkerPool | None) -> tuple[dict, SolveResult]:
    """Solves ``problem`` from ``us0`` once, timed, and returns its ``solve`` record and result.

    The record (shared by this module and the robustness suite) holds case, solver (``label``),
    kind, cost, status, iterations, wall seconds (``time_s``, solver construction excluded),
    the derivative method used and the worker count (1 without ``pool``); for a portfolio, the
    winning member and every member's outcome; and ``trace``, the lowest cost so far after
    each iteration with its second (:class:`BestSoFar`).
    """
    solver = ILQR(options, pool=pool)
    us0 = problem.check_inputs(us0)
    trace = BestSoFar(problem.cost(problem.dynamics.rollout(problem.x0, us0), us0))
    start = time.perf_counter()
    trace.start = start
    result = solver.solve(problem, us0, callback=trace)
    wall = time.perf_counter() - start
    return {
        "case": case, "solver": label, "kind": "solve", "cost": result.cost,
        "status": result.status.value, "iterations": result.iterations, "time_s": wall,
        "derivative_method": result.derivative_method,
        "workers": pool.size if pool is not None else 1,
        **({"member": result.member, "members": list(result.members)} if result.member else {}),
        "trace": trace.trace,
    }, result


def _solve_record(case: str, label: str, problem: Problem, us0, options: SolverOptions,
                  pool: WorkerPool | None) -> tuple[dict, SolveResult]:
    record, result = solve_record(case, label, problem, us0, options, pool)
    return {**record, "phase_times_s": result.phase_times(),
            "iteration_times_s": result.iteration_times().tolist()}, result


def _problems() -> Iterator[tuple[str, Problem, np.ndarray]]:
    problem = cart_pole_problem()
    yield "cart-pole-wall", problem, np.zeros((problem.horizon, problem.nu))
    for limits in (False, True):
        for scenario in ("forward", "left", "lift"):
            # Without limits: the paper's problem. With them: this library's example default.
            problem = kinova_ball.make_problem(scenario=scenario, torque_limits=limits)
            name = f"kinova-{scenario}" + ("-limits" if limits else "")
            yield name, problem, kinova_ball.gravity_compensation(problem)


def solve_cases(options: SolverOptions, pool: WorkerPool | None, cases=EXAMPLE_CASES,
                emit: Callable[[dict], None] = print) -> list[dict]:
    """Baseline vs default on every single-solve example; emits records as they finish."""
    records = []
    for case, problem, us0 in _problems():
        if case not in cases:
            continue
        base, _base_result = _solve_record(case, "vanilla", problem, us0, SolverOptions.vanilla(),
                                          None)
        emit(base)
        if pool is not None:
            pool.warm_up(problem.dynamics)
        default, result = _solve_record(case, "default", problem, us0, options, pool)
        emit(default)
        to_cost = _time_to_cost(result, base["cost"])
        comparison = {
            "case": case, "kind": "comparison", "cost_vanilla": base["cost"],
            "cost_default": default["cost"], "cost_not_worse": default["cost"] <= base["cost"],
            "speedup": base["time_s"] / default["time_s"],
            "time_to_vanilla_cost_s": to_cost,
            "speedup_to_baseline_cost": None if not to_cost else base["time_s"] / to_cost,
            "iterations_vanilla": base["iterations"], "iterations_default": default["iterations"],
        }
        emit(comparison)
        records += [base, default, comparison]
    return records


def _stitched_cost(task: MiniCheetahTask, xs: np.ndarray, us: np.ndarray) -> float:
    """The paper's running cost summed along an executed trajectory (moving nominal)."""
    space = task.dynamics.state_space
    e = space.diff(xs[:-1], np.stack([task.nominal(k) for k in range(len(us))]))
    return float(np.einsum("ki,i,ki->", e, task.Q, e) + np.einsum("ki,ij,kj->", us, task.R, us))


def mpc_case(options: SolverOptions, pool: WorkerPool | None, resolves: int = 10,
             emit: Callable[[dict], None] = print) -> list[dict]:
    """Baseline vs default receding horizon on the Mini Cheetah for ``resolves`` windows.

    The baseline runs the paper's algorithm on the paper's model (a compliant box ground);
    ``default-box`` runs this library's solver on that model, ``default`` on this library's
    default model (the half-space ground with the box's pressure field), so the comparison
    separates the solver's factor from the model's.
    """
    runs = (("vanilla", SolverOptions.vanilla(), None, "box"),
            ("default-box", options, pool, "box"),
            ("default", options, pool, "halfspace"))
    out = []
    for label, opts, p, ground in runs:
        task = MiniCheetahTask(MiniCheetahParams(v_des=1.0,
                                                 builder=MiniCheetahBuilder(ground=ground)))
        if p is not None:
            p.warm_up(task.dynamics)
        # The paper's runs iterate each window to its own stopping rule; ours use the driver's
        # default cap (5) and undamped warm starts.
        config = (RecedingHorizonConfig(resolves=resolves, max_iterations=1000)
                  if label == "vanilla" else RecedingHorizonConfig(resolves=resolves))
        driver = RecedingHorizon(ILQR(opts, pool=p), task.window_problem, config)
        start = time.perf_counter()
        result = driver.run(task.x0, task.initial_guess())
        wall = time.perf_counter() - start
        nq = task.dynamics.state_space.nq
        record = {
            "case": "mini-cheetah", "solver": label, "kind": "mpc", "ground": ground,
            "resolves": resolves, "time_s": wall,
            "stitched_cost": _stitched_cost(task, result.xs, result.us),
            "iterations": int(sum(s.iterations for s in result.stats)),
            "iterations_per_resolve": float(np.mean([s.iterations for s in result.stats])),
            "derivative_method": result.derivative_method,
            "mean_forward_velocity": float(np.mean(result.xs[:, nq + 3])),
            "iteration_times_s": result.iteration_times.tolist(),
            "phase_times_s": {p: float(sum(getattr(s, f"time_{p}") for s in result.stats))
                              for p in ("derivatives", "backward", "forward")},
        }
        emit(record)
        out.append(record)
    base, same_model, default = out
    comparison = {
        "case": "mini-cheetah", "kind": "comparison", "cost_vanilla": base["stitched_cost"],
        "cost_default": default["stitched_cost"],
        "cost_default_box": same_model["stitched_cost"],
        "cost_not_worse": default["stitched_cost"] <= base["stitched_cost"],
        "speedup": base["time_s"] / default["time_s"],
        "speedup_same_model": base["time_s"] / same_model["time_s"],
    }
    emit(comparison)
    return [*out, comparison]


def _interleaved_medians(fns, samples: int = 7) -> list[float]:
    """Median seconds of each callable, sampled in turn."""
    # Alternating the candidates sample by sample keeps this VM's drifting speed
    # (+-30 % over minutes) out of their ratio.
    for fn in fns:
        fn()  # first-use set-up untimed
    times = [[] for _ in fns]
    for _ in range(samples):
        for fn, out in zip(fns, times, strict=True):
            start = time.perf_counter()
            fn()
            out.append(time.perf_counter() - start)
    return [float(np.median(t)) for t in times]


def worker_scaling(max_workers: int, emit: Callable[[dict], None] = print) -> list[dict]:
    """Derivative-phase time with 1..max_workers processes on each example's trajectory."""
    records = []
    task = MiniCheetahTask(MiniCheetahParams(v_des=1.0))
    systems = [(case, problem, us0) for case, problem, us0 in _problems()
               if not case.endswith("-limits")]
    systems.append(("mini-cheetah", task.window_problem(0, task.x0), task.initial_guess()))
    for case, problem, us0 in systems:
        xs = problem.dynamics.rollout(problem.x0, us0)
        method = make_differentiator("auto")
        chosen = method.choose(problem.dynamics, xs, us0)

        dyn = problem.dynamics
        for workers in range(1, max_workers + 1):
            with WorkerPool(workers) as pool:
                pool.warm_up(dyn)
                diff = ParallelDifferentiator(chosen, pool)
                serial, seconds = _interleaved_medians(
                    [lambda c=chosen, d=dyn, x=xs, u=us0: c.jacobians(d, x, u),
                     lambda p=diff, d=dyn, x=xs, u=us0: p.jacobians(d, x, u)])
            record = {"case": case, "kind": "scaling", "workers": workers,
                      "method": chosen.name, "derivatives_s": seconds,
                      "in_process_serial_s": serial, "speedup_vs_serial": serial / seconds,
                      "parallel_efficiency": serial / (workers * seconds)}
            emit(record)
            records.append(record)
    return records


def run_all(workers: int, cases=EXAMPLE_CASES, mpc_resolves: int = 10, scaling: bool = True,
            emit: Callable[[dict], None] = print) -> list[dict]:
    """Every case; the default solver uses ``workers`` processes (started once, reused)."""
    # The pool below carries the workers. One solver, not the default portfolio: these are the
    # paper's per-iteration figures (a portfolio member's iterations run serially side by side;
    # the portfolio against the paper's algorithm is the robustness suite's job).
    options = replace(SolverOptions(), workers=1, strategy="single")
    records = []
    with WorkerPool(workers) if workers > 1 else nullcontext() as pool:
        records += solve_cases(options, pool, cases, emit)
        if "mini-cheetah" in cases:
            records += mpc_case(options, pool, mpc_resolves, emit)
    if scaling:
        records += worker_scaling(max(workers, 1), emit)
    return records
