"""Cost terms that sum, knot offsets, and frame position/orientation terms against finite
differences on a fixed-base arm (Kinova) and a floating body (quaternion)."""

import pickle
from dataclasses import dataclass

import numpy as np
import pytest
from pydrake.multibody.tree import RevoluteJoint, RpyFloatingJoint, SpatialInertia
from systems import FloatingBodyOnGround

from hydroilqr import (
    ILQR,
    CostSum,
    DrakeDynamics,
    DynamicsConfig,
    FrameOrientationTerm,
    FramePositionTerm,
    InputTerm,
    Problem,
    QuadraticRunningCost,
    QuadraticTerminalCost,
    SolverOptions,
    StateTerm,
    TerminalCostSum,
)
from hydroilqr.core.errors import InputError
from hydroilqr.core.state import StateSpace
from hydroilqr.model.statics import gravity_compensation_input
from hydroilqr.models.kinova import KINOVA_URDF
from hydroilqr.tasks.spec import ModelFileBuilder, Weld

EE = "end_effector_link"
ARM_START = np.array([0.0, 0.3, 0.0, 1.5, 0.0, 0.8, 0.0])


@dataclass(frozen=True)
class RpyBody:
    """A free body on roll-pitch-yaw coordinates (q-dot != v) with an actuated link."""

    def __call__(self, plant, scene_graph) -> None:
        del scene_graph
        body = plant.AddRigidBody("body", SpatialInertia.SolidBoxWithMass(1.0, 0.3, 0.2, 0.1))
        plant.AddJoint(RpyFloatingJoint("float", plant.world_frame(), body.body_frame()))
        arm = plant.AddRigidBody("arm", SpatialInertia.SolidSphereWithMass(0.3, 0.05))
        hinge = plant.AddJoint(RevoluteJoint("hinge", body.body_frame(), arm.body_frame(),
                                             [0.0, 1.0, 0.0]))
        plant.AddJointActuator("hinge_motor", hinge)


@pytest.fixture(scope="module")
def rpy_body():
    return DrakeDynamics(RpyBody(), DynamicsConfig(0.01))


@pytest.fixture(scope="module")
def kinova():
    return DrakeDynamics(ModelFileBuilder((str(KINOVA_URDF),), (Weld("base_link"),)),
                         DynamicsConfig(0.05))


@pytest.fixture(scope="module")
def floating():
    return DrakeDynamics(FloatingBodyOnGround(), DynamicsConfig(0.01))


def generic_states(dynamics, rng, n):
    return dynamics.state_space.normalize(rng.normal(size=(n, dynamics.nx)))


def unit_quaternion(rng):
    q = rng.normal(size=4)
    return q / np.linalg.norm(q)


def numerical(fun, space, x, h=1e-6):
    """Central differences of fun(x) along every tangent direction: (ndx, *fun's shape)."""
    return np.array([(fun(space.integrate(x, h * e)) - fun(space.integrate(x, -h * e))) / (2 * h)
                     for e in np.eye(space.ndx)])


def frame_terms(dynamics, frame, rng, knots=None):
    shape = (3,) if knots is None else (knots, 3)
    target_q = unit_quaternion(rng) if knots is None else np.stack(
        [unit_quaternion(rng) for _ in range(knots)])
    return [FramePositionTerm(dynamics, frame, rng.normal(size=shape), [1.0, 2.0, 3.0],
                              point=[0.1, -0.2, 0.3]),
            FrameOrientationTerm(dynamics, frame, target_q, 2.0)]


@pytest.mark.parametrize(("system", "frame"),
                         [("kinova", EE), ("floating", "arm"), ("rpy_body", "arm")])
