"""Playback semantics: at speed s the plan is followed in stretched time by both controllers."""

import numpy as np
import pytest
from systems import DoubleIntegrator

from hydroilqr import DrakeDynamics, DynamicsConfig
from hydroilqr.control.playback import PlaybackConfig, play
from hydroilqr.core.result import SolveResult, SolveStatus
from hydroilqr.derivatives.methods import Differentiator, make_differentiator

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
    for name, flags in (("kp", []), ("exact", ["--mpc-keypoints", "off"]),
                        ("before", ["--mpc-warm-start", "inputs", "--mpc-regularization", "0",
                                    "--mpc-replan-start", "--mpc-retry-rejected"])):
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
    assert (kp["mpc_iterations"], kp["mpc_early_iterations"], kp["mpc_warm_start"],
            kp["mpc_regularization"], kp["mpc_replan_start"]) == (1, 2, "policy", 1.0, False)
    # Replans at knots 10 and 20 of 30: the first in the plan's first half.
    assert kp["replan_iterations"][1] == 1 and len(kp["replan_iterations"]) == 2
    assert len(runs["before"]["replan_iterations"]) == 3  # and one at knot 0
    assert (runs["before"]["mpc_warm_start"], runs["before"]["mpc_regularization"],
            runs["before"]["mpc_replan_start"]) == ("inputs", 0.0, True)
    assert kp["mpc_stop_on_rejection"] and not runs["before"]["mpc_stop_on_rejection"]
    assert kp["setup_seconds"] == 0.0  # one worker: nothing to start
    for bad in ("-1", "nan", "abc"):
        with pytest.raises(SystemExit) as exit_:
            main(["playback", str(plan), "--controller", "mpc", "--mpc-regularization", bad])
        assert exit_.value.code == 2
    assert "--mpc-regularization" in capsys.readouterr().err
    duration = 30 * 0.01  # the cart-pole's horizon at its 10 ms step
    assert kp["real_time_factor"] == pytest.approx(kp["solver_seconds"] / duration)
    # Interpolated Jacobians change the replans, hence where the cart goes.
    assert kp["final_state_discrepancy"] != runs["exact"]["final_state_discrepancy"]


def test_policy_warm_start_replays_the_previous_feedback_law_from_the_state_reached():
    """A replan starting 0.2 m/s too fast: the coasting plan's law u = -KD (v - V) brakes the
    mass (the open-loop inputs are all 0 and keep the error); on the plan both are the plan's."""
    from dataclasses import replace

    from hydroilqr import InputError, Problem, QuadraticRunningCost, QuadraticTerminalCost
    from hydroilqr.control.playback import warm_start

    planning = DrakeDynamics(DoubleIntegrator(2.0), DynamicsConfig(DT))
    plan = coasting_plan(planning)
    space = planning.state_space
    cost = QuadraticRunningCost(space, 1, np.eye(2), np.eye(1), plan.xs[-1])
    shift = 3
    window = Problem(planning, plan.xs[shift], N - shift, cost,
                     QuadraticTerminalCost(space, np.eye(2), plan.xs[-1]))
    assert np.array_equal(warm_start(plan, shift, window, "policy"), plan.us[shift:])
    fast = replace(window, x0=plan.xs[shift] + [0.0, 0.2])
    assert np.array_equal(warm_start(plan, shift, fast, "inputs"), np.zeros((N - shift, 1)))
    us = warm_start(plan, shift, fast, "policy")
    assert us[0, 0] == pytest.approx(-KD * 0.2)  # the plan's gain on the velocity error
    xs = planning.rollout(fast.x0, us)
    assert abs(xs[-1, 1] - V) < 0.2 * 0.1 and np.all(us < 0)  # braked towards V
    with pytest.raises(InputError, match="warm start of 10 knots for a window of 7"):
        warm_start(plan, 0, window)
    with pytest.raises(InputError, match="warm start"):
        warm_start(plan, shift, window, "closed")


def _hinge_plan():
    """A short plan of the contact test system (box on the ground swinging its arm), solved
    only part way so that replans still change it."""
    from systems import hinge_problem, hinge_start

    from hydroilqr import ILQR, SolverOptions

    x0, us0 = hinge_start(9)
    problem = hinge_problem(0, x0, window=9)
    with ILQR(SolverOptions(strategy="single", max_iterations=2)) as solver:
        return problem, solver.solve(problem, us0)


