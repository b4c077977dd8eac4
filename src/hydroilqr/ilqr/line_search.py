"""The iLQR forward pass: a backtracking line search over rollouts of the new policy.

A trial rolls out u = u_bar - eps kappa - K diff(x, x_bar) for a step size eps; the first eps in
decreasing order whose actual cost reduction is at least ``armijo`` times the reduction the
quadratic model expects, eps (1 - eps/2) sum kappa' Q_uu kappa for the unconstrained case, is
accepted. A Drake failure during a trial rollout rejects that trial. With a worker pool, trials
run side by side and the same rule picks among them, so the outcome is the serial one; once a
trial is accepted, the others still queued or running are cancelled (issue 24, bug 8), so the
next iteration's work does not wait behind them.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from hydroilqr.core.errors import DynamicsError
from hydroilqr.ilqr.backward import BackwardPassResult
from hydroilqr.ilqr.options import SolverOptions
from hydroilqr.parallel.pool import WorkerPool, batch_cancelled
from hydroilqr.problem import Problem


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
    trial = _Trial(problem, xs, us, bp, pool.batch() if pool else 0)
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
                if futures:
                    pool.cancel(trial.batch, futures)
                return (new_xs, new_us, new_cost), eps, exp_eps, trials
    return None, last_eps, expected, trials


def _lazy_outcomes(first, futures):
    yield first
    for f in futures:
        yield f.result()


class TrialCancelled(Exception):
    """A trial stopped because another one was accepted (its result is never used)."""


@dataclass(frozen=True)
class _Trial:
    """One line-search rollout as a picklable callable of eps; cost is inf if Drake fails.

    ``batch``: the pool batch of the search's trials (0: none); a worker's rollout stops with
    :class:`TrialCancelled` once the owner cancels it.
    """

    problem: Problem
    xs: np.ndarray
    us: np.ndarray
    bp: BackwardPassResult
    batch: int = 0

    def __call__(self, eps: float):
        cancelled = (lambda: batch_cancelled(self.batch)) if self.batch else None
        try:
            new_xs, new_us = rollout_policy(
                self.problem, self.xs, self.us, self.bp.k, self.bp.K, eps, cancelled
            )
            return new_xs, new_us, self.problem.cost(new_xs, new_us)
        except DynamicsError:
            return None, None, np.inf


def rollout_policy(
    problem: Problem,
    xs_bar: np.ndarray,
    us_bar: np.ndarray,
    k: np.ndarray,
    K: np.ndarray,
    eps: float,
    cancelled=None,
) -> tuple[np.ndarray, np.ndarray]:
    """Simulates u = clip(u_bar + eps k + K diff(x, x_bar)); raises DynamicsError on failure.

    ``cancelled``: polled before each step; once it returns True the rollout stops with
    :class:`TrialCancelled`.
    """
    dyn = problem.dynamics
    space = dyn.state_space
    lower, upper = problem.u_lower, problem.u_upper
    xs = np.empty_like(xs_bar)
    us = np.empty_like(us_bar)
    xs[0] = problem.x0
    bounded = problem.has_bounds
    euclidean = space.is_euclidean
    for t in range(us_bar.shape[0]):
        if cancelled is not None and cancelled():
            raise TrialCancelled(f"cancelled at step {t}")
        dx = xs[t] - xs_bar[t] if euclidean else space.diff(xs[t], xs_bar[t])
        u = us_bar[t] + eps * k[t] + K[t] @ dx
        us[t] = np.clip(u, lower, upper) if bounded else u
        # step checks its input and refuses a next state that overflowed (DynamicsError).
        xs[t + 1] = dyn.step(xs[t], us[t])
    return xs, us
