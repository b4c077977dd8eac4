"""Iterative LQR with control limits, adaptive regularization and a line search.

Each iteration linearizes the dynamics (A_k, B_k) and expands the cost to second order around the
current trajectory (x_bar, u_bar), then runs the backward pass (iLQR drops the second derivatives
of f)::

    Q_x  = l_x + A' V_x'            Q_u  = l_u + B' V_x'
    Q_xx = l_xx + A' V_xx' A        Q_uu = l_uu + B' V_xx' B        Q_ux = l_ux + B' V_xx' A
    du*  = argmin 0.5 du'(Q_uu + mu I)du + Q_u'du   s.t. u_lower <= u_bar + du <= u_upper
    kappa = -du*,  K = (Q_uu + mu I)_ff^{-1} Q_ux,f on the free inputs (0 on clamped ones)

and a forward pass that rolls out u = u_bar - eps kappa - K diff(x, x_bar) for step sizes eps,
accepting the first whose actual cost reduction is at least ``armijo`` times the reduction the
quadratic model expects, eps (1 - eps/2) sum kappa' Q_uu kappa for the unconstrained case. A Drake
failure during a trial rollout rejects that trial. The regularization mu follows Tassa, Erez and
Todorov (IROS 2012): it grows after a failed line search and shrinks after a success.

``SolverOptions.vanilla()`` is the algorithm of Kurtz & Lin's paper: no regularization, plain
backtracking (any decrease is accepted, eps halves down to 1e-8), autodiff derivatives, stop when
the cost improves by less than 1e-2.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, replace
from typing import Literal, get_args

import numpy as np
from scipy.linalg import cho_solve

from .boxqp import solve_box_qp
from .costs import RunningExpansion, TerminalExpansion
from .derivatives import (
    DERIVATIVE_METHODS,
    DerivativeMethod,
    Differentiator,
    KeypointDifferentiator,
    make_differentiator,
    method_name,
)
from .diagnostics import diagnose
from .errors import DynamicsError, HydroIlqrError, InputError, check_choice
from .parallel import ParallelDifferentiator, WorkerPool
from .problem import Problem
from .result import IterationRecord, SolveResult, SolveStatus

Regularization = Literal["control", "state", "none"]
Keypoints = Literal["off", "interval", "adaptive"]
KEYPOINT_MODES: tuple[str, ...] = get_args(Keypoints)
REGULARIZATIONS: tuple[str, ...] = get_args(Regularization)


@dataclass(frozen=True)
class SolverOptions:
    """Settings of :class:`ILQR`.

    Attributes:
        max_iterations: Iterations at most (>= 1); a rejected step counts as an iteration.
        derivative_method: ``auto`` (the faster of autodiff and forward differences, measured
            on the first trajectory), ``autodiff``, ``forward`` or ``central``.
        armijo: Fraction of the model's expected reduction a step must achieve, in [0, 1);
            0 accepts any decrease (the paper's plain backtracking).
        step_decrease: Factor eps is multiplied by after a rejected trial, in (0, 1).
        min_step: Smallest eps tried before the line search gives up, in (0, 1].
        regularization: ``control`` (Q_uu + mu I), ``state`` (V_xx' + mu I, i.e.
            Q_uu + mu B'B and Q_ux + mu B'A; Tassa 2012) or ``none``; mu follows Tassa's schedule.
        mu_init: First mu (>= 0), relative to diag(Q_uu) for ``control`` regularization.
        mu_min: Smallest nonzero mu. mu_max: Give up above this.
        mu_factor: Base factor of the mu schedule (> 1).
        damping_step: An accepted step shorter than this raises mu instead of lowering it.
        rel_cost_tolerance: Converged when a full step (eps = 1) lowers the cost by less than
            this fraction of it, or ``stall_iterations`` accepted steps in a row do together.
        stall_iterations: See ``rel_cost_tolerance`` (>= 1).
        abs_cost_tolerance: Converged when an accepted step lowers the cost by less than this.
        expected_reduction_tolerance: Converged when the full step is expected to lower the cost
            by less than this fraction of it (checked while mu < 1, i.e. when the model is not
            dominated by damping).
        workers: Worker processes for derivatives and line-search trials (>= 1; 1 = serial).
            Results are identical for every value; see ``parallel.py``.
        keypoints: ``off`` (every knot), ``interval`` (every ``keypoint_interval`` knots,
            linearly interpolated) or ``adaptive`` (those, bisected where the Jacobians change
            by more than ``keypoint_tolerance``); see ``KeypointDifferentiator``.
        keypoint_interval: Keypoint spacing in knots (>= 1).
        keypoint_tolerance: Relative Jacobian change that triggers a bisection (> 0).
    """

    max_iterations: int = 100
    derivative_method: DerivativeMethod = "auto"
    armijo: float = 1e-4
    step_decrease: float = 0.5
    min_step: float = 1.0 / 1024.0
    regularization: Regularization = "control"
    # Start strongly damped (mu relative to diag(Q_uu)): on contact problems this made the
    # outcome independent of the derivative method and better than undamped Newton steps.
    mu_init: float = 20.0
    mu_min: float = 1e-6
    mu_max: float = 1e10
    mu_factor: float = 2.0
    damping_step: float = 0.25
    rel_cost_tolerance: float = 1e-4
    stall_iterations: int = 3
    abs_cost_tolerance: float = 0.0
    expected_reduction_tolerance: float = 1e-7
    workers: int = 1
    keypoints: Keypoints = "off"
    keypoint_interval: int = 5
    keypoint_tolerance: float = 0.1

    def __post_init__(self) -> None:
        if not (isinstance(self.max_iterations, int) and self.max_iterations >= 1):
            raise InputError(
                f"max_iterations must be a positive integer, got {self.max_iterations!r}"
            )
        check_choice("derivative method", self.derivative_method, DERIVATIVE_METHODS)
        check_choice("regularization", self.regularization, REGULARIZATIONS)
        check_choice("keypoint mode", self.keypoints, KEYPOINT_MODES)
        if not (isinstance(self.keypoint_interval, int) and self.keypoint_interval >= 1):
            raise InputError(f"keypoint_interval must be >= 1, got {self.keypoint_interval!r}")
        if not (np.isfinite(self.keypoint_tolerance) and self.keypoint_tolerance > 0):
            raise InputError(f"keypoint_tolerance must be > 0, got {self.keypoint_tolerance!r}")
        _in_range("armijo", self.armijo, 0.0, 1.0, closed_low=True)
        _in_range("step_decrease", self.step_decrease, 0.0, 1.0)
        _in_range("min_step", self.min_step, 0.0, 1.0, closed_high=True)
        for name in (
            "mu_init",
            "mu_min",
            "mu_max",
            "rel_cost_tolerance",
            "abs_cost_tolerance",
            "expected_reduction_tolerance",
        ):
            value = getattr(self, name)
            if not (np.isfinite(value) and value >= 0.0):
                raise InputError(f"{name} must be a finite number >= 0, got {value!r}")
        if not (isinstance(self.stall_iterations, int) and self.stall_iterations >= 1):
            raise InputError(f"stall_iterations must be >= 1, got {self.stall_iterations!r}")
        _in_range("damping_step", self.damping_step, 0.0, 1.0, closed_low=True, closed_high=True)
        if not (isinstance(self.workers, int) and self.workers >= 1):
            raise InputError(f"workers must be a positive integer, got {self.workers!r}")
        if not self.mu_factor > 1.0:
            raise InputError(f"mu_factor must be > 1, got {self.mu_factor!r}")

    @classmethod
    def vanilla(cls, **changes) -> SolverOptions:
        """The paper's algorithm, as a baseline: see the module docstring."""
        base = cls(
            max_iterations=1000,
            derivative_method="autodiff",
            armijo=0.0,
            step_decrease=0.5,
            min_step=1e-8,
            regularization="none",
            mu_init=0.0,
            rel_cost_tolerance=0.0,
            abs_cost_tolerance=1e-2,
            expected_reduction_tolerance=0.0,
        )
        return replace(base, **changes)

    def to_dict(self) -> dict:
        """JSON-serializable copy."""
        return asdict(self)


def _in_range(name, value, low, high, closed_low=False, closed_high=False) -> None:
    ok_low = value >= low if closed_low else value > low
    ok_high = value <= high if closed_high else value < high
    if not (np.isfinite(value) and ok_low and ok_high):
        raise InputError(
            f"{name} must be in {'[' if closed_low else '('}{low}, {high}"
            f"{']' if closed_high else ')'}, got {value!r}"
        )


@dataclass(frozen=True)
class BackwardPassResult:
    """Feedforward du* (N, nu), gains K_std (N, nu, ndx) with du = k + K dx, and the model
    coefficients of the expected change dV(eps) = eps * dV1 + eps^2 * dV2."""

    k: np.ndarray
    K: np.ndarray
    dV1: float
    dV2: float


def backward_pass(
    A: np.ndarray,
    B: np.ndarray,
    running: RunningExpansion,
    terminal: TerminalExpansion,
    mu: float,
    du_lower: np.ndarray | None = None,
    du_upper: np.ndarray | None = None,
    state_regularization: bool = False,
) -> BackwardPassResult | None:
    """The iLQR backward pass (module docstring); None if Q_uu + mu I is not positive definite.

    Args:
        A: (N, ndx, ndx), B: (N, ndx, nu) dynamics Jacobians.
        running, terminal: Cost expansions along the trajectory.
        mu: Regularization added to Q_uu (or to V_xx' with ``state_regularization``).
        du_lower, du_upper: (N, nu) bounds on du = u - u_bar, or None for no bounds.
    """
    N, ndx, nu = B.shape
    k_ff = np.zeros((N, nu))
    K_fb = np.zeros((N, nu, ndx))
    Vx = terminal.lx.copy()
    Vxx = terminal.lxx.copy()
    dV1 = dV2 = 0.0
    bounded = du_lower is not None
    for t in range(N - 1, -1, -1):
        At, Bt = A[t], B[t]
        VxxA = Vxx @ At
        VxxB = Vxx @ Bt
        Qx = running.lx[t] + At.T @ Vx
        Qu = running.lu[t] + Bt.T @ Vx
        Qxx = running.lxx[t] + At.T @ VxxA
        Quu = running.luu[t] + Bt.T @ VxxB
        Qux = running.lux[t] + Bt.T @ VxxA
        if state_regularization:
            Quu_reg = Quu + mu * (Bt.T @ Bt)
            Qux_reg = Qux + mu * (Bt.T @ At)
        else:
            # Marquardt scaling: mu is relative to each input's own curvature, so the schedule
            # is unchanged when the cost is rescaled.
            if mu > 0.0:
                diag = np.diag(Quu)
                scale = np.maximum(diag, 1e-12 * max(float(np.max(np.abs(diag))), 1e-300))
                Quu_reg, Qux_reg = Quu + mu * np.diag(scale), Qux
            else:
                Quu_reg, Qux_reg = Quu, Qux
        if bounded and (np.any(np.isfinite(du_lower[t])) or np.any(np.isfinite(du_upper[t]))):
            warm = k_ff[t + 1] if t + 1 < N else None
            qp = solve_box_qp(Quu_reg, Qu, du_lower[t], du_upper[t], du0=warm)
            if not qp.ok:
                return None
            k = qp.du
            K = np.zeros((nu, ndx))
            if qp.factor is not None:
                K[qp.free] = -cho_solve(qp.factor, Qux_reg[qp.free], check_finite=False)
        else:
            # numpy's Cholesky is the positive-definiteness test; for these small matrices a
            # plain solve afterwards is cheaper than scipy's factor/solve wrappers.
            try:
                np.linalg.cholesky(Quu_reg)
            except np.linalg.LinAlgError:
                return None
            sol = -np.linalg.solve(Quu_reg, np.column_stack([Qu, Qux_reg]))
            if not np.all(np.isfinite(sol)):
                return None
            k, K = sol[:, 0], sol[:, 1:]
        k_ff[t], K_fb[t] = k, K
        Quu_k = Quu @ k
        dV1 += float(k @ Qu)
        dV2 += 0.5 * float(k @ Quu_k)
        Vx = Qx + K.T @ Quu_k + K.T @ Qu + Qux.T @ k
        Vxx = Qxx + K.T @ Quu @ K + K.T @ Qux + Qux.T @ K
        Vxx = 0.5 * (Vxx + Vxx.T)
    return BackwardPassResult(k_ff, K_fb, dV1, dV2)


def rollout_policy(
    problem: Problem,
    xs_bar: np.ndarray,
    us_bar: np.ndarray,
    k: np.ndarray,
    K: np.ndarray,
    eps: float,
) -> tuple[np.ndarray, np.ndarray]:
    """Simulates u = clip(u_bar + eps k + K diff(x, x_bar)); raises DynamicsError on failure."""
    dyn = problem.dynamics
    space = dyn.state_space
    lower, upper = problem.u_lower, problem.u_upper
    xs = np.empty_like(xs_bar)
    us = np.empty_like(us_bar)
    xs[0] = problem.x0
    bounded = problem.has_bounds
    euclidean = space.is_euclidean
    for t in range(us_bar.shape[0]):
        dx = xs[t] - xs_bar[t] if euclidean else space.diff(xs[t], xs_bar[t])
        u = us_bar[t] + eps * k[t] + K[t] @ dx
        us[t] = np.clip(u, lower, upper) if bounded else u
        xs[t + 1] = dyn.step(xs[t], us[t])
    # Drake rejects non-finite inputs itself; this catches a state that overflowed quietly.
    if not np.all(np.isfinite(xs)):
        raise DynamicsError("the rollout left the finite numbers")
    return xs, us


class ILQR:
    """The iLQR solver. It keeps its own working state; the problem is never modified.

    With ``options.workers > 1`` (or a ``pool``) the Jacobians are computed in contiguous chunks
    of knots by worker processes and line-search step sizes are tried speculatively in parallel,
    the first acceptable one in decreasing order winning exactly as in the serial search. The
    pool is started once and reused by every :meth:`solve`; call :meth:`close` (or use ``with``)
    to stop it.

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
        inner = differentiator or make_differentiator(self.options.derivative_method)
        self._owns_pool = pool is None and self.options.workers > 1
        self.pool = WorkerPool(self.options.workers) if self._owns_pool else pool
        if self.pool is not None:
            inner = ParallelDifferentiator(inner, self.pool)
        if self.options.keypoints != "off":
            inner = KeypointDifferentiator(inner, self.options.keypoint_interval,
                                           adaptive=self.options.keypoints == "adaptive",
                                           tolerance=self.options.keypoint_tolerance)
        self.differentiator = inner

    def close(self) -> None:
        """Stops the worker processes this solver started."""
        if self._owns_pool and self.pool is not None:
            self.pool.close()
            self.pool = None

    def __enter__(self) -> ILQR:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def solve(
        self,
        problem: Problem,
        us0=None,
        callback: Callable[[IterationRecord], None] | None = None,
        *,
        mu0: float | None = None,
        max_iterations: int | None = None,
    ) -> SolveResult:
        """Optimizes the inputs of ``problem`` from the initial guess ``us0`` (N, nu; 0 if None).

        Args:
            problem: The problem.
            us0: Initial input trajectory, clipped to the bounds.
            callback: Called with each :class:`IterationRecord` as it completes.
            mu0: Start regularization instead of ``options.mu_init`` (a warm-started resolve
                passes the previous solve's ``final_regularization``).
            max_iterations: Iteration cap instead of ``options.max_iterations``.

        Raises:
            InputError: Bad initial guess. HydroIlqrError: the initial guess cannot be simulated.
        """
        opts = self.options
        start = time.perf_counter()
        dyn = problem.dynamics
        N, nu = problem.horizon, problem.nu
        us = problem.check_inputs(np.zeros((N, nu)) if us0 is None else us0)
        try:
            xs = dyn.rollout(problem.x0, us)
        except DynamicsError as exc:
            raise HydroIlqrError(f"the initial guess cannot be simulated: {exc}") from exc
        cost = problem.cost(xs, us)
        if not np.isfinite(cost):
            raise HydroIlqrError("the cost of the initial guess is not finite")
        initial_cost = cost
        adaptive = opts.regularization != "none"
        state_reg = opts.regularization == "state"
        mu = (opts.mu_init if mu0 is None else float(mu0)) if adaptive else 0.0
        delta = 1.0
        bounded = problem.has_bounds
        history: list[IterationRecord] = []
        recent: list[float] = []  # relative cost reductions of the accepted iterations
        status = SolveStatus.MAX_ITERATIONS
        gains = np.zeros((N, nu, dyn.ndx))
        feedforward = np.zeros((N, nu))
        A = B = None
        last_step = 1.0  # eps of the latest accepted step (or 0 after a failed line search)
        cap = opts.max_iterations if max_iterations is None else int(max_iterations)
        for iteration in range(1, cap + 1):
            t0 = t1 = time.perf_counter()
            if A is None:  # a rejected step leaves the trajectory, hence its Jacobians, unchanged
                A, B = self.differentiator.jacobians(dyn, xs, us)
                t1 = time.perf_counter()
            running = problem.running_cost.expand(xs[:-1], us)
            terminal = problem.terminal_cost.expand(xs[-1])
            lo = problem.u_lower - us if bounded else None
            hi = problem.u_upper - us if bounded else None
            bp = backward_pass(A, B, running, terminal, mu, lo, hi, state_reg)
            while bp is None and adaptive and mu <= opts.mu_max:
                mu, delta = _increase(mu, delta, opts)
                bp = backward_pass(A, B, running, terminal, mu, lo, hi, state_reg)
            t2 = time.perf_counter()
            if bp is None:
                status = (
                    SolveStatus.REGULARIZATION_LIMIT
                    if adaptive
                    else SolveStatus.BACKWARD_PASS_FAILED
                )
                history.append(
                    IterationRecord(
                        iteration, cost, 0.0, 0.0, 0.0, mu, False, 0, t1 - t0, t2 - t1, 0.0
                    )
                )
                break
            gains, feedforward = -bp.K, -bp.k
            full_expected = -(bp.dV1 + bp.dV2)
            if (
                opts.expected_reduction_tolerance > 0.0
                and full_expected <= opts.expected_reduction_tolerance * max(abs(cost), 1e-12)
                # A heavily damped model predicts little because it is damped, not converged.
                and mu < 1.0
            ):
                history.append(
                    IterationRecord(
                        iteration,
                        cost,
                        full_expected,
                        0.0,
                        0.0,
                        mu,
                        False,
                        0,
                        t1 - t0,
                        t2 - t1,
                        0.0,
                    )
                )
                status = SolveStatus.CONVERGED_EXPECTED
                _notify(callback, history[-1])
                break
            accepted, eps, expected, trials = _line_search(
                opts, problem, xs, us, cost, bp, self.pool, speculate=last_step < 1.0
            )
            t3 = time.perf_counter()
            if accepted is None:
                last_step = 0.0
                history.append(
                    IterationRecord(
                        iteration,
                        cost,
                        expected,
                        0.0,
                        0.0,
                        mu,
                        False,
                        trials,
                        t1 - t0,
                        t2 - t1,
                        t3 - t2,
                    )
                )
                _notify(callback, history[-1])
                if not adaptive:
                    status = SolveStatus.LINE_SEARCH_FAILED
                    break
                mu, delta = _increase(mu, delta, opts)
                if mu > opts.mu_max:
                    status = SolveStatus.REGULARIZATION_LIMIT
                    break
                continue
            xs, us, new_cost = accepted
            last_step = eps
            reduction = cost - new_cost
            history.append(
                IterationRecord(
                    iteration,
                    new_cost,
                    expected,
                    reduction,
                    eps,
                    mu,
                    True,
                    trials,
                    t1 - t0,
                    t2 - t1,
                    t3 - t2,
                )
            )
            _notify(callback, history[-1])
            previous, cost = cost, new_cost
            A = B = None
            recent.append(reduction / max(abs(previous), 1e-300))
            if adaptive:
                # A step cut far back means the model overreached: damp more, as a trust region
                # would shrink, instead of relaxing because the (tiny) step happened to pass.
                if eps < opts.damping_step:
                    mu, delta = _increase(mu, delta, opts)
                else:
                    mu, delta = _decrease(mu, delta, opts)
            # Relative progress counts as convergence after a full step (the model's own answer)
            # or when several accepted steps in a row all make negligible progress.
            stalled = len(recent) >= opts.stall_iterations and sum(
                recent[-opts.stall_iterations :]
            ) < opts.rel_cost_tolerance
            if reduction < opts.abs_cost_tolerance or (
                (eps == 1.0 and recent[-1] < opts.rel_cost_tolerance) or stalled
            ):
                status = SolveStatus.CONVERGED
                break
        result = SolveResult(
            xs=xs,
            us=us,
            gains=gains,
            feedforward=feedforward,
            cost=float(cost),
            status=status,
            history=tuple(history),
            solve_time=time.perf_counter() - start,
            state_space=dyn.state_space,
            u_lower=problem.u_lower.copy(),
            u_upper=problem.u_upper.copy(),
            time_step=dyn.time_step,
            initial_cost=float(initial_cost),
            derivative_method=method_name(self.differentiator),
            final_regularization=float(mu),
        )
        return diagnose(problem, result)  # a plateau before contact gets its own status


def _line_search(
    opts: SolverOptions,
    problem: Problem,
    xs,
    us,
    cost: float,
    bp: BackwardPassResult,
    pool: WorkerPool | None = None,
    speculate: bool = False,
):
    """Backtracking over eps = 1, d, d^2, ... (d = ``step_decrease``) down to ``min_step``.

    The first acceptable eps wins: its cost is finite, lower than ``cost`` and lower by at least
    ``armijo`` times the model's expected reduction. With a pool, step sizes after the first are
    rolled out ``pool.size`` at a time and the same rule picks among them, so the outcome equals
    the serial one. ``speculate`` batches the full step with the next ones too (worth it when the
    previous step was cut back, as it then often is again); the outcome is the same either way.

    Returns:
        ((xs, us, cost) or None, eps, expected reduction at eps, number of trials).
    """
    steps = []
    eps = 1.0
    while eps >= opts.min_step:
        steps.append(eps)
        eps *= opts.step_decrease
    # Unless speculating, the full step is tried alone, here: it is usually accepted. Otherwise
    # ``pool.size`` steps are rolled out at once (the largest here, the rest by workers).
    batch = 1 if pool is None else pool.size
    first = batch if speculate else 1
    groups = [steps[:first]] + [steps[i : i + batch] for i in range(first, len(steps), batch)]
    trial = _Trial(problem, xs, us, bp)
    trials, expected, last_eps = 0, -(bp.dV1 + bp.dV2), 1.0
    for group in groups:
        futures = [pool.executor.submit(trial, eps) for eps in group[1:]] if pool else []
        outcomes = _lazy_outcomes(trial(group[0]), futures)
        for eps, (new_xs, new_us, new_cost) in zip(group, outcomes, strict=True):
            trials += 1
            exp_eps = -(eps * bp.dV1 + eps**2 * bp.dV2)
            reduction = cost - new_cost
            last_eps, expected = eps, exp_eps
            if (
                np.isfinite(new_cost)
                and reduction > 0.0
                and (reduction >= opts.armijo * max(exp_eps, 0.0))
            ):
                return (new_xs, new_us, new_cost), eps, exp_eps, trials
    return None, last_eps, expected, trials


def _lazy_outcomes(first, futures):
    yield first
    for f in futures:
        yield f.result()


@dataclass(frozen=True)
class _Trial:
    """One line-search rollout as a picklable callable of eps; cost is inf if Drake fails."""

    problem: Problem
    xs: np.ndarray
    us: np.ndarray
    bp: BackwardPassResult

    def __call__(self, eps: float):
        try:
            new_xs, new_us = rollout_policy(
                self.problem, self.xs, self.us, self.bp.k, self.bp.K, eps
            )
            return new_xs, new_us, self.problem.cost(new_xs, new_us)
        except DynamicsError:
            return None, None, np.inf


def _increase(mu: float, delta: float, opts: SolverOptions) -> tuple[float, float]:
    delta = max(opts.mu_factor, delta * opts.mu_factor)
    return max(opts.mu_min, mu * delta), delta


def _decrease(mu: float, delta: float, opts: SolverOptions) -> tuple[float, float]:
    delta = min(1.0 / opts.mu_factor, delta / opts.mu_factor)
    mu = mu * delta
    return (mu if mu >= opts.mu_min else 0.0), delta


def _notify(callback, record: IterationRecord) -> None:
    if callback is not None:
        callback(record)


def solve(
    problem: Problem, us0=None, options: SolverOptions | None = None, callback=None
) -> SolveResult:
    """Convenience wrapper: ``ILQR(options).solve(problem, us0, callback)``."""
    return ILQR(options).solve(problem, us0, callback)
