"""Every derivative method against an independent central-difference reference."""

from types import SimpleNamespace

import numpy as np
import pytest
from systems import FloatingBodyOnGround

from hydroilqr import DrakeDynamics, DynamicsConfig, make_differentiator
from hydroilqr.core.state import quat_exp
from hydroilqr.derivatives.methods import Differentiator
from hydroilqr.tasks.cart_pole_wall import CartPoleWallBuilder, make_problem

# (method, relative tolerance on the Jacobian's max entry). Forward differences carry an O(h)
# error that is large in stiff contact. On the floating body, Drake's autodiff through the contact
# solve differs from the converged (step-size independent) central difference by up to ~1e-3 at
# some states, in all three contact approximations, so it gets the same looser bound there.
METHODS = [("autodiff", 1e-5), ("central", 1e-5), ("forward", 2e-3)]
FLOATING_METHODS = [("autodiff", 3e-3), ("central", 1e-5), ("forward", 3e-3)]


def reference_jacobian(dyn, x, u, h=1e-6):
    """Plain central differences in tangent coordinates, written independently of the library."""
    space = dyn.state_space
    x_next = dyn.step(x, u)
    cols = []
    for i in range(dyn.ndx):
        e = np.zeros(dyn.ndx)
        e[i] = h
        plus = space.diff(dyn.step(space.integrate(x, e), u), x_next)
        minus = space.diff(dyn.step(space.integrate(x, -e), u), x_next)
        cols.append((plus - minus) / (2 * h))
    for j in range(dyn.nu):
        e = np.zeros(dyn.nu)
        e[j] = h
        cols.append((space.diff(dyn.step(x, u + e), x_next)
                     - space.diff(dyn.step(x, u - e), x_next)) / (2 * h))
    J = np.column_stack(cols)
    return J[:, : dyn.ndx], J[:, dyn.ndx :]


def in_contact(dyn, x, u) -> bool:
    return dyn.contact_results(x, u).num_hydroelastic_contacts() > 0


@pytest.fixture(scope="module")
def cart_pole():
    return DrakeDynamics(CartPoleWallBuilder(modulus=2e6), DynamicsConfig(0.01))


@pytest.fixture(scope="module")
def floating():
    return DrakeDynamics(FloatingBodyOnGround(), DynamicsConfig(0.01))


def cart_pole_state(rng, contact: bool) -> np.ndarray:
    cart = rng.uniform(-0.1, 0.1)
    if contact:
        tip_x = -0.40 - rng.uniform(0.006, 0.02)  # sphere passes the wall face at x = -0.45
        theta = np.pi + np.arcsin((cart - tip_x) / 0.5)
    else:
        theta = np.pi + rng.uniform(-0.3, 0.2)
    return np.array([cart, theta, rng.normal(0, 0.3), rng.normal(0, 0.5)])


def floating_state(rng, dyn, contact: bool) -> np.ndarray:
    x = np.zeros(dyn.nx)
    quat = quat_exp(rng.normal(0.0, 0.15, size=3))
    x[:4] = quat
    w, v = quat[0], quat[1:]
    R = (w * w - v @ v) * np.eye(3) + 2 * np.outer(v, v) + 2 * w * np.array(
        [[0, -v[2], v[1]], [v[2], 0, -v[0]], [-v[1], v[0], 0]])
    corners = np.array([[sx * 0.15, sy * 0.1, sz * 0.05] for sx in (-1, 1) for sy in (-1, 1)
                        for sz in (-1, 1)])
    lowest = np.min(corners @ R.T, axis=0)[2]
    depth = rng.uniform(0.001, 0.003) if contact else -0.05
    x[4:7] = [rng.normal(0, 0.1), rng.normal(0, 0.1), -lowest - depth]
    x[7] = rng.uniform(-1, 1)  # hinge angle
    x[8:] = rng.normal(0, 0.1, size=dyn.state_space.nv)
    return x


