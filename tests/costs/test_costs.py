"""Quadratic cost expansions in tangent coordinates, against numerical and dense references."""

import numpy as np

from hydroilqr.core.state import StateSpace, so3_left_jacobian_inverse
from hydroilqr.costs.quadratic import QuadraticRunningCost, QuadraticTerminalCost

# Two floating bodies (quaternions at q[0] and q[7]) plus one joint: blocks not at the origin.
SPACE = StateSpace(nq=15, nv=13, quaternion_starts=(0, 7), rotation_starts=(0, 6))


def random_state(rng):
    x = rng.normal(size=SPACE.nx)
    for s in SPACE.quaternion_starts:
        x[s : s + 4] /= np.linalg.norm(x[s : s + 4])
    return x


def spd(rng, n):
    m = rng.normal(size=(n, n))
    return m @ m.T + n * np.eye(n)


def test_running_expansion_matches_dense_gauss_newton_and_numerical_gradient(rng):
    nu, n = 3, 4
    Q, R = spd(rng, SPACE.ndx), spd(rng, nu)
    x_nom = random_state(rng)
    cost = QuadraticRunningCost(SPACE, nu, Q, R, x_nom, u_nom=rng.normal(size=nu))
    xs = np.stack([random_state(rng) for _ in range(n)])
    us = rng.normal(size=(n, nu))
    ex = cost.expand(xs, us)
    np.testing.assert_allclose(ex.l, cost.values(xs, us))
    h = 1e-6
    for k in range(n):
        J = SPACE.diff_jacobian(xs[k], x_nom)
        np.testing.assert_allclose(ex.lxx[k], 2 * J.T @ Q @ J, rtol=1e-12, atol=1e-10)
        numerical = [
            (cost.values(SPACE.integrate(xs[k], h * e)[None], us[k][None])[0]
             - cost.values(SPACE.integrate(xs[k], -h * e)[None], us[k][None])[0]) / (2 * h)
            for e in np.eye(SPACE.ndx)
        ]
        np.testing.assert_allclose(ex.lx[k], numerical, rtol=1e-6, atol=1e-6)
    np.testing.assert_allclose(ex.lu, 2 * (us - cost.u_nom) @ R)
    np.testing.assert_allclose(ex.luu, np.broadcast_to(2 * R, (n, nu, nu)))


def test_terminal_expansion_matches_dense(rng):
    Qf = spd(rng, SPACE.ndx)
    x_nom, x = random_state(rng), random_state(rng)
    ex = QuadraticTerminalCost(SPACE, Qf, x_nom).expand(x)
    J = SPACE.diff_jacobian(x, x_nom)
    e = SPACE.diff(x, x_nom)
    np.testing.assert_allclose(ex.lx, 2 * J.T @ Qf @ e, rtol=1e-12, atol=1e-10)
    np.testing.assert_allclose(ex.lxx, 2 * J.T @ Qf @ J, rtol=1e-12, atol=1e-10)


def test_left_jacobian_inverse_is_batched_and_exact_near_zero(rng):
    phis = rng.normal(size=(5, 3))
    phis[0] = 1e-9 * phis[0]  # the small-angle branch
    batched = so3_left_jacobian_inverse(phis)
    for phi, block in zip(phis, batched, strict=True):
        np.testing.assert_allclose(so3_left_jacobian_inverse(phi), block)
    # J_l^{-1}(phi) phi = phi: the rotation axis is fixed.
    np.testing.assert_allclose(np.einsum("kij,kj->ki", batched, phis), phis, atol=1e-12)
