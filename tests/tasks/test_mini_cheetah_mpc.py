"""Mini Cheetah in receding horizon: derivatives, warm starts, bit-exact resume, gait metrics."""

import numpy as np
import pytest

from hydroilqr import ILQR, InputError, SolverOptions, make_differentiator
from hydroilqr.control.receding import RecedingHorizon
from hydroilqr.control.windows import Push, RecedingHorizonConfig
from hydroilqr.tasks.mini_cheetah.gait import foot_contacts, gait_metrics, push_metrics
from hydroilqr.tasks.mini_cheetah.task import MiniCheetahParams, MiniCheetahTask

WINDOW = 10
OPTIONS = SolverOptions(derivative_method="forward")
LATERAL = 4  # the floating base's world y velocity in v = (angular, linear, joints)


@pytest.fixture(scope="module")
def task():
    return MiniCheetahTask(MiniCheetahParams(v_des=1.0, window=WINDOW))


def test_model_sizes_and_standing_guess(task):
    dyn = task.dynamics
    assert (dyn.nx, dyn.ndx, dyn.nu) == (37, 36, 12)
    xs = dyn.rollout(task.x0, task.initial_guess())
    assert np.max(np.abs(xs[-1, :19] - task.x0[:19])) < 2e-3  # holds still for 50 ms
    contacts = foot_contacts(dyn, xs, task.initial_guess())
    assert contacts.all()  # all four feet carry it


def test_derivatives_with_feet_in_contact(task, rng):
    dyn = task.dynamics
    x = task.x0.copy()
    x[19:] = rng.normal(0, 0.05, size=18)  # generic velocities
    x[7:19] += rng.normal(0, 0.01, size=12)
    u = task.u_hold + rng.normal(0, 0.2, size=12)
    assert len(dyn.contact_pairs(x, u)) == 4
    x_next = dyn.step(x, u)
    A, B = make_differentiator("autodiff").knot(dyn, x, u, x_next)
    Ac, Bc = make_differentiator("central").knot(dyn, x, u, x_next)
    assert np.abs(A - Ac).max() <= 3e-3 * np.abs(Ac).max()
    assert np.abs(B - Bc).max() <= 3e-3 * np.abs(Bc).max()


def run(task, resolves, checkpoint=None, resume=False, stop_after=None, plant=None, solved=None,
        push=None, iterations=2):
    config = RecedingHorizonConfig(window=WINDOW, shift=2, resolves=resolves,
                                   max_iterations=iterations)

    def on_resolve(stats):
        if solved is not None:
            solved.append(stats.resolve)
        if stop_after is not None and stats.resolve == stop_after:
            raise KeyboardInterrupt  # the run is killed right after this resolve's checkpoint

    driver = RecedingHorizon(ILQR(OPTIONS), task.window_problem, config, plant, push)
    return driver.run(task.x0, task.initial_guess(), checkpoint_dir=checkpoint, resume=resume,
                      on_resolve=on_resolve, identity={"v_des": 1.0})


def test_resume_after_interrupt_is_bit_exact(task, tmp_path):
    full = run(task, 3)
    assert full.xs.shape == (7, 37) and full.us.shape == (6, 12) and len(full.stats) == 3
    with pytest.raises(KeyboardInterrupt):
        run(task, 3, checkpoint=tmp_path, stop_after=0)
    solved = []
    resumed = run(task, 3, checkpoint=tmp_path, resume=True, solved=solved)
    assert solved == [1, 2]  # continued from the checkpoint, not solved again from the start
    assert np.array_equal(resumed.xs, full.xs)
    assert np.array_equal(resumed.us, full.us)
    assert np.array_equal(resumed.gains, full.gains)
    assert [s.cost for s in resumed.stats] == [s.cost for s in full.stats]


def test_execution_on_another_plant(task):
    """The planning model as plant repeats the plan bit for bit; a 1 ms plant closes the loop."""

    plain = run(task, 2)
    same = run(task, 2, plant=task.dynamics)
    assert np.array_equal(same.xs, plain.xs) and np.array_equal(same.us, plain.us)
    fine = run(task, 2, plant=task.dynamics.with_config(time_step=0.001))
    assert fine.xs.shape == plain.xs.shape and not np.array_equal(fine.xs, plain.xs)
    assert np.max(np.abs(fine.xs[-1, 4:7] - plain.xs[-1, 4:7])) < 0.01  # base within 1 cm
    with pytest.raises(InputError, match="divide"):
        run(task, 1, plant=task.dynamics.with_config(time_step=0.003))


