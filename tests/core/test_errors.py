"""Bad input gets a one-line error naming the problem."""

import numpy as np
import pytest
from pydrake.multibody.parsing import Parser
from systems import DoubleIntegrator, NonHydroelasticPair

from hydroilqr import (
    ILQR,
    DrakeDynamics,
    DynamicsConfig,
    InputError,
    Problem,
    QuadraticRunningCost,
    QuadraticTerminalCost,
    SolverOptions,
)
from hydroilqr.model.resources import model_file
from hydroilqr.tasks import get_example


@pytest.fixture(scope="module")
def dyn():
    return DrakeDynamics(DoubleIntegrator(), DynamicsConfig(0.1))


def one_line(exc_info, *words):
    text = str(exc_info.value)
    assert "\n" not in text
    for w in words:
        assert w in text, text


def make(dyn, Q=None, R=None, Qf=None, x0=(0.0, 0.0), horizon=5, **kw):
    Q = np.eye(2) if Q is None else Q
    R = np.eye(1) if R is None else R
    Qf = np.eye(2) if Qf is None else Qf
    running = QuadraticRunningCost(dyn.state_space, dyn.nu, Q, R, np.zeros(2))
    terminal = QuadraticTerminalCost(dyn.state_space, Qf, np.zeros(2))
    return Problem(dyn, np.asarray(x0), horizon, running, terminal, **kw)


@pytest.mark.parametrize(
    ("kwargs", "words"),
    [
        ({"x0": (0.0, 0.0, 1.0)}, ["x0", "length 2"]),
        ({"x0": (np.nan, 0.0)}, ["x0", "NaN"]),
        ({"Q": np.ones((3, 3))}, ["Q", "shape"]),
        ({"Q": np.array([[1.0, 2.0], [0.0, 1.0]])}, ["Q", "symmetric"]),
        ({"Q": np.diag([1.0, -1.0])}, ["Q", "positive semi-definite"]),
        ({"R": np.array([[-1.0]])}, ["R", "positive semi-definite"]),
        ({"Qf": np.diag([np.inf, 1.0])}, ["Qf", "NaN or inf"]),
        # Finite but so large that symmetrizing overflowed and LAPACK raised (found by the fuzz
        # test on numpy 2.5); a large but sane weight is still accepted below.
        ({"Q": np.diag([8.98846567e307] * 2)}, ["Q", "at most 1e+150"]),
        ({"R": np.array([[-1e149]])}, ["R", "positive semi-definite"]),
        ({"horizon": 0}, ["horizon"]),
        ({"u_lower": 1.0, "u_upper": -1.0}, ["u_lower"]),
        ({"u_lower": np.zeros(3)}, ["u_lower", "shape"]),
    ],
)
def test_problem_validation(dyn, kwargs, words):
    with pytest.raises(InputError) as err:
        make(dyn, **kwargs)
    one_line(err, *words)


def test_large_finite_weights_are_accepted(dyn):
    problem = make(dyn, Q=np.diag([1e149, 1.0]), R=np.array([[1e-300]]))
    xs, us = np.array([[1e-60, 2.0]]), np.array([[3.0]])
    np.testing.assert_allclose(problem.running_cost.values(xs, us),
                               [1e149 * 1e-120 + 4.0 + 1e-300 * 9.0], rtol=1e-12)


def test_initial_guess_validation(dyn):
    problem = make(dyn)
    with pytest.raises(InputError) as err:
        ILQR().solve(problem, np.zeros((4, 1)))
    one_line(err, "initial inputs", "shape")
    with pytest.raises(InputError) as err:
        ILQR().solve(problem, np.full((5, 1), np.nan))
    one_line(err, "NaN")


@pytest.mark.parametrize(
    ("kwargs", "words"),
    [
        ({"derivative_method": "magic"}, ["derivative method", "magic", "autodiff"]),
        ({"regularization": "lots"}, ["regularization", "lots"]),
        ({"max_iterations": 0}, ["max_iterations"]),
        ({"armijo": 1.5}, ["armijo"]),
        ({"mu_init": np.nan}, ["mu_init"]),
    ],
)
def test_option_validation(kwargs, words):
    with pytest.raises(InputError) as err:
        SolverOptions(**kwargs)
    one_line(err, *words)


