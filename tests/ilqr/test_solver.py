"""The iLQR solver: Riccati equivalence, monotone descent, regularization, limits, robustness."""

import itertools

import numpy as np
import pytest
from scipy.optimize import minimize
from systems import DoubleIntegrator, linear_matrices

from hydroilqr import (
    ILQR,
    DrakeDynamics,
    DynamicsConfig,
    DynamicsError,
    Problem,
    QuadraticRunningCost,
    QuadraticTerminalCost,
    SolverOptions,
    make_differentiator,
)
from hydroilqr.derivatives.methods import Differentiator
from hydroilqr.ilqr.boxqp import solve_box_qp
from hydroilqr.tasks.cart_pole_wall import make_problem, summarize

DT, MASS, N = 0.1, 2.0, 20
Q, R, QF = np.diag([1.0, 0.1]), np.array([[0.01]]), np.diag([50.0, 5.0])
X0, XNOM = np.array([1.0, -0.5]), np.array([0.3, 0.0])


def linear_problem(dynamics=None, **bounds) -> Problem:
    dyn = dynamics or DrakeDynamics(DoubleIntegrator(MASS), DynamicsConfig(DT))
    running = QuadraticRunningCost(dyn.state_space, dyn.nu, Q, R, XNOM)
    terminal = QuadraticTerminalCost(dyn.state_space, QF, XNOM)
    return Problem(dyn, X0, N, running, terminal, **bounds)


def riccati_gains(A, B):
    """Finite-horizon discrete LQR for sum e'Qe + u'Ru + e_N'Qf e_N (u = -K e)."""
    P, gains = QF.copy(), []
    for _ in range(N):
        K = np.linalg.solve(R + B.T @ P @ B, B.T @ P @ A)
        P = Q + A.T @ P @ (A - B @ K)
        gains.append(K)
    return np.array(gains[::-1])


def batch_optimum(A, B):
    """The optimal inputs by one least-squares solve over the stacked trajectory."""
    phi = [np.linalg.matrix_power(A, k) for k in range(N + 1)]
    gamma = np.zeros((N + 1, 2, N))
    for k in range(1, N + 1):
        for j in range(k):
            gamma[k, :, j] = (phi[k - 1 - j] @ B)[:, 0]
    rows, rhs = [], []
    for k in range(N + 1):
        W = np.linalg.cholesky(QF if k == N else Q).T
        rows.append(W @ gamma[k])
        rhs.append(W @ (XNOM - phi[k] @ X0))
    rows.append(np.sqrt(R[0, 0]) * np.eye(N))
    rhs.append(np.zeros(N))
    return np.linalg.lstsq(np.vstack(rows), np.concatenate(rhs), rcond=None)[0]


def test_one_iteration_is_the_riccati_solution(rng):
    problem = linear_problem()
    A, B = linear_matrices(MASS, DT)
    options = SolverOptions(max_iterations=1, regularization="none", derivative_method="autodiff")
    result = ILQR(options).solve(problem, rng.normal(size=(N, 1)))
    assert result.history[0].step_size == 1.0
    assert np.allclose(result.gains[:, :, :], riccati_gains(A, B), rtol=1e-8, atol=1e-10)
    assert np.allclose(result.us[:, 0], batch_optimum(A, B), rtol=1e-7, atol=1e-9)
    expected, actual = result.history[0].expected_reduction, result.history[0].actual_reduction
    assert actual == pytest.approx(expected, rel=1e-7)
    xs = X0 + np.zeros((N + 1, 2))
    for k in range(N):
        xs[k + 1] = A @ xs[k] + B[:, 0] * result.us[k, 0]
    assert np.allclose(result.xs, xs, atol=1e-10)


class _WrongSignB(Differentiator):
    """Jacobians with the input effect reversed: every model step goes uphill."""

    def __init__(self) -> None:
        self.inner = make_differentiator("autodiff")
        self.calls = 0

    def knot(self, dynamics, x, u, x_next):
        A, B = self.inner.knot(dynamics, x, u, x_next)
        return A, -B

    def jacobians(self, dynamics, xs, us, knots=None):
        self.calls += 1
        return super().jacobians(dynamics, xs, us, knots)


def test_regularization_rises_after_each_failed_step():
    problem = linear_problem()
    wrong = _WrongSignB()
    options = SolverOptions(mu_init=1e-3, min_step=0.5, mu_max=1e6, strategy="single")
    result = ILQR(options, differentiator=wrong).solve(problem)
    assert result.status.value == "regularization_limit"
    assert not any(r.accepted for r in result.history)
    mus = [r.regularization for r in result.history]
    assert all(b > a for a, b in itertools.pairwise(mus))
    assert wrong.calls == 1  # a rejected step keeps the trajectory and reuses its Jacobians
    assert all(r.time_derivatives == 0.0 for r in result.history[1:])
    assert result.cost == result.initial_cost


class _FailsAboveLimit(DrakeDynamics):
    """Raises like Drake's contact solver would whenever |u| exceeds a threshold."""

    def step(self, x, u):
        if np.max(np.abs(u)) > 2.0:
            raise DynamicsError("solver failed to converge (test)")
        return super().step(x, u)


def test_drake_failure_in_line_search_rejects_the_step():
    dyn = _FailsAboveLimit(DoubleIntegrator(MASS), DynamicsConfig(DT))
    problem = linear_problem(dyn)
    result = ILQR(SolverOptions(regularization="none")).solve(problem)
    assert result.history[0].line_search_trials > 1
    assert np.all(np.abs(result.us) <= 2.0)
    assert result.cost < result.initial_cost


