"""Iterative LQR with control limits, adaptive regularization and a line search.

Each iteration linearizes the dynamics (A_k, B_k) and expands the cost to second order around the
current trajectory (x_bar, u_bar), runs the backward pass (:mod:`~hydroilqr.ilqr.backward`: the
feedforward kappa and gains K, with the input limits as a box QP) and a forward pass
(:mod:`~hydroilqr.ilqr.line_search`: rollouts of u = u_bar - eps kappa - K diff(x, x_bar) for
decreasing step sizes eps, the first with enough actual reduction accepted). The regularization
mu follows Tassa, Erez and Todorov (IROS 2012): it grows after a failed line search and shrinks
after a success.

A solve is a :class:`~hydroilqr.ilqr.state.SolverState` advanced by :meth:`ILQR.step`
(derivatives, backward pass, line search, mu schedule: Crocoddyl's computeDirection and tryStep)
and judged after each step by a separate :class:`~hydroilqr.ilqr.stop.StopRule`;
:meth:`ILQR.finish` makes the result, with the feedback policy of the returned trajectory.
:meth:`ILQR.solve` chains them, for one configuration or a portfolio of them
(:mod:`~hydroilqr.ilqr.strategy`). The settings are :class:`~hydroilqr.ilqr.options.SolverOptions`.
"""

from __future__ import annotations

import time
from collections.abc import Callable

import numpy as np

from hydroilqr.core.errors import DynamicsError, HydroIlqrError, InputError
from hydroilqr.core.result import IterationRecord, SolveResult, SolveStatus
from hydroilqr.derivatives.keypoints import KeypointDifferentiator
from hydroilqr.derivatives.methods import Differentiator, make_differentiator, method_name
from hydroilqr.derivatives.parallel import ParallelDifferentiator, parallelize
from hydroilqr.derivatives.reuse import KnownSteps
from hydroilqr.ilqr.backward import backward_pass
from hydroilqr.ilqr.diagnosis import diagnose
from hydroilqr.ilqr.line_search import _line_search
from hydroilqr.ilqr.options import SolverOptions, _nonnegative, _positive_int, problem_work
from hydroilqr.ilqr.state import SolverState, StepOutcome
from hydroilqr.ilqr.stop import StopRule, callback_status
from hydroilqr.ilqr.strategy import choose_strategy
from hydroilqr.parallel.pool import WorkerPool
from hydroilqr.problem import Problem


