"""The control-limited backward pass on a linear system with a quadratic cost, where the model
of each iteration is exact: clamped inputs get no feedback, the expected reduction is the
actual one, and the converged policy is the derivative of the constrained optimum."""

import numpy as np
import pytest
from systems import DoubleIntegrator

from hydroilqr import (
    ILQR,
    DrakeDynamics,
    DynamicsConfig,
    Problem,
    QuadraticRunningCost,
    QuadraticTerminalCost,
    SolverOptions,
    make_differentiator,
)
from hydroilqr.ilqr.backward import backward_pass

N = 20
LOWER, UPPER = np.array([-1.0, -50.0]), np.array([1.0, 50.0])  # input 0 saturates, 1 never


@pytest.fixture(scope="module")
def problem():
    """Two stacked sliders driven from rest towards (0.3, -0.5): the first input pushes at its
    limit at first and is free later."""
    dyn = DrakeDynamics(DoubleIntegrator(mass=2.0, axes=2), DynamicsConfig(0.1))
    space, x_nom = dyn.state_space, np.array([0.3, -0.5, 0.0, 0.0])
    running = QuadraticRunningCost(space, 2, np.diag([1.0, 1.0, 0.1, 0.1]), 0.01 * np.eye(2),
                                   x_nom)
    terminal = QuadraticTerminalCost(space, np.diag([50.0, 50.0, 5.0, 5.0]), x_nom)
    return Problem(dyn, np.zeros(4), N, running, terminal, u_lower=LOWER, u_upper=UPPER)


def exact_options(**changes) -> SolverOptions:
    """Newton steps on the exact model: no regularization, any decrease accepted."""
    return SolverOptions(regularization="none", derivative_method="autodiff", armijo=0.0,
                         strategy="single", **changes)


def test_clamped_inputs_get_no_feedback(problem):
    dyn = problem.dynamics
    us = np.zeros((N, 2))
    xs = dyn.rollout(problem.x0, us)
    A, B = make_differentiator("autodiff").jacobians(dyn, xs, us)
    bp = backward_pass(A, B, problem.running_cost.expand(xs[:-1], us),
                       problem.terminal_cost.expand(xs[-1]), 0.0, LOWER - us, UPPER - us)
    u = us + bp.k
    assert np.all(u >= LOWER - 1e-12) and np.all(u <= UPPER + 1e-12)
    at_bound = np.isclose(u, LOWER, rtol=0, atol=1e-12) | np.isclose(u, UPPER, rtol=0,
                                                                       atol=1e-12)
    no_feedback = np.all(bp.K == 0.0, axis=2)
    assert at_bound[:, 0].any() and not at_bound[:, 0].all()  # both cases occur
    assert not at_bound[:, 1].any()
    np.testing.assert_array_equal(no_feedback, at_bound)  # a zero row exactly where clamped
    assert np.all(np.abs(bp.K[~at_bound]).max(axis=-1) > 1e-3)  # free inputs do feed back


def test_expected_reduction_is_the_actual_one_on_a_linear_system(problem):
    """With linear dynamics and a quadratic cost the backward pass's dV1 + dV2 is the exact
    change of following its affine policy, as long as the rollout clips no input."""
    solver = ILQR(exact_options(max_iterations=10))
    state = solver.start(problem)
    exact_steps = 0
    while state.status is None:
        xs, us = state.xs.copy(), state.us.copy()
        solver.iterate(state)
        record = state.history[-1]
        if record.accepted and record.step_size == 1.0:
            dx = problem.dynamics.state_space.diff(state.xs[:-1], xs[:-1])
            unclipped = us - state.feedforward - np.einsum("kij,kj->ki", state.gains, dx)
            saturated = np.isclose(state.us, LOWER) | np.isclose(state.us, UPPER)
            if np.allclose(unclipped, state.us, rtol=0, atol=1e-12) and saturated.any():
                exact_steps += 1
                assert record.actual_reduction == pytest.approx(record.expected_reduction,
                                                                rel=1e-9, abs=1e-12)
    assert exact_steps >= 2  # bounded steps the rollout did not clip


def test_the_converged_policy_is_the_derivative_of_the_optimum(problem, rng):
    """Re-solved from a nearby start, the optimum is what the policy predicts: to first order,
    so clamped inputs stay clamped and free ones move by K dx."""
    options = exact_options(max_iterations=50, abs_cost_tolerance=1e-14)
    result = ILQR(options).solve(problem)
    assert result.converged
    policy = result.policy()
    space = problem.dynamics.state_space
    for _ in range(3):
        delta = 1e-4 * rng.normal(size=4)
        nearby = Problem(problem.dynamics, problem.x0 + delta, N, problem.running_cost,
                         problem.terminal_cost, u_lower=LOWER, u_upper=UPPER)
        other = ILQR(options).solve(nearby, result.us)
        predicted = np.array([policy(k, other.xs[k]) for k in range(N)])
        moved = np.abs(other.us - result.us).max()
        assert moved > 1e-6  # the start did move the optimum
        assert np.abs(predicted - other.us).max() < 1e-3 * moved  # second order only
        assert np.allclose(space.diff(other.xs, result.xs)[0], delta)
