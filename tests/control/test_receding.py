"""Receding horizon on small systems: executing a plan on a finer plant, the checkpoint's record
of the run, reuse of Jacobians across resolves, iteration caps and time budgets."""

import numpy as np
import pytest
from systems import DoubleIntegrator, SpinningBody

from hydroilqr import DrakeDynamics, DynamicsConfig
from hydroilqr.control.receding import execute
from hydroilqr.core.result import SolveResult, SolveStatus

DT, N, V = 0.1, 10, 1.0


def coasting_plan(dynamics: DrakeDynamics, gains=(20.0, 5.0)) -> SolveResult:
    """A mass coasting at V for N knots (1 s) with no input, and PD gains on its error."""
    ks = np.arange(N + 1)
    xs = np.column_stack([V * DT * ks, np.full(N + 1, V)])
    return SolveResult(xs=xs, us=np.zeros((N, 1)), gains=np.tile([[list(gains)]], (N, 1, 1)),
                       feedforward=np.zeros((N, 1)), cost=0.0, status=SolveStatus.CONVERGED,
                       history=(), solve_time=0.0, state_space=dynamics.state_space,
                       u_lower=dynamics.u_lower, u_upper=dynamics.u_upper, time_step=DT,
                       initial_cost=0.0)


@pytest.mark.parametrize("feedback", ["step", "knot"])
def test_a_plant_on_its_plan_stays_on_it(feedback):
    """The plan is exact on the finer plant too (coasting under semi-implicit Euler), so the
    controller must see no error between knots: with ``step`` feedback the reference is the
    plan interpolated between its knots, not the knot's state held over the interval (which
    pulled the mass back: 0.095 m behind after 1 s)."""
    planning = DrakeDynamics(DoubleIntegrator(2.0), DynamicsConfig(DT))
    plan = coasting_plan(planning)
    fine = planning.with_config(time_step=0.01)
    xs, us = execute(fine, plan, N, feedback=feedback)
    np.testing.assert_allclose(xs, plan.xs[1:], rtol=0, atol=1e-12)
    np.testing.assert_allclose(us, 0.0, atol=1e-9)


def test_step_feedback_interpolates_rotations_on_the_manifold():
    """A body spinning at a constant rate in zero gravity, planned at 20 ms from its own 5 ms
    simulation (every fourth state): between knots the plan interpolated on the quaternion
    manifold is where the body is, so the controller (gains on the base's pose) sees no error
    and the executed knots are the plan's."""
    fine = DrakeDynamics(SpinningBody(), DynamicsConfig(0.005))
    space = fine.state_space
    x0 = fine.default_state()
    x0[space.nq : space.nq + 3] = [0.0, 0.0, 2.0]  # yaw rate about world z, a principal axis
    n, sub = 5, 4
    us = np.zeros((n, fine.nu))
    xs = fine.rollout(x0, np.zeros((n * sub, fine.nu)))[::sub]
    gains = np.zeros((n, fine.nu, space.ndx))
    gains[:, :, :6] = 50.0  # any error in the base's pose moves the hinge
    plan = SolveResult(xs=xs, us=us, gains=gains, feedforward=np.zeros_like(us), cost=0.0,
                       status=SolveStatus.CONVERGED, history=(), solve_time=0.0,
                       state_space=space, u_lower=fine.u_lower, u_upper=fine.u_upper,
                       time_step=sub * 0.005, initial_cost=0.0)
    executed, commands = execute(fine, plan, n, feedback="step")
    assert np.max(np.abs(np.diff(xs[:, :4], axis=0))) > 0.01  # it does turn
    np.testing.assert_allclose(commands, 0.0, atol=1e-9)
    np.testing.assert_allclose(space.diff(executed, xs[1:]), 0.0, atol=1e-10)
