"""Unbounded problems run on a plant whose effort limits are lifted; bounded ones keep them."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pytest
from pydrake.multibody.tree import PrismaticJoint, SpatialInertia

from hydroilqr import DrakeDynamics, DynamicsConfig, InputError
from hydroilqr.tasks import kinova_ball

LIMIT = 2.0


@dataclass(frozen=True)
class LimitedSlider:
    """A point mass on a rail whose force actuator has an effort limit of LIMIT newtons."""

    def __call__(self, plant, scene_graph) -> None:
        del scene_graph
        body = plant.AddRigidBody("mass", SpatialInertia.SolidSphereWithMass(1.0, 0.01))
        joint = plant.AddJoint(PrismaticJoint("slider", plant.world_frame(), body.body_frame(),
                                              [1.0, 0.0, 0.0]))
        plant.AddJointActuator("force", joint, effort_limit=LIMIT)


@pytest.mark.parametrize("approximation", ["lagged", "sap", "similar"])
def test_plant_clamps_to_the_limit_only_when_limited(approximation):
    x = np.array([0.0, 0.0])
    for limited in (True, False):
        dyn = DrakeDynamics(LimitedSlider(), DynamicsConfig(
            0.01, contact_approximation=approximation, effort_limits=limited))
        # The model's limits stay known (summaries compare torques against them).
        assert np.array_equal(dyn.u_upper, [LIMIT]) and np.array_equal(dyn.u_lower, [-LIMIT])
        at_limit, over = dyn.step(x, np.array([LIMIT])), dyn.step(x, np.array([5 * LIMIT]))
        raw, gradient = dyn.step_autodiff(x, np.array([5 * LIMIT]))
        if limited:
            assert np.array_equal(over, at_limit)
            assert gradient[1, 2] == 0.0  # clamped: the input has no effect
        else:
            assert over[1] == pytest.approx(5 * at_limit[1])  # v = dt u / m
            assert np.array_equal(raw, over)
            assert gradient[1, 2] == pytest.approx(0.01)


def test_effort_limits_flag_must_be_a_bool():
    for bad in ("false", 0, None, 1.0):
        with pytest.raises(InputError, match="effort_limits"):
            DynamicsConfig(0.01, effort_limits=bad)


def test_kinova_without_torque_limits_runs_on_an_unlimited_plant():
    unlimited = kinova_ball.make_problem(scenario="left", torque_limits=False, horizon=2)
    limited = kinova_ball.make_problem(scenario="left", torque_limits=True, horizon=2)
    assert not unlimited.dynamics.config.effort_limits and limited.dynamics.config.effort_limits
    assert not unlimited.has_bounds and limited.has_bounds
    x0, u = limited.x0, 3.0 * limited.dynamics.u_upper
    clamped = limited.dynamics.step(x0, limited.dynamics.u_upper)
    assert np.array_equal(limited.dynamics.step(x0, u), clamped)
    assert not np.allclose(unlimited.dynamics.step(x0, u), clamped)


@pytest.mark.parametrize("limits", [True, False])
def test_model_spec_torque_limits_choose_the_plant(tmp_path, limits):
    from test_model_file import write_spec

    from hydroilqr.tasks.spec import problem_from_spec, read_spec

    spec = write_spec(tmp_path, extra=f"torque_limits = {str(limits).lower()}")
    problem, _ = problem_from_spec(read_spec(spec))
    dyn = problem.dynamics
    assert dyn.config.effort_limits is limits and problem.has_bounds is limits
    x = np.array([0.0, 0.0])
    at_limit, over = dyn.step(x, dyn.u_upper), dyn.step(x, 5 * dyn.u_upper)
    assert np.array_equal(over, at_limit) is limits


def test_model_spec_torque_limits_as_a_string_is_an_error(tmp_path):
    from test_model_file import write_spec

    from hydroilqr.tasks.spec import problem_from_spec, read_spec

    spec = write_spec(tmp_path, extra='torque_limits = "false"')
    with pytest.raises(InputError, match="torque_limits must be true or false"):
        problem_from_spec(read_spec(spec))
