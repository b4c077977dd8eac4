"""Gait metrics on synthetic footfall patterns (no simulation): trot, pace, bound, pronk."""

import numpy as np
import pytest

from hydroilqr import InputError
from hydroilqr.tasks.mini_cheetah.gait import (
    TROT_CRITERION,
    contact_point_velocity,
    gait_metrics,
    longest_flight,
    pair_correlations,
    stride_frequency,
    trot_like,
)
from hydroilqr.tasks.mini_cheetah.task import MiniCheetahParams, trot_foot_heights

DT = 0.005
STEPS = 400  # 2 s


def pattern(fl, fr, hl, hr, period=40, duty=0.5, steps=STEPS):
    """(steps, 4) contacts: foot i is down for the first ``duty`` of its cycle, offset by its
    phase (a fraction of ``period``)."""
    t = np.arange(steps)
    phases = np.array([fl, fr, hl, hr])
    cycle = ((t[:, None] / period) - phases[None, :]) % 1.0
    return cycle < duty


def test_trot_pace_bound_pronk_are_told_apart():
    trot = gait_metrics(pattern(0, 0.5, 0.5, 0), DT)
    pace = gait_metrics(pattern(0, 0.5, 0, 0.5), DT)
    bound = gait_metrics(pattern(0, 0, 0.5, 0.5), DT)
    pronk = gait_metrics(pattern(0, 0, 0, 0, duty=0.6), DT)
    assert trot["trot_like"] and not pace["trot_like"] and not bound["trot_like"]
    assert not pronk["trot_like"]
    assert trot["correlation_diagonal"] == pytest.approx(1.0)
    assert trot["correlation_lateral"] == pytest.approx(-1.0)
    assert trot["correlation_front_back"] == pytest.approx(-1.0)
    assert pace["correlation_front_back"] == pytest.approx(1.0)
    assert pace["correlation_diagonal"] == pytest.approx(-1.0)
    assert bound["correlation_lateral"] == pytest.approx(1.0)
    assert bound["correlation_diagonal"] == pytest.approx(-1.0)
    assert pronk["correlation_diagonal"] == pytest.approx(1.0)
    assert pronk["correlation_lateral"] == pytest.approx(1.0)
    # A trot has no flight at duty 0.5; a pronk flies 40 % of each 0.2 s cycle.
    assert trot["longest_flight_s"] == 0.0
    assert pronk["longest_flight_s"] == pytest.approx(16 * DT)
    assert trot["trot_criterion"] == TROT_CRITERION


def test_standing_has_no_correlations_and_is_not_a_trot():
    stand = gait_metrics(np.ones((100, 4), dtype=bool), DT)
    assert np.isnan(stand["correlation_diagonal"]) and not stand["trot_like"]
    assert stand["duty_factor"] == {"fl": 1.0, "fr": 1.0, "hl": 1.0, "hr": 1.0}
    assert stand["stride_frequency_mean_hz"] == 0.0
    assert stand["longest_flight_s"] == 0.0


def test_duty_factor_and_stride_frequency():
    walk = pattern(0, 0.5, 0.25, 0.75, period=40, duty=0.75)  # a walk: one foot up at a time
    metrics = gait_metrics(walk, DT)
    assert all(d == pytest.approx(0.75) for d in metrics["duty_factor"].values())
    # Period 40 steps of 5 ms: 5 Hz, for every foot.
    assert all(f == pytest.approx(5.0) for f in stride_frequency(walk, DT).values())
    assert metrics["stride_frequency_mean_hz"] == pytest.approx(5.0)
    assert not metrics["trot_like"]


def test_trot_like_follows_its_stated_criterion():
    # A trot whose feet are on the ground 90 % of the time fails the duty-factor range.
    assert not gait_metrics(pattern(0, 0.5, 0.5, 0, duty=0.9), DT)["trot_like"]
    duty = {"fl": 0.5, "fr": 0.5, "hl": 0.5, "hr": 0.5}
    assert trot_like({"diagonal": 0.5, "lateral": 0.25, "front_back": 0.0}, duty)
    # Diagonal above 0.3 but within the 0.2 margin of lateral: not a trot.
    assert not trot_like({"diagonal": 0.5, "lateral": 0.35, "front_back": 0.0}, duty)
    assert not trot_like({"diagonal": 0.29, "lateral": -0.5, "front_back": -0.5}, duty)
    # The measured default run: diagonal 0.31, lateral 0.38, front/back 0.42.
    assert not trot_like({"diagonal": 0.31, "lateral": 0.38, "front_back": 0.42}, duty)