def test_feedback_at_every_plant_step_follows_the_plan_more_closely(task):
    """``step`` feedback: the same first command per knot as ``knot`` feedback, a different
    executed path on the 1 ms plant, closer to the plan (the semantics on exact systems are
    in tests/control/test_receding.py)."""
    from hydroilqr.control.receding import execute

    plan = ILQR(OPTIONS).solve(task.window_problem(0, task.x0), task.initial_guess(),
                               max_iterations=1)
    fine = task.dynamics.with_config(time_step=0.001)
    held_xs, held_us = execute(fine, plan, WINDOW, feedback="knot")
    step_xs, step_us = execute(fine, plan, WINDOW, feedback="step")
    np.testing.assert_array_equal(step_us[0], held_us[0])  # both read the plan's x_0
    space = task.dynamics.state_space

    def error(xs):
        return np.abs(space.diff(xs, plan.xs[1:])).max(axis=1)

    assert error(step_xs).max() < error(held_xs).max()
    assert error(step_xs).mean() < error(held_xs).mean()
    same = execute(task.dynamics, plan, 2)  # one plant step per knot: the plan itself
    np.testing.assert_array_equal(same[0], plan.xs[1:3])
    np.testing.assert_array_equal(same[0], execute(task.dynamics, plan, 2, feedback="knot")[0])
    with pytest.raises(InputError, match="feedback"):
        execute(fine, plan, 2, feedback="fast")


def test_resume_refuses_a_different_run(task, tmp_path):
    run(task, 1, checkpoint=tmp_path)
    config = RecedingHorizonConfig(window=WINDOW, shift=2, resolves=1, max_iterations=2)
    driver = RecedingHorizon(ILQR(OPTIONS), task.window_problem, config)
    from hydroilqr import InputError

    with pytest.raises(InputError, match="different identity"):
        driver.run(task.x0, task.initial_guess(), checkpoint_dir=tmp_path, resume=True,
                   identity={"v_des": 0.5})
    pushed = RecedingHorizon(ILQR(OPTIONS), task.window_problem, config,
                             push=Push(0.0, (0.0,) * task.dynamics.state_space.nv))
    with pytest.raises(InputError, match="different push"):
        pushed.run(task.x0, task.initial_guess(), checkpoint_dir=tmp_path, resume=True,
                   identity={"v_des": 1.0})


def test_push_changes_the_executed_state_from_its_knot_on(task):
    """A push acts on the executed system only, at its knot; a zero push changes nothing."""
    nq, nv = task.dynamics.state_space.nq, task.dynamics.state_space.nv
    plain = run(task, 1, iterations=1)
    assert np.array_equal(run(task, 1, push=Push(0.005, (0.0,) * nv), iterations=1).xs,
                          plain.xs)
    dv = np.zeros(nv)
    dv[LATERAL] = 0.5
    pushed = run(task, 1, push=Push(0.005, tuple(dv)), iterations=1)  # at knot 1
    assert np.array_equal(pushed.xs[:2], plain.xs[:2])
    assert abs(plain.xs[2, nq + LATERAL]) < 0.01
    assert 0.3 < pushed.xs[2, nq + LATERAL] <= 0.5  # the shove, a step of ground friction later
    with pytest.raises(InputError, match="push time"):
        Push(-1.0, tuple(dv))