def test_dynamics_config_validation():
    with pytest.raises(InputError) as err:
        DynamicsConfig(0.01, contact_approximation="tamsi")
    one_line(err, "contact approximation", "tamsi", "lagged")
    with pytest.raises(InputError) as err:
        DynamicsConfig(-0.01)
    one_line(err, "time_step")


def test_unknown_example():
    with pytest.raises(InputError) as err:
        get_example("cart-pole-floor")
    one_line(err, "example", "cart-pole-floor", "cart-pole-wall")


def _missing_file_builder(plant, scene_graph):
    Parser(plant).AddModels(str(model_file("/nonexistent/robot.urdf")))


def test_missing_model_file():
    with pytest.raises(InputError) as err:
        DrakeDynamics(_missing_file_builder, DynamicsConfig(0.01))
    one_line(err, "model file not found", "/nonexistent/robot.urdf")


def test_missing_hydroelastic_properties_are_an_error_when_built():
    # Before the first contact: a trajectory that never touched the ball would have converged.
    with pytest.raises(InputError) as err:
        DrakeDynamics(NonHydroelasticPair(), DynamicsConfig(0.01))
    one_line(err, "geometry 'ball' of body 'ball'", "model instance 'DefaultModelInstance'",
             "hydroelastic", "[contact]", "add_hydroelastic_properties")
    # Point contact needs no hydroelastic properties.
    DrakeDynamics(NonHydroelasticPair(), DynamicsConfig(0.01, contact_model="point"))


def test_a_rigid_pair_is_refused_when_built_not_found_mid_solve():
    # Strict hydroelastic contact cannot compute rigid against rigid: refused when the system
    # is built (issue 23), naming both bodies and the keys that fix it.
    with pytest.raises(InputError) as err:
        DrakeDynamics(NonHydroelasticPair(rigid=True), DynamicsConfig(0.01))
    one_line(err, "bodies 'ball' and 'world' are both rigid")
    assert "[[contact.exclude]]" in str(err.value)


@pytest.mark.parametrize("bad", [0, -3, True, np.bool_(True), 2.0, "2", None, np.int64(0)])
def test_positive_int_refuses_in_one_line(bad):
    from hydroilqr.core.errors import brief, positive_int

    with pytest.raises(InputError) as err:
        positive_int("window", bad)
    assert str(err.value) == f"window must be a positive integer, got {brief(bad)}"


def test_positive_int_accepts_numpy_integers():
    from hydroilqr.core.errors import positive_int

    value = positive_int("window", np.int64(7))
    assert value == 7 and type(value) is int


def test_every_positive_integer_check_keeps_its_message(dyn):
    from hydroilqr.control.playback import PlaybackConfig
    from hydroilqr.control.windows import RecedingHorizonConfig
    from hydroilqr.derivatives.keypoints import KeypointDifferentiator
    from hydroilqr.derivatives.methods import make_differentiator
    from hydroilqr.parallel.pool import WorkerPool

    space = dyn.state_space
    cost = QuadraticRunningCost(space, 1, np.eye(2), np.eye(1), np.zeros(2))
    terminal = QuadraticTerminalCost(space, np.eye(2), np.zeros(2))
    cases = [
        (lambda: Problem(dyn, np.zeros(2), 0, cost, terminal), "horizon", "0"),
        (lambda: Problem(dyn, np.zeros(2), True, cost, terminal), "horizon", "True"),
        (lambda: RecedingHorizonConfig(shift=0), "shift", "0"),
        (lambda: RecedingHorizonConfig(first_max_iterations=1.5), "first_max_iterations", "1.5"),
        (lambda: PlaybackConfig(replan_every=0), "replan_every", "0"),
        (lambda: KeypointDifferentiator(make_differentiator("forward"), interval=0),
         "keypoint interval", "0"),
        (lambda: WorkerPool(-1), "workers", "-1"),
    ]
    for build, name, shown in cases:
        with pytest.raises(InputError) as err:
            build()
        assert str(err.value) == f"{name} must be a positive integer, got {shown}"
    # Integers of any kind are stored as plain ints.
    config = RecedingHorizonConfig(window=np.int64(8), shift=np.int32(2))
    assert (type(config.window), type(config.shift)) == (int, int)