@pytest.mark.parametrize("contact", [True, False], ids=["contact", "free"])
@pytest.mark.parametrize(("method", "rtol"), METHODS)
def test_cart_pole_jacobians(cart_pole, rng, method, rtol, contact):
    diff = make_differentiator(method)
    for _ in range(3):
        x, u = cart_pole_state(rng, contact), rng.normal(0, 5, size=1)
        assert in_contact(cart_pole, x, u) == contact
        A_ref, B_ref = reference_jacobian(cart_pole, x, u)
        A, B = diff.knot(cart_pole, x, u, cart_pole.step(x, u))
        scale = max(np.abs(A_ref).max(), 1.0)
        assert np.abs(A - A_ref).max() <= rtol * scale
        assert np.abs(B - B_ref).max() <= rtol * max(np.abs(B_ref).max(), 1e-3)


@pytest.mark.parametrize("contact", [True, False], ids=["contact", "free"])
@pytest.mark.parametrize(("method", "rtol"), FLOATING_METHODS)
def test_floating_base_jacobians(floating, rng, method, rtol, contact):
    assert floating.ndx == 14 and floating.nx == 15
    diff = make_differentiator(method)
    for _ in range(2):
        x, u = floating_state(rng, floating, contact), rng.normal(0, 0.5, size=1)
        assert in_contact(floating, x, u) == contact
        A_ref, B_ref = reference_jacobian(floating, x, u)
        A, B = diff.knot(floating, x, u, floating.step(x, u))
        scale = max(np.abs(A_ref).max(), 1.0)
        assert np.abs(A - A_ref).max() <= rtol * scale
        assert np.abs(B - B_ref).max() <= rtol * max(np.abs(B_ref).max(), 1e-3)


def test_trajectory_jacobians_select_knots(cart_pole):
    us = np.zeros((6, 1))
    xs = cart_pole.rollout(np.array([0.0, np.pi + 0.5, 0.0, 0.0]), us)
    diff = make_differentiator("forward")
    A_all, B_all = diff.jacobians(cart_pole, xs, us)
    A_sel, B_sel = diff.jacobians(cart_pole, xs, us, knots=[1, 4])
    assert A_all.shape == (6, 4, 4) and B_all.shape == (6, 4, 1)
    assert np.array_equal(A_sel, A_all[[1, 4]]) and np.array_equal(B_sel, B_all[[1, 4]])


def test_keypoints_exact_at_keypoints_and_interpolated_between(cart_pole):
    from hydroilqr.derivatives.keypoints import KeypointDifferentiator

    us = np.sin(np.arange(30))[:, None] * 20
    xs = cart_pole.rollout(np.array([0.0, np.pi + 0.6, 0.0, 0.0]), us)
    exact = make_differentiator("central")
    A, B = exact.jacobians(cart_pole, xs, us)
    fixed = KeypointDifferentiator(exact, interval=4)
    Ak, Bk = fixed.jacobians(cart_pole, xs, us)
    keys = fixed.last_keypoints
    assert list(keys) == [0, 4, 8, 12, 16, 20, 24, 28, 29]
    assert np.array_equal(Ak[keys], A[keys]) and np.array_equal(Bk[keys], B[keys])
    assert np.allclose(Ak[2], 0.5 * (A[0] + A[4]))  # linear in between
    adaptive = KeypointDifferentiator(exact, interval=8, adaptive=True, tolerance=0.05)
    Aa, _ = adaptive.jacobians(cart_pole, xs, us)
    assert len(adaptive.last_keypoints) > len(range(0, 30, 8)) + 1  # it refined somewhere
    assert np.array_equal(Aa[adaptive.last_keypoints], A[adaptive.last_keypoints])
    # Refinement only makes interpolation better than the fixed grid it started from.
    coarse = KeypointDifferentiator(exact, interval=8).jacobians(cart_pole, xs, us)[0]
    assert np.abs(Aa - A).max() <= np.abs(coarse - A).max()


