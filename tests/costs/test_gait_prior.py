"""The gait-clock prior: reference heights of the named patterns, and its [mpc.gait] table."""

import numpy as np
import pytest

from hydroilqr.core.errors import InputError
from hydroilqr.costs.gait import GAIT_PATTERNS, GaitClock
from hydroilqr.tasks.spec.mpc import mpc_from_spec, ramped

T = 0.3


def swinging(pattern: str, n: int = 600) -> np.ndarray:
    """(n, 4) feet in swing over two periods."""
    return GaitClock.pattern(pattern, T, 0.05).in_swing(np.linspace(0, 2 * T, n, endpoint=False))


def test_each_pattern_moves_its_pairs_together():
    fl, fr, hl, hr = range(4)
    trot, pace, bound = swinging("trot"), swinging("pace"), swinging("bound")
    assert np.array_equal(trot[:, fl], trot[:, hr]) and np.array_equal(trot[:, fr], trot[:, hl])
    assert np.array_equal(trot[:, fl], ~trot[:, fr])
    assert np.array_equal(pace[:, fl], pace[:, hl]) and np.array_equal(pace[:, fl], ~pace[:, fr])
    assert np.array_equal(bound[:, fl], bound[:, fr]) and np.array_equal(bound[:, fl],
                                                                         ~bound[:, hl])
    # A walk lifts one foot at a time: three feet always down, each swinging a quarter.
    walk = swinging("walk")
    assert walk.sum(axis=1).max() == 1 and np.allclose(walk.mean(axis=0), 0.25)


def test_the_lift_is_a_half_sine_in_swing_and_zero_in_stance():
    clock = GaitClock.pattern("trot", T, 0.05)
    t = np.linspace(0, 2 * T, 601)
    lift = clock.lift(t)
    swing = clock.in_swing(t)
    assert np.all(lift[~swing] == 0) and np.all(lift[swing] >= 0)
    # Front-left (phase 0) peaks at a quarter period, mid-swing, at the swing height.
    assert lift[np.argmin(np.abs(t - T / 4)), 0] == pytest.approx(0.05)
    assert lift.max() == pytest.approx(0.05)
    offsets = GaitClock.pattern([0.0, 0.25, 0.5], T, 0.02)
    assert offsets.phases == (0.0, 0.25, 0.5) and offsets.swing_fraction == 0.5


@pytest.mark.parametrize(("args", "word"), [
    (("gallop", T, 0.05), "gallop"),
    (("trot", 0.0, 0.05), "period"),
    (("trot", T, -0.01), "swing_height"),
    (([0.0, float("nan")], T, 0.05), "phases"),
])
def test_bad_clocks_are_errors(args, word):
    with pytest.raises(InputError, match=word):
        GaitClock.pattern(*args)


def test_the_mpc_table_and_its_errors():
    spec = mpc_from_spec({"window": 20, "shift": 2, "base_velocity": [0.3, 0, 0.1], "ramp": 0.4,
                          "gait": {"feet": ["a", "b", "c", "d"], "pattern": "pace",
                                   "weight": 10.0}})
    assert (spec.window, spec.shift, spec.resolves, spec.iterations) == (20, 2, 100, 5)
    assert spec.gait.clock.phases == GAIT_PATTERNS["pace"] and spec.gait.weight == 10.0
    for table, word in (({"window": 4, "shift": 5}, "shift"),
                        ({"horizon": 4}, "'horizon'"),
                        ({"base_velocity": [1, 0]}, "base_velocity"),
                        ({"ramp": -1}, "ramp"),
                        ({"gait": {"feet": ["a", "b", "c"]}}, "four feet"),
                        ({"gait": {"feet": ["a", "b"], "pattern": [0.0]}}, "pattern"),
                        ({"gait": {"feet": "a"}}, "feet"),
                        ({"gait": {"feet": ["a"] * 4, "weight": -1}}, "weight")):
        with pytest.raises(InputError, match=word):
            mpc_from_spec(table)


def test_the_ramp_integrates_to_the_target_distance():
    # Speed rises linearly to 1 over the ramp; distance is its integral.
    assert ramped(0.2, 0.4) == (0.5, pytest.approx(0.05))
    assert ramped(1.0, 0.4) == (1.0, pytest.approx(0.8))
    assert ramped(1.0, 0.0) == (1.0, 1.0)
    ts = np.linspace(0, 1.0, 10001)
    speeds = [ramped(t, 0.4)[0] for t in ts]
    assert np.trapezoid(speeds, ts) == pytest.approx(ramped(1.0, 0.4)[1], rel=1e-6)