def _trotting_states(task, n, push_knot, lateral):
    """n + 1 states moving at v_des with a lateral velocity that decays after the push."""
    nq = task.dynamics.state_space.nq
    xs = np.tile(task.x0, (n + 1, 1))
    xs[:, nq + 3] = task.params.v_des
    k = np.arange(n + 1)
    xs[:, nq + 4] = np.where(k >= push_knot, lateral * np.exp(-(k - push_knot) / 10.0), 0.0)
    xs[:, 5] = np.cumsum(xs[:, nq + 4]) * task.params.time_step
    phase = (k[:-1] // 20) % 2 == 0
    contacts = np.column_stack([phase, ~phase, ~phase, phase])
    return xs, contacts


def test_push_metrics_on_synthetic_recoveries(task):
    xs, contacts = _trotting_states(task, 200, 50, 0.5)
    good = push_metrics(task, xs, contacts, 0.25, 0.5)
    assert good["recovered"] and good["gait_resumed"] and good["lateral_decayed"]
    assert good["peak_lateral_velocity_after_push"] == pytest.approx(0.5)
    assert good["max_roll_deg_after_push"] == pytest.approx(0.0, abs=1e-9)
    assert good["correlation_diagonal_end"] == pytest.approx(1.0)
    standing = contacts.copy()
    standing[-60:] = True  # all feet down over the last 0.3 s: no gait
    assert not push_metrics(task, xs, standing, 0.25, 0.5)["gait_resumed"]
    drifting = xs.copy()
    drifting[:, 19 + 4] = np.where(np.arange(201) >= 50, 0.4, 0.0)
    assert not push_metrics(task, drifting, contacts, 0.25, 0.5)["lateral_decayed"]
    tipped = xs.copy()
    tipped[100:, :4] = [np.cos(0.5), np.sin(0.5), 0.0, 0.0]  # rolled by 1 rad = 57 deg
    tipped_metrics = push_metrics(task, tipped, contacts, 0.25, 0.5)
    assert tipped_metrics["max_roll_deg_after_push"] == pytest.approx(np.degrees(1.0))
    assert not tipped_metrics["upright_after_push"] and not tipped_metrics["recovered"]
    with pytest.raises(InputError, match="recover in"):
        push_metrics(task, xs, contacts, 0.9, 0.5)


def test_cli_refuses_a_push_it_cannot_score(tmp_path, capsys):
    from hydroilqr.cli.app import main

    common = ("mpc", "mini-cheetah", "--window", "6", "--resolves", "2", "--shift", "2",
              "--no-progress")
    out = tmp_path / "late"
    code = main([*common, "--push", "0.01,0.5", "-o", str(out)])
    err = capsys.readouterr().err
    assert code == 2 and "recover in" in err and len(err.strip().splitlines()) == 1
    assert not out.exists()
    for push in ("0.5", "-1,0.5", "1,nan"):
        with pytest.raises(SystemExit) as exc:  # argparse's own usage error
            main([*common, f"--push={push}", "-o", str(out)])
        err = capsys.readouterr().err
        assert exc.value.code == 2 and "T,VY" in err and len(err.strip().splitlines()) == 1
        assert not out.exists()


def test_warm_start_reaches_the_cold_cost_in_fewer_iterations(task):
    solver = ILQR(SolverOptions(derivative_method="forward", rel_cost_tolerance=1e-3,
                                strategy="single"))
    first = solver.solve(task.window_problem(0, task.x0), task.initial_guess(), max_iterations=30)
    shift = 2
    x_start = first.xs[shift]
    problem = task.window_problem(shift, x_start)
    warm_guess = np.concatenate([first.us[shift:], np.repeat(first.us[-1:], shift, axis=0)])
    # Undamped, as the receding-horizon driver warm-starts (RecedingHorizonConfig.regularization).
    warm = solver.solve(problem, warm_guess, mu0=0.0, max_iterations=30)
    cold = solver.solve(problem, task.initial_guess(), max_iterations=30)
    assert warm.converged and warm.initial_cost < cold.initial_cost and warm.cost <= cold.cost
    # Iterations to the cold solve's final cost (converged runs stop at different costs, so
    # their iteration counts alone do not compare).
    reached = next(r.iteration for r in warm.history if r.cost <= cold.cost)
    assert reached < cold.iterations


def test_gait_metrics_recognise_a_trot():
    t = np.arange(200)
    phase = (t // 20) % 2 == 0
    trot = np.column_stack([phase, ~phase, ~phase, phase])  # fl & hr together, fr & hl together
    metrics = gait_metrics(trot)
    assert metrics["trot_like"]
    assert metrics["correlation_diagonal"] == pytest.approx(1.0)
    assert metrics["correlation_lateral"] == pytest.approx(-1.0)
    pace = np.column_stack([phase, ~phase, phase, ~phase])  # same-side legs together
    assert not gait_metrics(pace)["trot_like"]
    assert gait_metrics(np.ones((50, 4), dtype=bool))["duty_factor"]["fl"] == 1.0


def test_shrinking_windows_share_the_final_knot():
    config = RecedingHorizonConfig(window=12, shift=5, resolves=3, shrinking=True)
    assert [config.horizon(r) for r in range(3)] == [12, 7, 2]
    assert [config.executed(r) for r in range(3)] == [5, 5, 2]
    assert RecedingHorizonConfig(window=12, shift=5, resolves=3).horizon(2) == 12
    with pytest.raises(InputError, match="do not fit"):
        RecedingHorizonConfig(window=10, shift=5, resolves=3, shrinking=True)


def test_ramped_target_starts_at_rest():
    ramped = MiniCheetahTask(MiniCheetahParams(v_des=1.0, window=WINDOW, ramp_time=0.1))
    nq = ramped.dynamics.state_space.nq
    problem = ramped.window_problem(0, ramped.x0)
    assert ramped.nominal(0)[nq + 3] == 0.0 and ramped.nominal(0)[4] == ramped.x0[4]
    assert ramped.nominal(10)[nq + 3] == pytest.approx(0.5)
    assert ramped.nominal(40)[4] == pytest.approx(ramped.x0[4] + 0.15)
    assert problem.horizon == WINDOW


def test_cli_mpc_reports_gait_metrics_by_its_stated_criterion(tmp_path, capsys):
    import json

    from hydroilqr.cli.app import main
    from hydroilqr.tasks.mini_cheetah.gait import TROT_CRITERION, trot_like

    out = tmp_path / "ramp"
    common = ("mpc", "mini-cheetah", "--window", "6", "--resolves", "2", "--shift", "2",
              "--max-iterations", "1", "--derivatives", "forward", "--no-progress")
    assert main([*common, "--ramp", "0.02", "--filmstrip", "3", "-o", str(out)]) == 0
    capsys.readouterr()
    from PIL import Image

    with Image.open(out / "filmstrip.png") as strip:  # three panels side by side
        assert strip.width > 2.5 * strip.height
    assert (out / "gait.png").is_file() and (out / "velocity.png").is_file()
    meta = json.loads((out / "mpc.json").read_text())
    summary = meta["summary"]
    assert meta["params"]["ramp_time"] == 0.02
    assert summary["trot_criterion"] == TROT_CRITERION
    contacts = np.load(out / "mpc.npz")["contacts"]
    recomputed = gait_metrics(contacts, 0.005)
    assert summary["trot_like"] == trot_like(
        {k: recomputed[f"correlation_{k}"] for k in ("diagonal", "lateral", "front_back")},
        recomputed["duty_factor"])
    assert summary["longest_flight_s"] == recomputed["longest_flight_s"]
    assert set(summary["foot_slip_speed"]) == set(summary["foot_centre_speed"]) == {
        "fl", "fr", "hl", "hr"}
    assert {"velocity_error_last_s", "velocity_tracked", "max_vertical_velocity_start",
            "longest_flight_start_s", "stride_frequency_mean_hz"} <= set(summary)
    bad = tmp_path / "bad"
    code = main([*common, "--ramp", "-1", "-o", str(bad)])
    err = capsys.readouterr().err
    assert code == 2 and "ramp_time" in err and len(err.strip().splitlines()) == 1
    assert not bad.exists()


def test_first_window_can_iterate_longer(task):
    config = RecedingHorizonConfig(window=WINDOW, shift=2, resolves=2, max_iterations=1,
                                   first_max_iterations=3)
    assert [config.iterations(r) for r in range(2)] == [3, 1]
    result = RecedingHorizon(ILQR(OPTIONS), task.window_problem, config).run(
        task.x0, task.initial_guess())
    assert result.stats[0].iterations > 1 and result.stats[1].iterations == 1
    assert RecedingHorizonConfig(max_iterations=4).iterations(0) == 4
    with pytest.raises(InputError, match="first_max_iterations"):
        RecedingHorizonConfig(first_max_iterations=0)


def test_trot_prior_prices_the_feet_of_the_clock():
    from hydroilqr.tasks.mini_cheetah.task import trot_foot_heights

    params = MiniCheetahParams(v_des=1.0, window=WINDOW, trot_prior=100.0, trot_period=0.2)
    prior = MiniCheetahTask(params)
    plain = MiniCheetahTask(MiniCheetahParams(v_des=1.0, window=WINDOW))
    problem = prior.window_problem(0, prior.x0)
    names = [t.name for t in problem.running_cost.terms]
    assert names[-4:] == ["fl_trot_prior", "fr_trot_prior", "hl_trot_prior", "hr_trot_prior"]
    xs = prior.dynamics.rollout(prior.x0, prior.initial_guess())
    us = prior.initial_guess()
    extra = problem.cost(xs, us) - plain.window_problem(0, plain.x0).cost(xs, us)
    # Standing feet: the prior prices each foot's height error against the clock.
    plant = prior.dynamics.plant
    context = plant.CreateDefaultContext()
    z = np.empty((WINDOW, 4))
    for k in range(WINDOW):
        plant.SetPositionsAndVelocities(context, xs[k])
        z[k] = [plant.GetFrameByName(f).CalcPoseInWorld(context).translation()[2]
                for f in ("LF_FOOT", "RF_FOOT", "LH_FOOT", "RH_FOOT")]
    ref = trot_foot_heights(params, np.arange(WINDOW))
    assert extra == pytest.approx(0.5 * 0.005 * 100.0 * np.sum((z - ref) ** 2), rel=1e-9)
    assert extra > 0
    # Later windows read the clock at their own absolute knots.
    later = prior.window_problem(7, prior.x0).running_cost.terms[-4]
    assert later.target[0, 2] == pytest.approx(trot_foot_heights(params, np.array([7]))[0, 0])


def test_cli_contact_flags_reach_the_model_and_bad_ones_are_one_line(tmp_path, capsys):
    import json

    from hydroilqr.cli.app import main

    common = ("mpc", "mini-cheetah", "--window", "4", "--resolves", "1", "--shift", "2",
              "--max-iterations", "1", "--derivatives", "forward", "--no-progress")
    out = tmp_path / "grippy"
    assert main([*common, "--friction", "0.9,1.0", "--body-modulus", "2e4", "--foot-mesh",
                 "0.02", "-o", str(out)]) == 0
    capsys.readouterr()
    builder = json.loads((out / "mpc.json").read_text())["params"]["builder"]
    assert (builder["mu_dynamic"], builder["mu_static"]) == (0.9, 1.0)
    assert builder["robot_friction"] == [0.9, 1.0]
    assert (builder["body_modulus"], builder["foot_resolution_hint"]) == (2e4, 0.02)
    for flags, message in ((("--friction", "0.7,0.5"), "friction"),
                           (("--body-modulus", "nan"), "body modulus"),
                           (("--foot-mesh", "-0.01"), "foot resolution hint")):
        bad = tmp_path / "bad"
        code = main([*common, *flags, "-o", str(bad)])
        err = capsys.readouterr().err
        assert code == 2 and message in err and len(err.strip().splitlines()) == 1
        assert not bad.exists()
    with pytest.raises(SystemExit) as exc:
        main([*common, "--friction", "0.5", "-o", str(tmp_path / "bad")])
    assert exc.value.code == 2 and "MU_D,MU_S" in capsys.readouterr().err


def test_cli_iteration_caps_reach_every_resolve(tmp_path, capsys):
    """``--option max_iterations=K`` caps each resolve as ``--iterations-per-resolve K`` does
    (it was recorded in mpc.json and ignored: 5 per resolve); two different caps are refused;
    mpc.json gives the real-time factor per resolve and overall."""
    import json

    from hydroilqr.cli.app import main

    common = ("mpc", "mini-cheetah", "--window", "6", "--resolves", "2", "--shift", "2",
              "--derivatives", "forward", "--no-progress")
    for flags in (("--option", "max_iterations=1"), ("--iterations-per-resolve", "1")):
        out = tmp_path / flags[0].strip("-")
        assert main([*common, *flags, "-o", str(out)]) == 0
        line = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
        meta = json.loads((out / "mpc.json").read_text())
        assert meta["config"]["max_iterations"] == 1
        assert [s["iterations"] for s in meta["stats"]] == [1, 1]
        rtf = [s["solve_time"] / (2 * 0.005) for s in meta["stats"]]
        assert [s["real_time_factor"] for s in meta["stats"]] == pytest.approx(rtf)
        assert meta["real_time_factor"] == pytest.approx(meta["wall_time"] / (4 * 0.005))
        assert line["real_time_factor"] == round(meta["real_time_factor"], 2)
        assert meta["jacobians"]["reused"] == 4  # resolve 1: all but the 2 new knots
    bad = tmp_path / "bad"
    code = main([*common, "--iterations-per-resolve", "2", "--max-iterations", "3", "-o",
                 str(bad)])
    err = capsys.readouterr().err
    assert code == 2 and "given twice" in err and len(err.strip().splitlines()) == 1
    assert not bad.exists()