class _KnotFunction(Differentiator):
    """Jacobians A_k = B_k = f(k) I known in closed form; records every call's knots."""

    name = "fake"

    def __init__(self, f) -> None:
        self.f = f
        self.calls: list[list[int]] = []

    def knot(self, dynamics, x, u, x_next):
        raise NotImplementedError("called with knots only")

    def jacobians(self, dynamics, xs, us, knots=None):
        knots = np.arange(us.shape[0]) if knots is None else np.asarray(knots)
        self.calls.append([int(k) for k in knots])
        values = np.array([self.f(k) for k in knots])[:, None, None]
        return values * np.ones((1, 2, 2)), values * np.ones((1, 2, 1))


FAKE = SimpleNamespace(ndx=2, nu=1)  # all a KeypointDifferentiator asks of the dynamics


def _adaptive(f, n=17, interval=8, tolerance=0.05):
    from hydroilqr.derivatives.keypoints import KeypointDifferentiator

    inner = _KnotFunction(f)
    keypoints = KeypointDifferentiator(inner, interval=interval, adaptive=True,
                                       tolerance=tolerance)
    A, _ = keypoints.jacobians(FAKE, np.zeros((n + 1, 2)), np.zeros((n, 1)))
    return keypoints, inner, A[:, 0, 0]


def test_adaptive_keypoints_check_the_midpoint_against_the_interpolation():
    """A bump between keypoints whose ends agree (a brief contact) is found and computed."""
    def bump(k):
        return 1.0 + 10.0 * np.exp(-((k - 4.0) ** 2))

    keypoints, _, A = _adaptive(bump)
    assert 4 in keypoints.last_keypoints and A[4] == bump(4)
    exact = np.array([bump(k) for k in range(17)])
    assert np.abs(A - exact).max() <= 0.05 * exact.max()
    # The flat second segment passes its one check: nothing computed there but its midpoint.
    assert [k for k in keypoints.last_keypoints if k > 8] == [12, 16]


def test_adaptive_keypoints_keep_a_steep_change_that_interpolates_exactly():
    """A linear ramp: every midpoint lies on the interpolation, so one round suffices."""
    keypoints, inner, A = _adaptive(lambda k: 1.0 + 3.0 * k)
    assert list(keypoints.last_keypoints) == [0, 4, 8, 12, 16]
    assert inner.calls == [[0, 4, 8, 12, 16]]  # keypoints and midpoints in one call
    assert np.allclose(A, 1.0 + 3.0 * np.arange(17))


def test_interval_keypoints_are_every_interval_and_the_last():
    from hydroilqr.derivatives.keypoints import KeypointDifferentiator

    inner = _KnotFunction(lambda k: float(k * k))
    A, _ = KeypointDifferentiator(inner, interval=5).jacobians(FAKE, np.zeros((13, 2)),
                                                               np.zeros((12, 1)))
    assert inner.calls == [[0, 5, 10, 11]]
    assert A[2, 0, 0] == pytest.approx(0.6 * 0 + 0.4 * 25)


def test_keypoints_off_computes_every_knot_exactly():
    from hydroilqr import ILQR, SolverOptions

    problem = make_problem(horizon=12)
    for mode, computed in (("off", 12), ("interval", 4)):  # interval 5: knots 0, 5, 10, 11
        counting = _Counting(make_differentiator("central"))
        options = SolverOptions(max_iterations=1, keypoints=mode, final_policy=False,
                                strategy="single")
        ILQR(options, differentiator=counting).solve(problem)
        assert counting.knots == computed, mode


class _Counting(Differentiator):
    """Counts the knots whose Jacobians ``inner`` computes."""

    def __init__(self, inner: Differentiator) -> None:
        self.inner, self.name, self.knots = inner, inner.name, 0

    def knot(self, dynamics, x, u, x_next):
        self.knots += 1
        return self.inner.knot(dynamics, x, u, x_next)