def test_mpc_playback_with_the_previous_settings_is_the_receding_horizon_run():
    """``warm_start="inputs"``, mu 0, a replan at knot 0, replans that iterate on after a
    rejected step: exactly the shrinking-horizon
    receding horizon that mpc playback ran before its own loop (the previous default)."""
    import math
    from dataclasses import replace

    from hydroilqr import ILQR, SolverOptions
    from hydroilqr.control.receding import RecedingHorizon
    from hydroilqr.control.windows import RecedingHorizonConfig

    problem, plan = _hinge_plan()
    fine = problem.dynamics.with_config(time_step=0.005)
    n, every = problem.horizon, 4
    config = PlaybackConfig("mpc", replan_every=every, max_iterations=2, early_iterations=None,
                            warm_start="inputs", replan_regularization=0.0,
                            replan_at_start=True, stop_on_rejection=False)
    with ILQR(SolverOptions(strategy="single")) as solver:
        run = play(plan, fine, config, problem=problem, solver=solver)
        before = RecedingHorizon(
            solver, lambda k0, x: replace(problem, x0=x, horizon=n - k0),
            RecedingHorizonConfig(window=n, shift=every, resolves=math.ceil(n / every),
                                  max_iterations=2, shrinking=True), fine).run(plan.xs[0], plan.us)
    np.testing.assert_array_equal(run.xs, before.xs)
    np.testing.assert_array_equal(run.us, before.us)
    assert run.solver_seconds > 0


def test_mpc_playback_executes_the_plan_itself_until_its_first_replan():
    """Started at the plan's x_0, the plan is the first replan's solution: its own policy runs
    the first knots (a replan there, ``replan_at_start``, changes them; so does a start off the
    plan, which is replanned)."""
    from hydroilqr import ILQR, SolverOptions
    from hydroilqr.control.receding import execute

    problem, plan = _hinge_plan()
    fine = problem.dynamics.with_config(time_step=0.005)
    every = 4
    own, _ = execute(fine, plan, every)
    runs = {}
    with ILQR(SolverOptions(strategy="single")) as solver:
        for name, start, kwargs in (("default", None, {}),
                                    ("replan", None, {"replan_at_start": True}),
                                    ("off", plan.xs[0] + 1e-3 * np.eye(plan.xs.shape[1])[7],
                                     {})):
            config = PlaybackConfig("mpc", replan_every=every, **kwargs)
            runs[name] = play(plan, fine, config, start, problem=problem, solver=solver)
    np.testing.assert_array_equal(runs["default"].xs[1 : every + 1], own)
    for name in ("replan", "off"):
        assert not np.allclose(runs[name].xs[1 : every + 1], own, rtol=0, atol=1e-9), name


def test_mpc_replan_settings_are_checked():
    from hydroilqr import InputError

    config = PlaybackConfig("mpc")
    assert (config.warm_start, config.max_iterations, config.early_iterations,
            config.replan_regularization, config.replan_at_start) == ("policy", 3, 2, 1.0, False)
    for kwargs, message in (({"warm_start": "open"}, "warm start"),
                            ({"early_iterations": 0}, "early_iterations"),
                            ({"replan_regularization": -1.0}, "replan_regularization"),
                            ({"replan_regularization": float("nan")}, "replan_regularization"),
                            ({"replan_regularization": True}, "replan_regularization"),
                            ({"replan_budget": 0.0}, "replan_budget"),
                            ({"replan_budget": float("inf")}, "replan_budget")):
        with pytest.raises(InputError, match=message):
            PlaybackConfig("mpc", **kwargs)


def test_carried_jacobians_are_the_previous_replans_where_the_warm_start_follows_it():
    """On the planning model the policy warm start repeats the previous replan's trajectory
    from its knot ``shift`` on, so the carried linearization (exact Jacobians, no keypoints) is
    the one the replan would compute: the run is the same bit for bit, with knots carried."""
    from hydroilqr import ILQR, SolverOptions
    from hydroilqr.control.playback import CarriedJacobians
    from hydroilqr.derivatives.methods import make_differentiator

    problem, plan = _hinge_plan()
    runs = {}
    with ILQR(SolverOptions(strategy="single")) as solver:
        for carry in (False, True):
            config = PlaybackConfig("mpc", replan_every=3, max_iterations=2,
                                    carry_jacobians=carry)
            runs[carry] = play(plan, problem.dynamics, config, problem=problem, solver=solver)
    np.testing.assert_array_equal(runs[True].xs, runs[False].xs)
    np.testing.assert_array_equal(runs[True].us, runs[False].us)
    # Replans at knots 3 and 6 (windows of 6 and 3 knots); the one at 3 follows the plan itself,
    # whose Jacobians nobody computed here.
    assert (runs[False].carried_knots, runs[True].carried_knots) == (0, 3)
    # The wrapper itself: a call on a whole trajectory is remembered, carry(s) serves it shifted
    # once to a trajectory s knots shorter; knot subsets and other lengths are computed.
    dyn = problem.dynamics
    wrapper = CarriedJacobians(make_differentiator("auto"))
    A, B = wrapper.jacobians(dyn, plan.xs, plan.us)
    wrapper.carry(3)
    A3, B3 = wrapper.jacobians(dyn, plan.xs[3:] * 0.0, plan.us[3:])  # not looked at
    assert np.array_equal(A3, A[3:]) and np.array_equal(B3, B[3:]) and wrapper.carried == 6
    again, _ = wrapper.jacobians(dyn, plan.xs[3:], plan.us[3:])
    assert np.allclose(again, A[3:]) and wrapper.carried == 6  # computed: carry() serves once
    wrapper.carry(3)
    other, _ = wrapper.jacobians(dyn, plan.xs[1:], plan.us[1:])  # 8 knots, not the carried 3
    assert other.shape[0] == 8 and wrapper.carried == 6