def test_longest_flight_counts_only_all_feet_off():
    contacts = np.ones((60, 4), dtype=bool)
    contacts[10:20, :2] = False   # front feet up: not a flight
    contacts[30:37] = False       # 7 steps all off
    contacts[40:43] = False
    assert longest_flight(contacts, DT) == pytest.approx(7 * DT)


def test_pair_correlations_leave_out_a_foot_that_never_changes():
    contacts = pattern(0, 0.5, 0.5, 0)
    contacts[:, 0] = True  # fl always down: fl-hr drops out, fr-hl remains
    assert pair_correlations(contacts)["diagonal"] == pytest.approx(1.0)


def test_bad_contact_arrays_are_refused():
    with pytest.raises(InputError, match="contacts must be"):
        gait_metrics(np.ones((10, 3), dtype=bool), DT)
    with pytest.raises(InputError, match="contacts must be"):
        gait_metrics(np.ones((0, 4), dtype=bool), DT)


def test_contact_point_of_a_rolling_sphere_does_not_move():
    r = 0.0175
    omega = np.array([0.0, 10.0, 0.0])        # rolling forward about y
    v_centre = np.array([10.0 * r, 0.0, 0.0])  # v = omega r: no slip
    assert np.allclose(contact_point_velocity(v_centre, omega, r), 0.0)
    # Sliding without rotation: the contact point moves with the centre.
    assert np.allclose(contact_point_velocity(v_centre, np.zeros(3), r), v_centre)
    # Batched (n, 3).
    both = contact_point_velocity(np.stack([v_centre] * 2), np.stack([omega, -omega]), r)
    assert np.allclose(both, [[0, 0, 0], [2 * v_centre[0], 0, 0]])


def test_ramped_target_is_continuous_and_reaches_v_des():
    params = MiniCheetahParams(v_des=1.0, ramp_time=0.4)  # knots of 5 ms: the ramp is 80
    assert params.target_velocity(0) == 0.0
    assert params.target_velocity(40) == pytest.approx(0.5)
    assert params.target_velocity(80) == params.target_velocity(200) == 1.0
    # Position is the integral of the speed: continuous at the ramp's end, then v_des t - 0.2.
    assert params.target_distance(79) == pytest.approx(0.5 * 0.395**2 / 0.4)
    assert params.target_distance(80) == pytest.approx(0.2)
    assert params.target_distance(200) == pytest.approx(0.8)
    plain = MiniCheetahParams(v_des=0.7, ramp_time=0.0)
    assert plain.target_velocity(0) == 0.7
    assert plain.target_distance(37) == 0.7 * 37 * 0.005  # the paper's target, bit for bit
    with pytest.raises(InputError, match="ramp_time"):
        MiniCheetahParams(ramp_time=-0.1)


def test_trot_prior_clock_is_a_trot():
    params = MiniCheetahParams(trot_period=0.2, swing_height=0.05)  # 40 knots per stride
    heights = trot_foot_heights(params, np.arange(400))
    r = heights.min()
    assert r == pytest.approx(0.0175) and heights.max() == pytest.approx(r + 0.05, abs=1e-3)
    stance = heights < r + 1e-9
    metrics = gait_metrics(stance, DT)
    assert metrics["trot_like"] and metrics["correlation_diagonal"] == pytest.approx(1.0)
    assert metrics["stride_frequency_mean_hz"] == pytest.approx(5.0)
    # Swing peaks a quarter period into each foot's cycle: fl at knot 10, fr at knot 30.
    assert heights[10, 0] == pytest.approx(r + 0.05) and heights[30, 1] == pytest.approx(r + 0.05)
    with pytest.raises(InputError, match="trot_period"):
        MiniCheetahParams(trot_period=0.0)


def test_results_from_before_the_ramp_rebuild_with_the_step_target():
    from dataclasses import asdict

    from hydroilqr.tasks.mini_cheetah.task import params_from_dict

    old = asdict(MiniCheetahParams())
    del old["ramp_time"], old["trot_prior"], old["trot_period"], old["swing_height"]
    assert params_from_dict(old).ramp_time == 0.0 and params_from_dict(old).trot_prior == 0.0
    assert MiniCheetahParams().ramp_time == 0.4
    assert params_from_dict(asdict(MiniCheetahParams(ramp_time=0.3))).ramp_time == 0.3
