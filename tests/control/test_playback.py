"""Playback semantics: at speed s the plan is followed in stretched time by both controllers."""

import numpy as np
import pytest
from systems import DoubleIntegrator

from hydroilqr import DrakeDynamics, DynamicsConfig
from hydroilqr.control.playback import PlaybackConfig, play
from hydroilqr.core.result import SolveResult, SolveStatus

DT, N, V, KD = 0.1, 10, 1.0, 8.0


def coasting_plan(dynamics: DrakeDynamics) -> SolveResult:
    """A mass coasting at V (no input) with velocity feedback only: u = -KD (v - v_bar)."""
    ks = np.arange(N + 1)
    xs = np.column_stack([V * DT * ks, np.full(N + 1, V)])
    gains = np.tile([[[0.0, KD]]], (N, 1, 1))
    return SolveResult(xs=xs, us=np.zeros((N, 1)), gains=gains, feedforward=np.zeros((N, 1)),
                       cost=0.0, status=SolveStatus.CONVERGED, history=(), solve_time=0.0,
                       state_space=dynamics.state_space, u_lower=dynamics.u_lower,
                       u_upper=dynamics.u_upper, time_step=DT, initial_cost=0.0)


@pytest.mark.parametrize("controller", ["ilqr", "pd"])
def test_half_speed_follows_the_plan_at_half_the_velocity(controller):
    """At speed s the reference is [q_bar(s t); s v_bar(s t)]: a mass started at s V coasts
    exactly along it (no corrective input) and ends where the plan ends, at s V."""
    planning = DrakeDynamics(DoubleIntegrator(2.0), DynamicsConfig(DT))
    plan = coasting_plan(planning)
    fine = planning.with_config(time_step=0.01)
    speed = 0.5
    config = PlaybackConfig(controller, speed, kp=0.0, kd=KD)
    run = play(plan, fine, config, x0=np.array([0.0, speed * V]))
    assert run.times[-1] == pytest.approx(N * DT / speed)
    assert np.max(np.abs(run.us)) < 1e-9  # velocity error zero at every reference update
    assert np.allclose(run.xs[-1], [V * DT * N, speed * V], atol=1e-9)
    assert np.allclose(run.reference[-1], run.xs[-1], atol=1e-9)
    assert np.array_equal(run.reference[:, 0], plan.xs[:, 0])  # positions are the plan's


def test_full_speed_reference_is_the_plan():
    planning = DrakeDynamics(DoubleIntegrator(2.0), DynamicsConfig(DT))
    plan = coasting_plan(planning)
    run = play(plan, planning, PlaybackConfig("ilqr", 1.0))
    assert np.array_equal(run.reference, plan.xs)
    assert np.allclose(run.xs, plan.xs, atol=1e-12)


def test_mpc_settings_are_checked_and_its_real_time_factor_reported():
    from hydroilqr import InputError

    with pytest.raises(InputError, match="mpc feedback"):
        PlaybackConfig("mpc", mpc_feedback="fast")
    with pytest.raises(InputError, match="replan_every"):
        PlaybackConfig("mpc", replan_every=0)
    assert PlaybackConfig("mpc").mpc_feedback == "step"
    planning = DrakeDynamics(DoubleIntegrator(2.0), DynamicsConfig(DT))
    run = play(coasting_plan(planning), planning, PlaybackConfig("ilqr", 1.0))
    assert run.real_time_factor == 0.0  # no solver in the loop


def test_cli_mpc_playback_reports_its_replans(tmp_path, capsys):
    """``playback --controller mpc`` on a short cart-pole plan: the replans' settings and
    real-time factor in playback.json; the keypoints flags reach the replanning solver."""
    import json

    from hydroilqr.cli.app import main

    plan = tmp_path / "plan"
    assert main(["solve", "cart-pole-wall", "--horizon", "30", "--max-iterations", "3",
                 "--workers", "1", "--strategy", "single", "-o", str(plan)]) == 0
    runs = {}
    for name, flags in (("kp", []), ("exact", ["--mpc-keypoints", "off"])):
        out = tmp_path / name
        assert main(["playback", str(plan), "--controller", "mpc", "--mpc-iterations", "1",
                     "--time-step", "0.005", "--workers", "1", "--replan-every", "10", *flags,
                     "-o", str(out)]) == 0
        (runs[name],) = json.loads((out / "playback.json").read_text())["runs"]
    capsys.readouterr()
    kp = runs["kp"]
    assert (kp["mpc_keypoints"], kp["mpc_keypoint_interval"], kp["mpc_feedback"]) == (
        "interval", 2, "step")
    assert kp["replan_every"] == 10 and runs["exact"]["mpc_keypoints"] == "off"
    duration = 30 * 0.01  # the cart-pole's horizon at its 10 ms step
    assert kp["real_time_factor"] == pytest.approx(kp["solver_seconds"] / duration)
    # Interpolated Jacobians change the replans, hence where the cart goes.
    assert kp["final_state_discrepancy"] != runs["exact"]["final_state_discrepancy"]