def test_replans_in_the_first_half_have_their_own_iteration_cap():
    """The hinge plan of 9 knots replanned every 3: the replan at knot 3 (< 9 / 2) is capped at
    ``early_iterations``, the one at knot 6 at ``max_iterations``."""
    from hydroilqr import ILQR, SolverOptions

    problem, plan = _hinge_plan()
    fine = problem.dynamics.with_config(time_step=0.005)
    with ILQR(SolverOptions(strategy="single")) as solver:
        capped = play(plan, fine, PlaybackConfig("mpc", replan_every=3, max_iterations=3,
                                                 early_iterations=1),
                      problem=problem, solver=solver)
        same = play(plan, fine, PlaybackConfig("mpc", replan_every=3, max_iterations=3,
                                               early_iterations=None),
                    problem=problem, solver=solver)
    assert [k0 for k0, _ in capped.replans] == [3, 6]
    assert capped.replans[0][1] == 1 and same.replans[0][1] > 1
    assert not np.array_equal(capped.xs, same.xs)


class _Uphill(Differentiator):
    """The true Jacobians with B negated: the backward pass's steps go the wrong way, so line
    searches fail (the hinge replans' first steps still happen to lower the cost)."""

    def __init__(self) -> None:
        self.inner = make_differentiator("auto")
        self.name = "uphill"

    def knot(self, dynamics, x, u, x_next):
        A, B = self.inner.knot(dynamics, x, u, x_next)
        return A, -B


def test_a_replan_ends_at_its_first_rejected_step_and_keeps_its_trajectory(monkeypatch):
    """A replan of the default stops at its first rejected step; ``stop_on_rejection=False``
    tries again, at more regularization, up to the cap."""
    from hydroilqr import ILQR, SolverOptions
    from hydroilqr.ilqr import solver as solver_module

    problem, plan = _hinge_plan()
    histories = []
    solve = solver_module.ILQR.solve

    def recording(self, *args, **kwargs):
        result = solve(self, *args, **kwargs)
        histories.append([record.accepted for record in result.history])
        return result

    monkeypatch.setattr(solver_module.ILQR, "solve", recording)
    runs = {}
    with ILQR(SolverOptions(strategy="single"), differentiator=_Uphill()) as solver:
        for stop in (True, False):
            histories.clear()
            config = PlaybackConfig("mpc", replan_every=3, max_iterations=3,
                                    early_iterations=None, stop_on_rejection=stop)
            runs[stop] = (play(plan, problem.dynamics, config, problem=problem, solver=solver),
                          list(histories))
    (stopped, stopped_histories), (retried, retried_histories) = runs[True], runs[False]
    # Replans at knots 3 and 6: a lucky first step, then rejections.
    assert stopped_histories == [[True, False], [True, False]]
    assert retried_histories == [[True, False, False], [True, False, False]]
    assert stopped.replans == ((3, 2), (6, 2))
    # A rejected step leaves the trajectory, and on the planning model the executed states are
    # the replans' own whatever their gains.
    np.testing.assert_array_equal(stopped.xs, retried.xs)


def test_mpc_playback_arms_its_workers_before_the_motion():
    """With a pool the workers build the system before the first replan (``setup_seconds``,
    outside the solver seconds) and then take even the last, shortest windows; the run is the
    serial one bit for bit."""
    from hydroilqr import ILQR, SolverOptions

    problem, plan = _hinge_plan()
    fine = problem.dynamics.with_config(time_step=0.005)
    config = PlaybackConfig("mpc", replan_every=3)
    runs = {}
    for workers in (1, 2):
        with ILQR(SolverOptions(strategy="single", workers=workers, pool_min_work=0)) as solver:
            runs[workers] = play(plan, fine, config, problem=problem, solver=solver)
    np.testing.assert_array_equal(runs[2].xs, runs[1].xs)
    np.testing.assert_array_equal(runs[2].us, runs[1].us)
    assert runs[1].setup_seconds == 0.0 < runs[2].setup_seconds