def test_auto_chooses_by_system_size_not_by_timing(cart_pole, floating, monkeypatch):
    import time as time_module

    from hydroilqr.derivatives.methods import AUTODIFF_FROM_PARTIALS, AutoSelect

    # A clock that would make any timing-based choice flip: autodiff looks free, forward costly.
    ticks = iter(range(0, 10**9, 10**6))
    monkeypatch.setattr(time_module, "perf_counter", lambda: next(ticks))
    x, u = np.array([0.0, np.pi + 0.3, 0.0, 0.0]), np.zeros(1)
    xs, us = np.stack([x, cart_pole.step(x, u)]), u[None]
    small = AutoSelect()
    A, B = small.jacobians(cart_pole, xs, us)
    assert cart_pole.ndx + cart_pole.nu < AUTODIFF_FROM_PARTIALS
    assert small.chosen.name == "forward"
    expected = make_differentiator("forward").jacobians(cart_pole, xs, us)
    np.testing.assert_array_equal(A, expected[0])
    np.testing.assert_array_equal(B, expected[1])
    # The floating body (12 partials) is above the threshold; one above its size switches it.
    assert AutoSelect().choose(floating).name == "autodiff"
    assert AutoSelect(autodiff_from=floating.ndx + floating.nu).choose(floating).name == "autodiff"
    assert AutoSelect(autodiff_from=floating.ndx + floating.nu + 1).choose(
        floating).name == "forward"



def _small_problem(builder, x0):
    from hydroilqr import Problem, QuadraticRunningCost, QuadraticTerminalCost

    dyn = DrakeDynamics(builder, DynamicsConfig(0.01))
    space, x0 = dyn.state_space, np.asarray(x0, dtype=float)
    return Problem(dyn, x0, 4, QuadraticRunningCost(space, dyn.nu, np.eye(dyn.ndx), 0.01, x0),
                   QuadraticTerminalCost(space, 10 * np.eye(dyn.ndx), x0), u_lower=-np.inf,
                   u_upper=np.inf)


def test_auto_chooses_again_when_one_solver_is_reused_on_another_system():
    # Issue 24, bug 9: the choice was made on the first system and kept for every later one.
    from systems import DoubleIntegrator

    from hydroilqr import ILQR, SolverOptions
    from hydroilqr.derivatives.methods import AUTODIFF_FROM_PARTIALS

    small = _small_problem(DoubleIntegrator(), [0.1, 0.0])  # 3 partials
    box = [1, 0, 0, 0, 0, 0, 0.06, 0, 0, 0, 0, 0, 0, 0, 0]  # resting on the ground
    large = _small_problem(FloatingBodyOnGround(), box)  # 12 + 1 partials
    assert small.dynamics.ndx + small.nu < AUTODIFF_FROM_PARTIALS <= large.dynamics.ndx + large.nu
    solver = ILQR(SolverOptions(strategy="single", max_iterations=2))
    methods = [solver.solve(p).derivative_method for p in (small, large, small)]
    assert methods == ["forward (auto)", "autodiff (auto)", "forward (auto)"]
    fresh = ILQR(SolverOptions(strategy="single", max_iterations=2)).solve(large)
    reused = solver.solve(large)
    assert np.array_equal(fresh.us, reused.us) and fresh.cost == reused.cost


def test_known_steps_repeat_a_rollout_and_simulate_only_what_is_new(monkeypatch):
    """A rollout through a plan's steps (a shifted warm start) gives the bits of a fresh rollout
    and simulates only the steps that leave the plan; on another system it simulates them all."""
    from hydroilqr.derivatives.reuse import KnownSteps

    dyn = DrakeDynamics(FloatingBodyOnGround(), DynamicsConfig(0.01))
    rng = np.random.default_rng(3)
    us = rng.uniform(-1.0, 1.0, (8, dyn.nu))
    xs = dyn.rollout(dyn.default_state(), us)
    known = KnownSteps(dyn, xs, us)
    shifted = np.concatenate([us[2:], us[-1:], us[-1:]])  # the warm start after 2 steps
    fresh = dyn.rollout(xs[2], shifted)
    calls = []
    step = dyn.step
    monkeypatch.setattr(dyn, "step", lambda x, u: calls.append(1) or step(x, u))
    again = known.rollout(dyn, xs[2], shifted)
    np.testing.assert_array_equal(again, fresh)
    assert (len(calls), known.reused, known.simulated) == (2, 6, 2)
    other = DrakeDynamics(FloatingBodyOnGround(), DynamicsConfig(0.005))
    assert not np.array_equal(known.rollout(other, xs[2], shifted)[1], fresh[1])
