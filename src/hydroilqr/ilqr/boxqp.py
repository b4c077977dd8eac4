"""Box-constrained quadratic programs for the control-limited backward pass.

    minimize_du  0.5 du' H du + g' du   subject to  lower <= du <= upper

solved by projected Newton (Tassa, Mansard & Todorov, "Control-limited differential dynamic
programming", ICRA 2014): Newton steps on the free set, an Armijo search along the projected arc,
and the free set re-estimated from the gradient at every iteration. The feedback gain of the
backward pass is then computed on the free set only, so clamped inputs get no feedback.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.linalg import cho_factor, cho_solve


@dataclass(frozen=True)
class BoxQPResult:
    """Solution of a box QP.

    Attributes:
        du: (n,) minimizer.
        free: (n,) boolean mask of the inputs not held at a bound.
        factor: Cholesky factor of H restricted to ``free`` (as from scipy ``cho_factor``),
            or None when nothing is free.
        ok: False when H restricted to the free set is not positive definite.
    """

    du: np.ndarray
    free: np.ndarray
    factor: tuple | None
    ok: bool


def solve_box_qp(
    H: np.ndarray,
    g: np.ndarray,
    lower: np.ndarray,
    upper: np.ndarray,
    du0: np.ndarray | None = None,
    max_iterations: int = 100,
    tolerance: float = 1e-10,
) -> BoxQPResult:
    """Projected-Newton solution of the box QP (see module docstring).

    Args:
        H: (n, n) symmetric Hessian (positive definite on the free set).
        g: (n,) gradient.
        lower, upper: (n,) bounds on du (may be infinite).
        du0: (n,) warm start (clipped to the box); zero when None.
        max_iterations: Newton iterations at most.
        tolerance: Stop when the relative decrease of the objective is below this.
    """
    n = g.shape[0]
    du = np.zeros(n) if du0 is None else np.clip(du0, lower, upper)
    du = np.clip(du, lower, upper)
    free = np.ones(n, dtype=bool)
    factor = None

    def objective(v: np.ndarray) -> float:
        return float(0.5 * v @ H @ v + g @ v)

    value = objective(du)
    old_free = None
    for _ in range(max_iterations):
        grad = g + H @ du
        free = _free_set(du, grad, lower, upper)
        if not np.any(free):
            return BoxQPResult(du, free, None, True)
        if factor is None or old_free is None or np.any(free != old_free):
            try:
                factor = cho_factor(H[np.ix_(free, free)], lower=False, check_finite=False)
            except np.linalg.LinAlgError:
                return BoxQPResult(du, free, None, False)
            if not np.all(np.isfinite(factor[0])):
                return BoxQPResult(du, free, None, False)
        old_free = free
        grad_free = grad[free]
        if np.linalg.norm(grad_free) < 1e-13 * (1.0 + np.linalg.norm(g)):
            break
        search = np.zeros(n)
        search[free] = -cho_solve(factor, grad_free, check_finite=False)
        accepted = _projected_arc_search(objective, du, value, grad, search, lower, upper)
        if accepted is None:
            break
        candidate, cand_value = accepted
        improvement = value - cand_value
        du, value = candidate, cand_value
        if improvement <= tolerance * (1.0 + abs(value)):
            break
    # Final free set and factor at the returned point.
    free = _free_set(du, g + H @ du, lower, upper)
    if not np.any(free):
        return BoxQPResult(du, free, None, True)
    if old_free is None or np.any(free != old_free) or factor is None:
        try:
            factor = cho_factor(H[np.ix_(free, free)], lower=False, check_finite=False)
        except np.linalg.LinAlgError:
            return BoxQPResult(du, free, None, False)
    return BoxQPResult(du, free, factor, True)


def _free_set(du: np.ndarray, grad: np.ndarray, lower: np.ndarray, upper: np.ndarray):
    """The inputs not held at a bound: those at a bound whose gradient pushes them outwards
    are clamped."""
    clamped = ((du <= lower) & (grad > 0.0)) | ((du >= upper) & (grad < 0.0))
    return ~clamped


def _projected_arc_search(objective, du, value, grad, search, lower, upper):
    """Armijo search along the projected Newton arc clip(du + step * search): the first
    (candidate, its objective) with enough decrease as the step shrinks by 0.6, or None."""
    step = 1.0
    slope = float(grad @ search)
    while step > 1e-12:
        candidate = np.clip(du + step * search, lower, upper)
        cand_value = objective(candidate)
        if cand_value - value <= 0.1 * float(grad @ (candidate - du)) or (
            cand_value - value <= 0.1 * step * slope
        ):
            return candidate, cand_value
        step *= 0.6
    return None
