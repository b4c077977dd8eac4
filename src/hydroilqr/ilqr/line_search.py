"""The iLQR forward pass: a backtracking line search over rollouts of the new policy.

A trial rolls out u = u_bar - eps kappa - K diff(x, x_bar) for a step size eps; the first eps in
decreasing order whose actual cost reduction is at least ``armijo`` times the reduction the
quadratic model expects, eps (1 - eps/2) sum kappa' Q_uu kappa for the unconstrained case, is
accepted. A Drake failure during a trial rollout rejects that trial. With a worker pool, trials
run side by side and the same rule picks among them, so the outcome is the serial one.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from hydroilqr.core.errors import DynamicsError
from hydroilqr.ilqr.backward import BackwardPassResult
from hydroilqr.ilqr.options import SolverOptions
from hydroilqr.parallel.pool import WorkerPool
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
