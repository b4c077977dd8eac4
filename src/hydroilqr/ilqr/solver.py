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

A solve is a :class:`SolverState` advanced by :meth:`ILQR.step` (derivatives, backward pass,
line search, mu schedule: Crocoddyl's computeDirection and tryStep) and judged after each step by
a separate :class:`StopRule`; :meth:`ILQR.finish` makes the result, with the feedback policy of
the returned trajectory. :meth:`ILQR.solve` chains them.

``SolverOptions.vanilla()`` is the algorithm of Kurtz & Lin's paper: no regularization, plain
backtracking (any decrease is accepted, eps halves down to 1e-8), autodiff derivatives, stop when
the cost improves by less than 1e-2.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, field, replace
from enum import StrEnum
from typing import Literal, get_args

import numpy as np
from scipy.linalg import cho_solve

from hydroilqr.core.errors import DynamicsError, HydroIlqrError, InputError, brief, check_choice
from hydroilqr.core.result import IterationRecord, SolveResult, SolveStatus
from hydroilqr.costs.base import RunningExpansion, TerminalExpansion
from hydroilqr.derivatives.keypoints import KeypointDifferentiator
from hydroilqr.derivatives.methods import (
    DERIVATIVE_METHODS,
    DerivativeMethod,
    Differentiator,
    make_differentiator,
    method_name,
)
from hydroilqr.derivatives.parallel import parallelize
from hydroilqr.ilqr.boxqp import solve_box_qp
from hydroilqr.ilqr.diagnosis import diagnose
from hydroilqr.parallel.pool import WorkerPool
from hydroilqr.problem import Problem

Regularization = Literal["control", "state", "none"]
Keypoints = Literal["off", "interval", "adaptive"]
Strategy = Literal["single", "portfolio"]
STRATEGIES: tuple[str, ...] = get_args(Strategy)
KEYPOINT_MODES: tuple[str, ...] = get_args(Keypoints)
REGULARIZATIONS: tuple[str, ...] = get_args(Regularization)


@dataclass(frozen=True)
class SolverOptions:
    """Settings of :class:`ILQR`.

    Attributes:
        max_iterations: Iterations at most (>= 1); a rejected step counts as an iteration.
        derivative_method: ``auto`` (forward differences for small systems, autodiff from 10
            partials ndx + nu on: see ``derivatives``), ``autodiff``, ``forward`` or
            ``central``.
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
            linearly interpolated) or ``adaptive`` (those, bisected where the interpolation
            misses a segment's midpoint by more than ``keypoint_tolerance``); see
            ``KeypointDifferentiator``.
        keypoint_interval: Keypoint spacing in knots (>= 1).
        keypoint_tolerance: Relative error of the interpolation at a segment's midpoint that
            triggers a bisection (> 0).
        final_policy: After the last iteration, linearize and run the backward pass once more
            where the last step moved the trajectory, so the returned ``gains``/``feedforward``
            belong to the returned trajectory (not an iteration; its seconds are
            ``SolveResult.policy_time``). Off only where nobody executes the policy (e.g. a
            warm-start stage).
        strategy: ``portfolio`` (default): these options and the paper's undamped algorithm
            side by side on the same pool, the lower final cost wins (see ``portfolio.py``);
            ``single``: these options alone. A warm-started solve (``mu0`` given) runs
            ``single``.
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
    final_policy: bool = True
    # On untuned problems neither the damped nor the undamped first steps win (issue 10):
    # both run, side by side; see portfolio.py.
    strategy: Strategy = "portfolio"

    def __post_init__(self) -> None:
        # Types first, so that every later comparison is between numbers (bool is an int in
        # Python, and a string compared with a float raises TypeError).
        for name in _BOOL_FIELDS:
            value = getattr(self, name)
            if not isinstance(value, bool | np.bool_):
                raise InputError(f"{name} must be true or false, got {brief(value)}")
            object.__setattr__(self, name, bool(value))
        for name in _INT_FIELDS:
            object.__setattr__(self, name, _integer(name, getattr(self, name)))
        for name in _FLOAT_FIELDS:
            _number(name, getattr(self, name))
        if self.max_iterations < 1:
            raise InputError(
                f"max_iterations must be a positive integer, got {brief(self.max_iterations)}"
            )
        check_choice("derivative method", self.derivative_method, DERIVATIVE_METHODS)
        check_choice("regularization", self.regularization, REGULARIZATIONS)
        check_choice("keypoint mode", self.keypoints, KEYPOINT_MODES)
        check_choice("strategy", self.strategy, STRATEGIES)
        if self.keypoint_interval < 1:
            raise InputError(f"keypoint_interval must be >= 1, got {brief(self.keypoint_interval)}")
        if not (np.isfinite(self.keypoint_tolerance) and self.keypoint_tolerance > 0):
            raise InputError(
                f"keypoint_tolerance must be > 0, got {brief(self.keypoint_tolerance)}"
            )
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
            _nonnegative(name, getattr(self, name))
        if self.stall_iterations < 1:
            raise InputError(f"stall_iterations must be >= 1, got {brief(self.stall_iterations)}")
        _in_range("damping_step", self.damping_step, 0.0, 1.0, closed_low=True, closed_high=True)
        if self.workers < 1:
            raise InputError(f"workers must be a positive integer, got {brief(self.workers)}")
        if not (np.isfinite(self.mu_factor) and self.mu_factor > 1.0):
            raise InputError(f"mu_factor must be > 1, got {brief(self.mu_factor)}")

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
            strategy="single",
        )
        return replace(base, **changes)

    def to_dict(self) -> dict:
        """JSON-serializable copy."""
        return asdict(self)


_BOOL_FIELDS = ("final_policy",)
_INT_FIELDS = ("max_iterations", "stall_iterations", "workers", "keypoint_interval")
_FLOAT_FIELDS = (
    "armijo",
    "step_decrease",
    "min_step",
    "mu_init",
    "mu_min",
    "mu_max",
    "mu_factor",
    "damping_step",
    "rel_cost_tolerance",
    "abs_cost_tolerance",
    "expected_reduction_tolerance",
    "keypoint_tolerance",
)


def _integer(name: str, value) -> int:
    """``value`` as an int; InputError for anything else, bool included."""
    if isinstance(value, bool | np.bool_) or not isinstance(value, int | np.integer):
        raise InputError(f"{name} must be an integer, got {brief(value)}")
    return int(value)


def _number(name: str, value) -> float:
    """``value`` as a float; InputError for anything but a real number (bool excluded)."""
    if isinstance(value, bool | np.bool_) or not isinstance(
        value, int | float | np.integer | np.floating
    ):
        raise InputError(f"{name} must be a number, got {brief(value)}")
    return float(value)


def _positive_int(name: str, value) -> int:
    value = _integer(name, value)
    if value < 1:
        raise InputError(f"{name} must be a positive integer, got {value}")
    return value


def _nonnegative(name: str, value) -> float:
    value = _number(name, value)
    if not (np.isfinite(value) and value >= 0.0):
        raise InputError(f"{name} must be a finite number >= 0, got {brief(value)}")
    return value


def _in_range(name, value, low, high, closed_low=False, closed_high=False) -> None:
    ok_low = value >= low if closed_low else value > low
    ok_high = value <= high if closed_high else value < high
    if not (np.isfinite(value) and ok_low and ok_high):
        raise InputError(
            f"{name} must be in {'[' if closed_low else '('}{low}, {high}"
            f"{']' if closed_high else ')'}, got {brief(value)}"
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
        # step checks its input and refuses a next state that overflowed (DynamicsError).
        xs[t + 1] = dyn.step(xs[t], us[t])
    return xs, us


class StepOutcome(StrEnum):
    """What one :meth:`ILQR.step` did (``SolverState.outcome``)."""

    ACCEPTED = "accepted"  # the line search took a step
    REJECTED = "rejected"  # no trial step decreased the cost enough
    NO_DIRECTION = "no_direction"  # the backward pass failed at every allowed mu
    MODEL_CONVERGED = "model_converged"  # negligible expected reduction: no line search run


@dataclass(eq=False)
class SolverState:
    """One solve in progress: the iterate and the solver's bookkeeping (see :meth:`ILQR.start`).

    Attributes:
        problem: The problem being solved.
        xs: (N+1, nx) current states. us: (N, nu) current inputs. cost: Their cost.
        initial_cost: Cost of the initial guess.
        mu: Regularization of the next backward pass. delta: Factor of Tassa's mu schedule.
        max_iterations: Iteration cap. workers: Pool workers a step uses (1 without a pool).
        gains: (N, nu, ndx) K and feedforward: (N, nu) kappa of the latest backward pass
            (paper sign). policy_current: Whether they belong to ``xs``/``us``.
        started: ``time.perf_counter()`` at the start.
        history: The iteration records so far. recent: Relative cost reductions of the
            accepted steps. last_step: eps of the latest accepted step (0 after a rejection).
        A, B: Jacobians along ``xs``/``us``, None when they must be recomputed.
        outcome: What the latest step did. status: Why the solve stopped (None while running).
        policy_time: Seconds of the final policy's linearization and backward pass.
    """

    problem: Problem
    xs: np.ndarray
    us: np.ndarray
    cost: float
    initial_cost: float
    mu: float
    max_iterations: int
    workers: int
    gains: np.ndarray
    feedforward: np.ndarray
    started: float
    delta: float = 1.0
    policy_current: bool = False
    history: list[IterationRecord] = field(default_factory=list)
    recent: list[float] = field(default_factory=list)
    last_step: float = 1.0
    A: np.ndarray | None = None
    B: np.ndarray | None = None
    outcome: StepOutcome | None = None
    status: SolveStatus | None = None
    policy_time: float = 0.0

    @property
    def iteration(self) -> int:
        """Iterations run so far."""
        return len(self.history)

    def record(self, record: IterationRecord) -> IterationRecord:
        """Appends ``record`` to the history and returns it."""
        self.history.append(record)
        return record


@dataclass(frozen=True)
class StopRule:
    """The stop test, applied after each :meth:`ILQR.step` to its outcome.

    - ``NO_DIRECTION``: ``regularization_limit`` (or ``backward_pass_failed`` without
      regularization);
    - ``MODEL_CONVERGED`` (see :meth:`model_converged`): ``converged_expected_reduction``;
    - ``REJECTED``: ``line_search_failed`` without regularization, ``regularization_limit``
      once mu exceeds ``mu_max``;
    - ``ACCEPTED``: ``converged`` when the step lowered the cost by less than
      ``abs_cost_tolerance``, or was a full step lowering it by less than
      ``rel_cost_tolerance`` of it, or the last ``stall_iterations`` accepted steps together did;
    - otherwise ``max_iterations`` at the cap, else None (go on).
    """

    options: SolverOptions

    def model_converged(self, state: SolverState, expected: float) -> bool:
        """Whether a full step expected to lower the cost by ``expected`` is not worth trying.

        Only while mu < 1: a heavily damped model predicts little because it is damped.
        """
        tolerance = self.options.expected_reduction_tolerance
        return (
            tolerance > 0.0
            and expected <= tolerance * max(abs(state.cost), 1e-12)
            and state.mu < 1.0
        )

    def __call__(self, state: SolverState) -> SolveStatus | None:
        opts = self.options
        adaptive = opts.regularization != "none"
        outcome = state.outcome
        if outcome is StepOutcome.NO_DIRECTION:
            return (
                SolveStatus.REGULARIZATION_LIMIT if adaptive else SolveStatus.BACKWARD_PASS_FAILED
            )
        if outcome is StepOutcome.MODEL_CONVERGED:
            return SolveStatus.CONVERGED_EXPECTED
        if outcome is StepOutcome.REJECTED:
            if not adaptive:
                return SolveStatus.LINE_SEARCH_FAILED
            if state.mu > opts.mu_max:
                return SolveStatus.REGULARIZATION_LIMIT
        elif outcome is StepOutcome.ACCEPTED:
            record, recent = state.history[-1], state.recent
            # Relative progress counts after a full step (the model's own answer) or when
            # several accepted steps in a row all make negligible progress.
            stalled = len(recent) >= opts.stall_iterations and sum(
                recent[-opts.stall_iterations :]
            ) < opts.rel_cost_tolerance
            if record.actual_reduction < opts.abs_cost_tolerance or (
                (record.step_size == 1.0 and recent[-1] < opts.rel_cost_tolerance) or stalled
            ):
                return SolveStatus.CONVERGED
        if state.iteration >= state.max_iterations:
            return SolveStatus.MAX_ITERATIONS
        return None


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
        self.custom_differentiator = differentiator is not None
        inner = differentiator or make_differentiator(self.options.derivative_method)
        self._owns_pool = pool is None and self.options.workers > 1
        self.pool = WorkerPool(self.options.workers) if self._owns_pool else pool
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
        other._parallel = self._parallel
        other.differentiator = self.differentiator
        other.stop_rule = StopRule(options)
        return other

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
    ) -> SolverState:
        """Rolls out the initial guess and returns the state :meth:`step` advances.

        Args:
            problem: The problem.
            us0: (N, nu) initial inputs, clipped to the bounds; zeros if None.
            mu0: Start regularization (finite, >= 0) instead of ``options.mu_init``.
            max_iterations: Iteration cap (>= 1) instead of ``options.max_iterations``.
            workers: Pool workers this solve may use at once (1 <= workers <= pool size);
                all of the pool by default. Results do not depend on it.

        Raises:
            InputError: Bad initial guess, mu0, max_iterations or workers. HydroIlqrError: the
                initial guess cannot be simulated.
        """
        opts = self.options
        started = time.perf_counter()
        cap = opts.max_iterations if max_iterations is None else _positive_int(
            "max_iterations", max_iterations)
        if mu0 is not None:
            mu0 = _nonnegative("mu0", mu0)
        capacity = self.pool.size if self.pool is not None else 1
        if workers is not None:
            workers = _positive_int("workers", workers)
            if workers > capacity:
                raise InputError(f"workers must be at most the pool's {capacity}, got {workers}")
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
        )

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
        workers = state.workers if workers is None else workers
        adaptive = opts.regularization != "none"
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
            opts, problem, state.xs, state.us, cost, bp, self.pool,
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
            if adaptive:
                state.mu, state.delta = _increase(mu, state.delta, opts)
            return record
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
        if adaptive:
            # A step cut far back means the model overreached: damp more, as a trust region
            # would shrink, instead of relaxing because the (tiny) step happened to pass.
            if eps < opts.damping_step:
                state.mu, state.delta = _increase(mu, state.delta, opts)
            else:
                state.mu, state.delta = _decrease(mu, state.delta, opts)
        return record

    def iterate(
        self,
        state: SolverState,
        callback: Callable[[IterationRecord], object] | None = None,
        workers: int | None = None,
    ) -> SolveStatus | None:
        """:meth:`step`, the callback, then the stop rule; sets and returns ``state.status``.

        A callback that returns ``True`` stops the solve with
        :attr:`SolveStatus.STOPPED_BY_CALLBACK` (unless the stop rule stops it anyway).
        """
        record = self.step(state, workers)
        wants_stop = callback(record) if callback is not None else None
        status = self.stop_rule(state)
        if status is None and wants_stop is True:
            status = SolveStatus.STOPPED_BY_CALLBACK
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
    ) -> SolveResult:
        """Optimizes the inputs of ``problem`` from the initial guess ``us0`` (N, nu; 0 if None).

        :meth:`start`, then :meth:`iterate` until the stop rule (or the callback) stops, then
        :meth:`finish`.

        Args:
            problem: The problem.
            us0: Initial input trajectory, clipped to the bounds.
            callback: Called with each :class:`IterationRecord` as it completes; returning
                ``True`` stops the solve (status ``stopped_by_callback``).
            mu0: Start regularization instead of ``options.mu_init`` (a warm-started resolve
                passes the previous solve's ``final_regularization``).
            max_iterations: Iteration cap instead of ``options.max_iterations``.
            final_policy: Overrides ``options.final_policy`` (False for a solve whose policy
                nobody executes, e.g. a warm-start stage).

        Raises:
            InputError: Bad initial guess, mu0 or max_iterations. HydroIlqrError: the initial
                guess cannot be simulated.
        """
        if self.options.strategy == "portfolio" and mu0 is None:
            from hydroilqr.ilqr.portfolio import Portfolio

            return Portfolio(self).solve(problem, us0, callback, max_iterations=max_iterations,
                                         final_policy=final_policy)
        state = self.start(problem, us0, mu0=mu0, max_iterations=max_iterations)
        while self.iterate(state, callback) is None:
            pass
        return self.finish(state, final_policy)

    def _jacobians(self, problem: Problem, xs, us, workers: int):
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


def _line_search(
    opts: SolverOptions,
    problem: Problem,
    xs,
    us,
    cost: float,
    bp: BackwardPassResult,
    pool: WorkerPool | None = None,
    speculate: bool = False,
    workers: int | None = None,
):
    """Backtracking over eps = 1, d, d^2, ... (d = ``step_decrease``) down to ``min_step``.

    The first acceptable eps wins: its cost is finite, lower than ``cost`` and lower by at least
    ``armijo`` times the model's expected reduction. With a pool, step sizes after the first are
    rolled out ``workers`` (default ``pool.size``) at a time and the same rule picks among them,
    so the outcome equals the serial one. ``speculate`` batches the full step with the next ones
    too (worth it when the previous step was cut back, as it then often is again); the outcome is
    the same either way.

    Returns:
        ((xs, us, cost) or None, eps, expected reduction at eps, number of trials).
    """
    steps = []
    eps = 1.0
    while eps >= opts.min_step:
        steps.append(eps)
        eps *= opts.step_decrease
    # Unless speculating, the full step is tried alone, here: it is usually accepted. Otherwise
    # ``workers`` steps are rolled out at once (the largest here, the rest by workers).
    batch = 1 if pool is None else (pool.size if workers is None else workers)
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


def solve(
    problem: Problem, us0=None, options: SolverOptions | None = None, callback=None
) -> SolveResult:
    """Convenience wrapper: ``ILQR(options).solve(problem, us0, callback)``."""
    return ILQR(options).solve(problem, us0, callback)