class ILQR:
    """The iLQR solver. It keeps its own working state; the problem is never modified.

    With ``options.workers > 1`` (or a ``pool``) the Jacobians are computed in contiguous chunks
    of knots by worker processes and line-search step sizes are tried speculatively in parallel,
    the first acceptable one in decreasing order winning exactly as in the serial search. The
    pool is started once and reused by every :meth:`solve`; call :meth:`close` (or use ``with``)
    to stop it. A problem smaller than ``options.pool_min_work`` runs serially. A pool this
    solver starts itself is started in the background by :meth:`start`: iterations run
    serially until its workers have built the system (results are the same either way).

    Args:
        options: Solver settings.
        differentiator: Overrides ``options.derivative_method`` with a custom strategy.
        pool: A :class:`~hydroilqr.parallel.WorkerPool` to use (and not close); by default one is
            started when ``options.workers > 1``.
    """

    def __init__(
        self,
        options: SolverOptions | None = None,
        differentiator: Differentiator | None = None,
        pool: WorkerPool | None = None,
    ) -> None:
        self.options = options or SolverOptions()
        self.custom_differentiator = differentiator is not None
        inner = differentiator or make_differentiator(self.options.derivative_method)
        self._owns_pool = pool is None and self.options.workers > 1
        self.pool = WorkerPool(self.options.workers) if self._owns_pool else pool
        # A pool of our own is used once warm; a caller's when asked (it may be warm already).
        self._background_pool = self._owns_pool
        self._parallel = None
        if self.pool is not None:
            inner = parallelize(inner, self.pool)  # inside any keypoints the caller gave
            self._parallel = inner.inner if isinstance(inner, KeypointDifferentiator) else inner
        if self.options.keypoints != "off":
            inner = KeypointDifferentiator(inner, self.options.keypoint_interval,
                                           adaptive=self.options.keypoints == "adaptive",
                                           tolerance=self.options.keypoint_tolerance)
        self.differentiator = inner
        self.stop_rule = StopRule(self.options)

    def with_options(self, options: SolverOptions) -> ILQR:
        """A solver with other options sharing this one's pool and differentiator (which it
        does not close). ``options`` must keep the derivative settings."""
        other = ILQR.__new__(ILQR)
        other.options = options
        other.custom_differentiator = self.custom_differentiator
        other._owns_pool = False
        other.pool = self.pool
        other._background_pool = self._background_pool
        other._parallel = self._parallel
        other.differentiator = self.differentiator
        other.stop_rule = StopRule(options)
        return other

    def pool_for(self, problem: Problem, whole_iterations: bool = False) -> WorkerPool | None:
        """The pool work on ``problem`` uses now: None without one, below
        ``options.pool_min_work`` (unless the work is ``whole_iterations``, as a portfolio's
        members side by side are: nothing per knot to ship) or, for a pool this solver
        started, until its workers have built the system (asking them to, the first time)."""
        pool = self.pool
        if pool is None or (not whole_iterations
                            and problem_work(problem) < self.options.pool_min_work):
            return None
        if self._background_pool:
            pool.prepare(problem.dynamics)
            return pool if pool.ready(problem.dynamics) else None
        return pool

    def close(self) -> None:
        """Stops the worker processes this solver started."""
        if self._owns_pool and self.pool is not None:
            self.pool.close()
            self.pool = None

    def __enter__(self) -> ILQR:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def start(
        self,
        problem: Problem,
        us0=None,
        *,
        mu0: float | None = None,
        max_iterations: int | None = None,
        workers: int | None = None,
        time_limit: float | None = None,
        known: KnownSteps | None = None,
    ) -> SolverState:
        """Rolls out the initial guess and returns the state :meth:`step` advances.

        Args:
            problem: The problem.
            us0: (N, nu) initial inputs, clipped to the bounds; zeros if None.
            mu0: Start regularization (finite, >= 0) instead of ``options.mu_init``.
            max_iterations: Iteration cap (>= 1) instead of ``options.max_iterations``.
            workers: Pool workers this solve may use at once (1 <= workers <= pool size);
                all of the pool by default. Results do not depend on it.
            time_limit: Seconds (>= 0, 0: none) instead of ``options.time_limit``.
            known: Steps simulated before (a receding horizon's previous plan), which the
                rollout of the guess takes instead of simulating them again; the same
                trajectory either way.

        Raises:
            InputError: Bad initial guess, mu0, max_iterations, workers or time_limit.
                HydroIlqrError: the initial guess cannot be simulated.
        """
        opts = self.options
        started = time.perf_counter()
        cap = opts.max_iterations if max_iterations is None else _positive_int(
            "max_iterations", max_iterations)
        limit = opts.time_limit if time_limit is None else _nonnegative("time_limit", time_limit)
        if mu0 is not None:
            mu0 = _nonnegative("mu0", mu0)
        if not isinstance(problem, Problem):
            raise InputError(f"start(problem, ...) needs a hydroilqr Problem, got "
                             f"{type(problem).__name__}")
        self.pool_for(problem)  # a pool of our own starts building the system now
        capacity = self.pool.size if self.pool is not None else 1
        if workers is not None:
            workers = self._checked_workers(workers)
        dyn = problem.dynamics
        N, nu = problem.horizon, problem.nu
        us = problem.check_inputs(np.zeros((N, nu)) if us0 is None else us0)
        try:
            xs = dyn.rollout(problem.x0, us) if known is None else known.rollout(
                dyn, problem.x0, us)
        except DynamicsError as exc:
            raise HydroIlqrError(f"the initial guess cannot be simulated: {exc}") from exc
        cost = problem.cost(xs, us)
        if not np.isfinite(cost):
            raise HydroIlqrError("the cost of the initial guess is not finite")
        adaptive = opts.regularization != "none"
        mu = (opts.mu_init if mu0 is None else mu0) if adaptive else 0.0
        return SolverState(
            problem=problem,
            xs=xs,
            us=us,
            cost=cost,
            initial_cost=cost,
            mu=mu,
            max_iterations=cap,
            workers=workers or capacity,
            gains=np.zeros((N, nu, dyn.ndx)),
            feedforward=np.zeros((N, nu)),
            started=started,
            time_limit=limit,
        )

    def _checked_workers(self, workers) -> int:
        """A worker count for one solve or step: 1 <= workers <= the pool's size."""
        capacity = self.pool.size if self.pool is not None else 1
        workers = _positive_int("workers", workers)
        if workers > capacity:
            raise InputError(f"workers must be at most the pool's {capacity}, got {workers}")
        return workers

    def step(self, state: SolverState, workers: int | None = None) -> IterationRecord:
        """One iteration: Jacobians if the trajectory changed, the backward pass (raising mu
        until it succeeds), the line search and the mu schedule.

        The line search is skipped when the model expects a negligible reduction
        (:meth:`StopRule.model_converged`). ``state.outcome`` says what happened; the record is
        appended to ``state.history`` and returned. Call :attr:`stop_rule` afterwards.

        Args:
            state: From :meth:`start`; updated in place.
            workers: Pool workers to use for this iteration instead of ``state.workers``.
        """
        if state.status is not None:
            raise HydroIlqrError(f"the solve has already stopped ({state.status.value})")
        opts = self.options
        problem = state.problem
        workers = state.workers if workers is None else self._checked_workers(workers)
        iteration = state.iteration + 1
        cost, mu = state.cost, state.mu
        t0 = t1 = time.perf_counter()
        if state.A is None:  # a rejected step leaves the trajectory, hence its Jacobians
            state.A, state.B = self._jacobians(problem, state.xs, state.us, workers)
            t1 = time.perf_counter()
        bp, mu, state.delta = self._direction(problem, state, mu, state.delta)
        state.mu = mu
        t2 = time.perf_counter()
        if bp is None:
            state.outcome = StepOutcome.NO_DIRECTION
            return state.record(
                IterationRecord(iteration, cost, 0.0, 0.0, 0.0, mu, False, 0, t1 - t0, t2 - t1, 0.0)
            )
        state.gains, state.feedforward = -bp.K, -bp.k
        state.policy_current = True
        full_expected = -(bp.dV1 + bp.dV2)
        if self.stop_rule.model_converged(state, full_expected):
            state.outcome = StepOutcome.MODEL_CONVERGED
            return state.record(
                IterationRecord(
                    iteration, cost, full_expected, 0.0, 0.0, mu, False, 0, t1 - t0, t2 - t1, 0.0
                )
            )
        accepted, eps, expected, trials = _line_search(
            opts, problem, state.xs, state.us, cost, bp, self.pool_for(problem),
            speculate=state.last_step < 1.0, workers=workers,
        )
        t3 = time.perf_counter()
        if accepted is None:
            state.last_step = 0.0
            state.outcome = StepOutcome.REJECTED
            record = state.record(
                IterationRecord(
                    iteration, cost, expected, 0.0, 0.0, mu, False, trials,
                    t1 - t0, t2 - t1, t3 - t2,
                )
            )
        else:
            state.xs, state.us, new_cost = accepted
            state.last_step = eps
            reduction = cost - new_cost
            record = state.record(
                IterationRecord(
                    iteration, new_cost, expected, reduction, eps, mu, True, trials,
                    t1 - t0, t2 - t1, t3 - t2,
                )
            )
            state.outcome = StepOutcome.ACCEPTED
            state.cost = new_cost
            state.A = state.B = None
            state.policy_current = False
            state.recent.append(reduction / max(abs(cost), 1e-300))
        self._schedule_mu(state, mu)
        return record

    def _schedule_mu(self, state: SolverState, mu: float) -> None:
        """Tassa's schedule after a line search run at ``mu`` (adaptive regularization only):
        mu grows after a rejected or a short step, and shrinks after a longer one."""
        opts = self.options
        if opts.regularization == "none":
            return
        # A step cut far back means the model overreached: damp more, as a trust region would
        # shrink, instead of relaxing because the (tiny) step happened to pass.
        if state.outcome is StepOutcome.REJECTED or state.last_step < opts.damping_step:
            state.mu, state.delta = _increase(mu, state.delta, opts)
            state.mu_raised = True
        else:
            state.mu, state.delta = _decrease(mu, state.delta, opts)

    def iterate(
        self,
        state: SolverState,
        callback: Callable[[IterationRecord], object] | None = None,
        workers: int | None = None,
    ) -> SolveStatus | None:
        """:meth:`step`, the callback, then the stop rule and the time limit; sets and returns
        ``state.status``.

        A callback that returns ``True`` stops the solve with
        :attr:`SolveStatus.STOPPED_BY_CALLBACK`, one that returns a :class:`SolveStatus` with
        that status (the CLI's signal handler returns ``INTERRUPTED``), unless the stop rule
        stops it anyway. Then ``state.time_limit`` gives :attr:`SolveStatus.TIME_LIMIT`.
        """
        record = self.step(state, workers)
        wants_stop = callback(record) if callback is not None else None
        status = self.stop_rule(state) or callback_status(wants_stop)
        if status is None and state.out_of_time():
            status = SolveStatus.TIME_LIMIT
        state.status = status
        return status

    def finish(self, state: SolverState, final_policy: bool | None = None) -> SolveResult:
        """The result of a solve at ``state`` (stopped or not).

        Args:
            state: From :meth:`start` and :meth:`step`.
            final_policy: Whether to make the gains those of the returned trajectory (one more
                linearization and backward pass when the last iteration moved it; not counted
                as an iteration); ``options.final_policy`` if None.
        """
        final_policy = self.options.final_policy if final_policy is None else final_policy
        # After a failed backward pass a retry at the same trajectory and mu fails again.
        if (
            final_policy
            and not state.policy_current
            and state.outcome is not StepOutcome.NO_DIRECTION
        ):
            started = time.perf_counter()
            self._final_policy(state)
            state.policy_time += time.perf_counter() - started
        problem = state.problem
        dyn = problem.dynamics
        result = SolveResult(
            xs=state.xs,
            us=state.us,
            gains=state.gains,
            feedforward=state.feedforward,
            cost=float(state.cost),
            # A loop of step() and stop_rule() by hand leaves state.status unset.
            status=state.status or self.stop_rule(state) or SolveStatus.MAX_ITERATIONS,
            history=tuple(state.history),
            solve_time=time.perf_counter() - state.started,
            state_space=dyn.state_space,
            u_lower=problem.u_lower.copy(),
            u_upper=problem.u_upper.copy(),
            time_step=dyn.time_step,
            initial_cost=float(state.initial_cost),
            derivative_method=method_name(self.differentiator),
            final_regularization=float(state.mu),
            policy_time=state.policy_time,
        )
        return diagnose(problem, result)  # a plateau before contact gets its own status

    def solve(
        self,
        problem: Problem,
        us0=None,
        callback: Callable[[IterationRecord], object] | None = None,
        *,
        mu0: float | None = None,
        max_iterations: int | None = None,
        final_policy: bool | None = None,
        time_limit: float | None = None,
    ) -> SolveResult:
        """Optimizes the inputs of ``problem`` from the initial guess ``us0`` (N, nu; 0 if None).

        :meth:`start`, then :meth:`iterate` until the stop rule (or the callback) stops, then
        :meth:`finish`; with ``options.strategy`` ``portfolio`` (the default) and no ``mu0``, a
        :class:`~hydroilqr.ilqr.portfolio.Portfolio` of configurations does so side by side
        (:func:`~hydroilqr.ilqr.strategy.choose_strategy`).

        Args:
            problem: The problem.
            us0: Initial input trajectory, clipped to the bounds.
            callback: Called with each :class:`IterationRecord` as it completes; returning
                ``True`` stops the solve (status ``stopped_by_callback``), returning a
                :class:`SolveStatus` stops it with that status.
            mu0: Start regularization instead of ``options.mu_init`` (a warm-started resolve
                passes the previous solve's ``final_regularization``).
            max_iterations: Iteration cap instead of ``options.max_iterations``.
            final_policy: Overrides ``options.final_policy`` (False for a solve whose policy
                nobody executes, e.g. a warm-start stage).
            time_limit: Seconds instead of ``options.time_limit`` (0: none).

        Raises:
            InputError: Bad initial guess, mu0, max_iterations or time_limit. HydroIlqrError:
                the initial guess cannot be simulated.
        """
        return choose_strategy(self, mu0).solve(
            problem, us0, callback, max_iterations=max_iterations, final_policy=final_policy,
            time_limit=time_limit,
        )

    def _jacobians(self, problem: Problem, xs, us, workers: int):
        if self.pool_for(problem) is None:
            return without_pool(self.differentiator).jacobians(problem.dynamics, xs, us)
        if self._parallel is not None:
            self._parallel.workers = workers
        return self.differentiator.jacobians(problem.dynamics, xs, us)

    def _direction(self, problem: Problem, state: SolverState, mu: float, delta: float):
        """Backward pass at state's trajectory, raising mu (adaptive only) until it succeeds.

        Returns (BackwardPassResult or None, mu, delta).
        """
        opts = self.options
        adaptive = opts.regularization != "none"
        state_reg = opts.regularization == "state"
        us = state.us
        running = problem.running_cost.expand(state.xs[:-1], us)
        terminal = problem.terminal_cost.expand(state.xs[-1])
        bounded = problem.has_bounds
        lo = problem.u_lower - us if bounded else None
        hi = problem.u_upper - us if bounded else None
        bp = backward_pass(state.A, state.B, running, terminal, mu, lo, hi, state_reg)
        while bp is None and adaptive and mu <= opts.mu_max:
            mu, delta = _increase(mu, delta, opts)
            state.mu_raised = True
            bp = backward_pass(state.A, state.B, running, terminal, mu, lo, hi, state_reg)
        return bp, mu, delta

    def _final_policy(self, state: SolverState) -> None:
        """Gains of the current trajectory at the current mu (the state's mu is kept).

        If no backward pass succeeds there (mu past its maximum, or any failure without
        regularization), the previous gains are kept.
        """
        state.A, state.B = self._jacobians(state.problem, state.xs, state.us, state.workers)
        bp, _, _ = self._direction(state.problem, state, state.mu, state.delta)
        if bp is not None:
            state.gains, state.feedforward = -bp.K, -bp.k
            state.policy_current = True


def _increase(mu: float, delta: float, opts: SolverOptions) -> tuple[float, float]:
    delta = max(opts.mu_factor, delta * opts.mu_factor)
    return max(opts.mu_min, mu * delta), delta


def _decrease(mu: float, delta: float, opts: SolverOptions) -> tuple[float, float]:
    delta = min(1.0 / opts.mu_factor, delta / opts.mu_factor)
    mu = mu * delta
    return (mu if mu >= opts.mu_min else 0.0), delta


def without_pool(differentiator: Differentiator) -> Differentiator:
    """``differentiator`` without its worker-pool layer (the same Jacobians, serially)."""
    if isinstance(differentiator, ParallelDifferentiator):
        return differentiator.inner
    if isinstance(differentiator, KeypointDifferentiator) and isinstance(
            differentiator.inner, ParallelDifferentiator):
        return differentiator.with_inner(differentiator.inner.inner)
    return differentiator


def solve(
    problem: Problem, us0=None, options: SolverOptions | None = None, callback=None
) -> SolveResult:
    """Convenience wrapper: ``ILQR(options).solve(problem, us0, callback)``."""
    return ILQR(options).solve(problem, us0, callback)