@pytest.mark.parametrize("per_knot", [False, True])
def test_frame_terms_match_finite_differences(request, rng, system, frame, per_knot):
    dynamics = request.getfixturevalue(system)
    space, n = dynamics.state_space, 3
    xs = generic_states(dynamics, rng, n)
    knots = np.arange(n)
    for term in frame_terms(dynamics, frame, rng, n if per_knot else None):
        ex = term.expand(xs, None, knots)
        np.testing.assert_allclose(ex.l, term.values(xs, None, knots), rtol=1e-12)
        W = np.diag(np.broadcast_to(term.weight, 3))
        for k in range(n):
            grad = numerical(lambda x, k=k, t=term: t.values(x[None], None, [k])[0], space, xs[k])
            np.testing.assert_allclose(ex.lx[k], grad, rtol=1e-6, atol=1e-7)
            J = numerical(lambda x, k=k, t=term: t.residuals(x[None], [k])[0], space, xs[k]).T
            np.testing.assert_allclose(ex.lxx[k], J.T @ W @ J, rtol=1e-6, atol=1e-7)
            assert not np.any(ex.lx[k, space.nv:]) and not np.any(ex.lxx[k, space.nv:])
        # The single-state (terminal) form is the batch form at one knot.
        single = term.expand(xs[1], None, 1)
        np.testing.assert_allclose(single.lx, ex.lx[1], rtol=1e-13, atol=1e-15)
        np.testing.assert_allclose(single.lxx, ex.lxx[1], rtol=1e-13, atol=1e-15)
        assert single.l == pytest.approx(term.values(xs[1], None, 1), rel=1e-13)


def test_frame_residuals_are_world_positions_and_rotation_errors(kinova, rng):
    x = generic_states(kinova, rng, 1)
    plant = kinova.plant
    context = plant.CreateDefaultContext()
    plant.SetPositions(context, x[0, : plant.num_positions()])
    X = plant.GetFrameByName(EE).CalcPoseInWorld(context)
    point = np.array([0.0, 0.0, 0.12])
    position = FramePositionTerm(kinova, EE, np.zeros(3), 1.0, point=point)
    np.testing.assert_allclose(position.residuals(x)[0], X.multiply(point), atol=1e-14)
    # A target 0.3 rad about the frame's own z from its pose: the error is that rotation.
    from pydrake.math import RotationMatrix

    target = X.rotation().multiply(RotationMatrix.MakeZRotation(0.3))
    rotation = FrameOrientationTerm(kinova, EE, target, 4.0)
    np.testing.assert_allclose(rotation.residuals(x)[0], [0.0, 0.0, -0.3], atol=1e-12)
    assert rotation.values(x, None, [0])[0] == pytest.approx(0.5 * 4.0 * 0.09)


def test_frames_are_found_by_scoped_names(floating, rng):
    xs = generic_states(floating, rng, 2)
    plain = FramePositionTerm(floating, "arm", np.zeros(3))
    scoped = FramePositionTerm(floating, "DefaultModelInstance::arm", np.zeros(3))
    np.testing.assert_array_equal(scoped.residuals(xs), plain.residuals(xs))


def test_terms_pickle_to_the_same_values(kinova, rng):
    xs = generic_states(kinova, rng, 4)
    for term in frame_terms(kinova, EE, rng):
        term.values(xs, None, np.arange(4))  # Drake objects now exist; they must not pickle
        copy = pickle.loads(pickle.dumps(term))
        assert copy.dynamics is kinova  # this process's registered system
        np.testing.assert_array_equal(copy.values(xs, None, np.arange(4)),
                                      term.values(xs, None, np.arange(4)))


def test_bad_frame_terms_are_one_line_errors(kinova):
    with pytest.raises(InputError, match=r"unknown frame 'hand'.*end_effector_link") as info:
        FramePositionTerm(kinova, "hand", np.zeros(3))
    assert "\n" not in str(info.value) and "Actuator1_parent" not in str(info.value)
    with pytest.raises(InputError, match="weight must be finite and non-negative"):
        FramePositionTerm(kinova, EE, np.zeros(3), -1.0)
    with pytest.raises(InputError, match="target must have shape"):
        FramePositionTerm(kinova, EE, np.zeros(2))
    with pytest.raises(InputError, match="point must have shape"):
        FramePositionTerm(kinova, EE, np.zeros(3), point=[1.0])
    with pytest.raises(InputError, match="rotation_target"):
        FrameOrientationTerm(kinova, EE, np.zeros(4))
    with pytest.raises(InputError, match="rotation weight"):
        FrameOrientationTerm(kinova, EE, [1.0, 0, 0, 0], [1.0, 2.0])