def test_box_qp_matches_a_general_bounded_solver(rng):
    for _ in range(10):
        M = rng.normal(size=(4, 4))
        H = M @ M.T + 0.1 * np.eye(4)
        g = rng.normal(size=4) * 3
        lower, upper = -rng.uniform(0.1, 1, size=4), rng.uniform(0.1, 1, size=4)
        qp = solve_box_qp(H, g, lower, upper)
        ref = minimize(lambda v, H=H, g=g: 0.5 * v @ H @ v + g @ v, np.zeros(4),
                       jac=lambda v, H=H, g=g: H @ v + g,
                       bounds=list(zip(lower, upper, strict=True)), method="L-BFGS-B",
                       options={"ftol": 1e-15, "gtol": 1e-12})
        assert qp.ok
        assert np.allclose(qp.du, ref.x, atol=1e-6)
        assert np.all(qp.du >= lower) and np.all(qp.du <= upper)
        at_bound = np.isclose(qp.du, lower) | np.isclose(qp.du, upper)
        assert np.array_equal(~qp.free, at_bound & ~np.isclose(H @ qp.du + g, 0.0, atol=1e-9))


@pytest.fixture(scope="module")
def cart_pole_solves():
    problem = make_problem()
    # Forward differences, which ``auto`` picks here on a quiet machine: under load it can
    # pick autodiff (4.791150 in 17 iterations), and a test must not depend on the clock.
    default = ILQR(SolverOptions(derivative_method="forward")).solve(problem)
    vanilla = ILQR(SolverOptions.vanilla()).solve(problem)
    return problem, default, vanilla


def cost_gradient(problem, xs, us) -> np.ndarray:
    """dJ/du (N, nu) of the total cost along (xs, us), by the adjoint recursion with Jacobians
    from central differences (independent of the solver's own derivatives)."""
    A, B = make_differentiator("central").jacobians(problem.dynamics, xs, us)
    running = problem.running_cost.expand(xs[:-1], us)
    adjoint = problem.terminal_cost.expand(xs[-1]).lx
    gradient = np.zeros_like(us)
    for k in range(problem.horizon - 1, -1, -1):
        gradient[k] = running.lu[k] + B[k].T @ adjoint
        adjoint = running.lx[k] + A[k].T @ adjoint
    return gradient


def test_cart_pole_default_ends_at_a_local_optimum(cart_pole_solves):
    """What the default's figure (4.79) stood for, on any Drake: a stationary point that a
    restart cannot improve. Tolerances from the stop rule: it stops when a full step gains
    less than rel_cost_tolerance (1e-4) of the cost, so a restart (three such steps at most
    before the stall rule) gains under 1e-3, and the gradient is small against the start's
    (measured on Drake 1.51: 6.6e-5 of it; restart 6e-5 of the cost)."""
    problem, default, _ = cart_pole_solves
    assert default.status.value == "converged"
    start = np.zeros((problem.horizon, problem.nu))
    g0 = cost_gradient(problem, problem.dynamics.rollout(problem.x0, start), start)
    assert np.linalg.norm(cost_gradient(problem, default.xs, default.us)) < 1e-3 * (
        np.linalg.norm(g0))
    restart = ILQR(SolverOptions(derivative_method="forward", strategy="single",
                                 mu_init=1e-6)).solve(problem, default.us)
    assert restart.cost <= default.cost + 1e-9  # never worse from its own plan
    assert default.cost - restart.cost < 1e-3 * default.cost


def test_cart_pole_default_finds_the_better_basin_sooner(cart_pole_solves):
    """Compared in the same run with the paper's algorithm (which stalls in its 16.9 basin,
    drake_notes.md): the default lands in a basin at most half as costly (4.79 measured, a
    factor 3.5) in fewer iterations (13 against 29 measured)."""
    _, default, vanilla = cart_pole_solves
    assert default.cost < 0.5 * vanilla.cost
    assert default.iterations < vanilla.iterations


def test_vanilla_reaches_the_paper_cost_on_any_drake(cart_pole_solves):
    _, _, vanilla = cart_pole_solves
    assert vanilla.converged and vanilla.cost == pytest.approx(16.88, abs=0.05)


def test_cart_pole_wall_ends_upright_no_worse_than_vanilla(cart_pole_solves):
    problem, default, vanilla = cart_pole_solves
    assert default.converged
    assert default.cost <= vanilla.cost
    metrics = summarize(default.xs)
    assert metrics["final_angle_error"] < 0.1
    assert abs(default.xs[-1, 3]) < 1.0
    assert metrics["max_overlap"] > 0.0  # it does push against the wall
    assert not metrics["tunnelled"]
    costs = [default.initial_cost] + [r.cost for r in default.history if r.accepted]
    assert all(b < a for a, b in itertools.pairwise(costs))
    assert problem.cost(default.xs, default.us) == pytest.approx(default.cost)


def test_box_limits_hold_for_inputs_and_policy(rng):
    problem = make_problem()
    limit = 15.0
    bounded = Problem(problem.dynamics, problem.x0, problem.horizon, problem.running_cost,
                      problem.terminal_cost, u_lower=-limit, u_upper=limit)
    result = ILQR(SolverOptions(max_iterations=30)).solve(bounded)
    assert np.all(np.abs(result.us) <= limit)
    assert np.any(np.isclose(np.abs(result.us), limit))  # the limit is active somewhere
    policy = result.policy()
    for k in range(0, problem.horizon, 7):
        x = result.xs[k] + rng.normal(0, 0.2, size=4)
        assert np.all(np.abs(policy(k, x)) <= limit)
    assert result.cost < bounded.cost(*_zero_rollout(bounded))


def _zero_rollout(problem):
    us = np.zeros((problem.horizon, problem.nu))
    return problem.dynamics.rollout(problem.x0, us), us
