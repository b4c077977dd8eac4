"""Tangent-space maps of states with quaternions, against numerical derivatives."""

import numpy as np
import pytest

from hydroilqr.core.state import StateSpace, quat_exp, quat_log

SPACE = StateSpace(nq=8, nv=7, quaternion_starts=(0,), rotation_starts=(0,))


def random_state(rng):
    x = rng.normal(size=SPACE.nx)
    x[:4] /= np.linalg.norm(x[:4])
    return x


def test_exp_log_round_trip(rng):
    for _ in range(20):
        theta = rng.normal(size=3) * rng.uniform(0.0, 1.0)
        assert np.allclose(quat_log(quat_exp(theta)), theta, atol=1e-12)
    assert np.allclose(quat_log(quat_exp(np.zeros(3))), 0.0)


def test_integrate_diff_inverse(rng):
    for _ in range(20):
        x = random_state(rng)
        dx = rng.normal(size=SPACE.ndx) * 0.3
        y = SPACE.integrate(x, dx)
        assert abs(np.linalg.norm(y[:4]) - 1.0) < 1e-12
        assert np.allclose(SPACE.diff(y, x), dx, atol=1e-10)


def test_diff_is_batched(rng):
    xs = np.stack([random_state(rng) for _ in range(5)])
    ref = random_state(rng)
    batched = SPACE.diff(xs, ref)
    assert np.allclose(batched, np.stack([SPACE.diff(x, ref) for x in xs]))


@pytest.mark.parametrize("h", [1e-6])
def test_maps_match_numerical_derivatives(rng, h):
    x, ref = random_state(rng), random_state(rng)
    eye = np.eye(SPACE.ndx)
    basis = np.column_stack(
        [(SPACE.integrate(x, h * e) - SPACE.integrate(x, -h * e)) / (2 * h) for e in eye]
    )
    assert np.allclose(SPACE.tangent_basis(x), basis, atol=1e-8)
    jac = np.column_stack(
        [(SPACE.diff(SPACE.integrate(x, h * e), ref) - SPACE.diff(SPACE.integrate(x, -h * e), ref))
         / (2 * h) for e in eye]
    )
    assert np.allclose(SPACE.diff_jacobian(x, ref), jac, atol=1e-7)
    raw = x.copy()
    raw[:4] *= 1.3  # Drake's step returns slightly non-unit quaternions
    proj = np.column_stack(
        [(SPACE.diff(SPACE.normalize(raw + h * e), SPACE.normalize(raw))
          - SPACE.diff(SPACE.normalize(raw - h * e), SPACE.normalize(raw))) / (2 * h)
         for e in np.eye(SPACE.nx)]
    )
    assert np.allclose(SPACE.tangent_projection(raw), proj, atol=1e-7)


def test_euclidean_space_is_plain_arithmetic(rng):
    space = StateSpace(nq=2, nv=2)
    x, y = rng.normal(size=4), rng.normal(size=4)
    assert space.ndx == space.nx == 4
    assert np.array_equal(space.diff(x, y), x - y)
    assert np.array_equal(space.integrate(x, y), x + y)


def test_normalizing_twice_gives_the_bits_of_once(rng):
    """A normalized state is a fixed point: a plan's knot handed to the next receding-horizon
    window (whose problem normalizes its start) keeps its bits, so the window's rollout repeats
    the plan's knots exactly (dividing by the computed norm again changed the last bits of
    about a third of these)."""
    space = StateSpace(nq=7, nv=6, quaternion_starts=(0,), rotation_starts=(0,))
    raw = rng.normal(size=(200, 13))
    once = space.normalize(raw)
    np.testing.assert_allclose(np.linalg.norm(once[:, :4], axis=1), 1.0, rtol=0, atol=1e-15)
    assert np.array_equal(space.normalize(once), once)
    near = once.copy()
    near[:, :4] *= 1.0 + 1e-9  # not unit: scaled back
    np.testing.assert_allclose(space.normalize(near)[:, :4], once[:, :4], rtol=0, atol=1e-15)
    assert not np.array_equal(space.normalize(near), near)