def test_a_sum_adds_its_terms_and_a_quadratic_cost_is_one(rng):
    space = StateSpace(nq=8, nv=7, quaternion_starts=(0,), rotation_starts=(0,))
    nu, n = 2, 5
    xs = space.normalize(rng.normal(size=(n, space.nx)))
    us = rng.normal(size=(n, nu))
    x_nom, u_nom = space.normalize(rng.normal(size=space.nx)), rng.normal(size=nu)
    Q, R = np.diag(rng.random(space.ndx)), np.diag(rng.random(nu))
    quadratic = QuadraticRunningCost(space, nu, Q, R, x_nom, u_nom)
    assert quadratic.names == ("state", "input")
    extra = StateTerm(space, 2 * Q, x_nom, name="twice")
    summed = CostSum(quadratic, extra)
    assert summed.names == ("state", "input", "twice")
    a, b, c = quadratic.expand(xs, us), summed.expand(xs, us), extra.expand(xs, us, None)
    for field in ("l", "lx", "lxx"):
        np.testing.assert_allclose(getattr(b, field), getattr(a, field) + getattr(c, field),
                                   rtol=1e-14)
    np.testing.assert_allclose(summed.values(xs, us), quadratic.values(xs, us)
                               + extra.values(xs, us, None), rtol=1e-14)
    np.testing.assert_array_equal(b.lu, a.lu)
    np.testing.assert_array_equal(b.luu, a.luu)
    assert b.lux.shape == (n, nu, space.ndx) and not np.any(b.lux)
    with pytest.raises(InputError, match="two cost terms are named 'state'"):
        CostSum(quadratic, StateTerm(space, Q, x_nom))
    with pytest.raises(InputError, match="cannot be part of a terminal cost"):
        TerminalCostSum(InputTerm(nu, R)).value(xs[0])
    with pytest.raises(InputError, match="cost terms or sums"):
        CostSum(Q)


def test_a_window_prices_its_knots_as_the_whole_problem(floating, rng):
    """A per-knot target read at absolute knots: a window at knot k0 sees targets k0.., and its
    terminal term the target of its final knot."""
    N, k0, window = 8, 3, 4
    targets = rng.normal(size=(N + 1, 3))
    space = floating.state_space
    x_nom = floating.default_state()

    def problem(horizon, offset=0, terminal_targets=targets):
        running = CostSum(QuadraticRunningCost(space, floating.nu, 0.1, 0.01, x_nom),
                          FramePositionTerm(floating, "arm", targets, 2.0, name="track"))
        terminal = TerminalCostSum(
            FramePositionTerm(floating, "arm", terminal_targets, 5.0, name="end"))
        return Problem(floating, x_nom, horizon, running, terminal, knot_offset=offset)

    whole = problem(N)
    xs = generic_states(floating, rng, N + 1)
    us = rng.normal(size=(N, floating.nu))
    part = problem(window, k0)
    assert part.running_cost.offset == k0 and part.terminal_cost.knot == k0 + window
    inside = slice(k0, k0 + window)
    np.testing.assert_array_equal(part.running_cost.values(xs[inside], us[inside]),
                                  whole.running_cost.values(xs[:-1], us)[inside])
    end = whole.terminal_cost["end"]
    assert part.terminal_cost.value(xs[k0 + window]) == pytest.approx(
        end.values(xs[k0 + window], None, k0 + window), rel=1e-15)
    ex = part.running_cost.expand(xs[inside], us[inside])
    np.testing.assert_array_equal(ex.lx, whole.running_cost.expand(xs[:-1], us).lx[inside])
    assert part.describe()["knot_offset"] == k0 and "knot_offset" not in whole.describe()
    problem(N - k0, k0)  # a window may end at the last knot
    with pytest.raises(InputError, match="defined for 6 knots from knot 3 but the horizon is 7"):
        problem(7, 3, terminal_targets=np.zeros(3))
    with pytest.raises(InputError, match=r"defined for knots 0\.\.8, not the final knot 10"):
        problem(6, 4)


@pytest.fixture(scope="module")
def reach(kinova):
    """The arm's end effector 20 cm away in 1 s; the state cost only damps velocities."""
    dt, N = kinova.time_step, 20
    space = kinova.state_space
    x0 = np.concatenate([ARM_START, np.zeros(7)])
    start = FramePositionTerm(kinova, EE, np.zeros(3)).residuals(x0[None])[0]
    target = start + np.array([0.1, 0.15, -0.1])
    W = np.concatenate([np.zeros(7), 0.1 * np.ones(7)])
    running = CostSum(QuadraticRunningCost(space, kinova.nu, dt * W, dt * 0.01, x0),
                      FramePositionTerm(kinova, EE, target, dt * 10.0, name="reach"))
    terminal = TerminalCostSum(QuadraticTerminalCost(space, W, x0),
                               FramePositionTerm(kinova, EE, target, 1000.0, name="reach_end"),
                               FrameOrientationTerm(kinova, EE, [1.0, 0, 0, 0], 0.0))
    problem = Problem(kinova, x0, N, running, terminal)
    return problem, np.tile(gravity_compensation_input(kinova.plant, x0), (N, 1))


