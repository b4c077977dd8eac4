"""The settings of :class:`~hydroilqr.ilqr.solver.ILQR` and the checks of each setting.

``SolverOptions.vanilla()`` is the algorithm of Kurtz & Lin's paper: no regularization, plain
backtracking (any decrease is accepted, eps halves down to 1e-8), autodiff derivatives, stop when
the cost improves by less than 1e-2.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, replace
from typing import Literal, get_args

import numpy as np

from hydroilqr.core.errors import InputError, brief, check_choice, real_number
from hydroilqr.derivatives.methods import DERIVATIVE_METHODS, DerivativeMethod

Regularization = Literal["control", "state", "none"]
Keypoints = Literal["off", "interval", "adaptive"]
Strategy = Literal["single", "portfolio"]
STRATEGIES: tuple[str, ...] = get_args(Strategy)
#: Default ``pool_min_work``: see ``benchmarks/bench_pool_rule.py``.
POOL_MIN_WORK = 1000


def problem_work(problem) -> int:
    """A problem's size for ``pool_min_work`` and the portfolio's small-problem members:
    knots x partials, N (ndx + nu)."""
    return problem.horizon * (problem.dynamics.ndx + problem.nu)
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
        pool_min_work: Problems smaller than this, in knots x partials N (ndx + nu), run
            serially even with workers: their Jacobians cost less than starting the workers
            (each imports Drake and builds the system) and shipping work to them. 0: always
            use the pool. Results are identical either way.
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
        time_limit: Seconds (>= 0; 0: none) after which a solve stops with status
            ``time_limit`` and returns the best trajectory so far with its policy. Checked
            after each iteration (a portfolio: after each round), so the running iteration and
            the final policy's linearization come on top.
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
    pool_min_work: int = POOL_MIN_WORK
    keypoints: Keypoints = "off"
    keypoint_interval: int = 5
    keypoint_tolerance: float = 0.1
    final_policy: bool = True
    # On untuned problems neither the damped nor the undamped first steps win (issue 10):
    # both run, side by side; see portfolio.py.
    strategy: Strategy = "portfolio"
    time_limit: float = 0.0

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
            real_number(name, getattr(self, name))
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
            "time_limit",
        ):
            _nonnegative(name, getattr(self, name))
        if self.stall_iterations < 1:
            raise InputError(f"stall_iterations must be >= 1, got {brief(self.stall_iterations)}")
        _in_range("damping_step", self.damping_step, 0.0, 1.0, closed_low=True, closed_high=True)
        if self.workers < 1:
            raise InputError(f"workers must be a positive integer, got {brief(self.workers)}")
        if self.pool_min_work < 0:
            raise InputError(f"pool_min_work must be >= 0, got {brief(self.pool_min_work)}")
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
_INT_FIELDS = ("max_iterations", "stall_iterations", "workers", "keypoint_interval",
               "pool_min_work")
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
    "time_limit",
)


def _integer(name: str, value) -> int:
    """``value`` as an int; InputError for anything else, bool included."""
    if isinstance(value, bool | np.bool_) or not isinstance(value, int | np.integer):
        raise InputError(f"{name} must be an integer, got {brief(value)}")
    return int(value)


def _positive_int(name: str, value) -> int:
    value = _integer(name, value)
    if value < 1:
        raise InputError(f"{name} must be a positive integer, got {value}")
    return value


def _nonnegative(name: str, value) -> float:
    value = real_number(name, value)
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
