"""The iLQR backward pass: the feedback policy of one iteration, with input limits.

Around the current trajectory (x_bar, u_bar), with the dynamics linearized (A_k, B_k) and the cost
expanded to second order (iLQR drops the second derivatives of f)::

    Q_x  = l_x + A' V_x'            Q_u  = l_u + B' V_x'
    Q_xx = l_xx + A' V_xx' A        Q_uu = l_uu + B' V_xx' B        Q_ux = l_ux + B' V_xx' A
    du*  = argmin 0.5 du'(Q_uu + mu I)du + Q_u'du   s.t. u_lower <= u_bar + du <= u_upper
    kappa = -du*,  K = (Q_uu + mu I)_ff^{-1} Q_ux,f on the free inputs (0 on clamped ones)

backwards from the terminal cost's expansion; the box QP is :mod:`hydroilqr.ilqr.boxqp`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.linalg import cho_solve

from hydroilqr.costs.base import RunningExpansion, TerminalExpansion
from hydroilqr.ilqr.boxqp import solve_box_qp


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