def test_a_frame_cost_brings_the_end_effector_to_its_target(reach):
    problem, us0 = reach
    result = ILQR(SolverOptions(max_iterations=40)).solve(problem, us0)
    assert result.status.value.startswith("converged")
    error = problem.terminal_cost["reach_end"].residuals(result.xs[-1])
    assert np.linalg.norm(error) < 5e-3  # from 21 cm
    assert result.cost < 0.2 * result.initial_cost  # the running reach term dominates


def test_frame_costs_give_the_same_result_on_workers(reach):
    problem, us0 = reach
    options = SolverOptions(max_iterations=4, derivative_method="autodiff")
    serial = ILQR(options).solve(problem, us0)
    with ILQR(SolverOptions(max_iterations=4, derivative_method="autodiff", workers=2,
                            pool_min_work=0)) as solver:
        solver.pool.warm_up(problem.dynamics)
        parallel = solver.solve(problem, us0)
    np.testing.assert_array_equal(parallel.xs, serial.xs)
    assert parallel.cost == serial.cost
    # A backtracked step: its trials beyond the first were priced by the workers.
    assert any(record.line_search_trials > 1 for record in serial.history)


def test_a_fresh_process_rebuilds_the_plant_of_a_frame_cost(reach, rng):
    """What a line-search trial does in a worker: unpickle the problem, price a trajectory."""
    from hydroilqr.parallel.pool import WorkerPool

    problem, us0 = reach
    xs = problem.dynamics.rollout(problem.x0, us0 + rng.normal(size=us0.shape))
    with WorkerPool(1, start_method="spawn") as pool:  # nothing inherited: rebuilt from recipes
        remote = pool.executor.submit(problem.cost, xs, us0).result()
        remote_ex = pool.executor.submit(problem.running_cost.expand, xs[:-1], us0).result()
    assert remote == problem.cost(xs, us0)
    np.testing.assert_array_equal(remote_ex.lxx, problem.running_cost.expand(xs[:-1], us0).lxx)


def test_receding_horizon_windows_track_a_moving_frame_target(kinova):
    """Every window reads the target line at its absolute knots (Problem.knot_offset); windows
    that all read it from knot 0 fall ever further behind."""
    from hydroilqr.control.receding import RecedingHorizon
    from hydroilqr.control.windows import RecedingHorizonConfig

    config = RecedingHorizonConfig(window=8, shift=2, resolves=6, max_iterations=4)
    dt, space = kinova.time_step, kinova.state_space
    x0 = np.concatenate([ARM_START, np.zeros(7)])
    start = FramePositionTerm(kinova, EE, np.zeros(3)).residuals(x0[None])[0]
    knots = config.shift * config.resolves + config.window + 1
    line = start + np.outer(np.arange(knots) / knots, [0.0, 0.3, 0.0])  # 1.4 cm per knot along y
    W = np.concatenate([np.zeros(7), 0.1 * np.ones(7)])
    running = CostSum(QuadraticRunningCost(space, kinova.nu, dt * W, dt * 0.01, x0),
                      FramePositionTerm(kinova, EE, line, dt * 100.0, name="track"))
    # The terminal velocity weight keeps each window from ending in a swing the next inherits.
    terminal = TerminalCostSum(QuadraticTerminalCost(space, 10 * W, x0),
                               FramePositionTerm(kinova, EE, line, 100.0, name="track_end"))
    us0 = np.tile(gravity_compensation_input(kinova.plant, x0), (config.window, 1))
    final_errors = []
    for absolute in (True, False):
        def window(k0, x_start, absolute=absolute):
            return Problem(kinova, x_start, config.window, running, terminal,
                           knot_offset=k0 if absolute else 0)

        result = RecedingHorizon(ILQR(SolverOptions(derivative_method="autodiff")), window,
                                 config).run(x0, us0)
        executed = np.arange(len(result.xs))
        final_errors.append(np.linalg.norm(running["track"].residuals(result.xs, executed)[-1]))
    # Measured 0.044 m vs 0.105 m after 12 knots (the target moved 0.17 m).
    assert final_errors[0] < 0.06 and final_errors[1] > 0.09
