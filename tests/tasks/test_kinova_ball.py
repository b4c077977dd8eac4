"""Kinova arm + ball: derivatives in contact, a short solve moves the ball, playback."""

import json

import numpy as np
import pytest

from hydroilqr import ILQR, SolverOptions, make_differentiator
from hydroilqr.control.playback import PlaybackConfig, play
from hydroilqr.core.errors import InputError
from hydroilqr.tasks.kinova_ball import (
    SCENARIOS,
    ball_positions,
    cost_weights,
    gravity_compensation,
    make_problem,
    params_from_dict,
    summarize,
)


@pytest.fixture(scope="module")
def forward_solve():
    # With the paper's target weight (100) a 0.2 s push sits on a plateau (the arm resting on
    # the ball costs about as much as pushing it) and leaves it, or not, after 12+ iterations
    # depending on Drake's version (1.51 yes, 1.58 no). A 1000 weight pulls the ball towards
    # the target from the first iterations on both.
    problem = make_problem(scenario="forward", horizon=20, target_weight=1000.0)
    # Solved until the stop rule says converged, so the playback checks hold for the plan the
    # solver stands by rather than for one a cap picked: the damped member creeps from 41.5 to
    # 3.71 and converges after 191 iterations on Drake 1.51 (the default cap of 100 stops it at
    # 3.80; the portfolio's stalled-leader stop, now off, used to end it early).
    options = SolverOptions(derivative_method="autodiff", max_iterations=300)
    result = ILQR(options).solve(problem, gravity_compensation(problem))
    return problem, result


def test_problem_layout_and_initial_guess():
    problem = make_problem(scenario="left", horizon=5)
    dyn = problem.dynamics
    assert (dyn.nx, dyn.ndx, dyn.nu) == (27, 26, 7)
    assert dyn.state_space.quaternion_starts == (7,)
    assert np.allclose(ball_positions(problem, problem.x0[None])[0], SCENARIOS["left"].ball_start)
    us = gravity_compensation(problem)
    assert us.shape == (5, 7)
    # Gravity compensation holds the arm: one step barely moves the joints.
    x1 = dyn.step(problem.x0, us[0])
    assert np.max(np.abs(x1[:7] - problem.x0[:7])) < 1e-4
    assert np.array_equal(dyn.u_upper, [39.0] * 4 + [9.0] * 3)
    params = problem.metadata["params"]
    assert params_from_dict(params).scenario == "left"


def test_derivatives_in_ball_contact(forward_solve, rng):
    problem, result = forward_solve
    dyn = problem.dynamics

    def arm_ball(k):
        return [p for p in dyn.contact_pairs(result.xs[k], result.us[k])
                if "ball" in p[:2] and "world" not in p[:2]]

    knots = [k for k in range(problem.horizon) if arm_ball(k)]
    assert knots, "the push never touches the ball"
    k = knots[len(knots) // 2]
    x = result.xs[k].copy()
    x[14:] += rng.normal(0, 0.02, size=13)  # a generic (non-symmetric) state near the push
    u = result.us[k] + rng.normal(0, 0.1, size=7)
    assert arm_ball(k)
    x_next = dyn.step(x, u)
    A, B = make_differentiator("autodiff").knot(dyn, x, u, x_next)
    Ac, Bc = make_differentiator("central").knot(dyn, x, u, x_next)
    assert np.abs(A - Ac).max() <= 3e-3 * np.abs(Ac).max()
    assert np.abs(B - Bc).max() <= 3e-3 * np.abs(Bc).max()


def test_short_forward_push_moves_the_ball_forward(forward_solve):
    problem, result = forward_solve
    assert result.cost < result.initial_cost
    ball = ball_positions(problem, result.xs)
    assert ball[-1, 0] - ball[0, 0] > 0.02  # moved forward by at least 2 cm in 0.2 s
    assert abs(ball[-1, 1] - ball[0, 1]) < 0.5 * (ball[-1, 0] - ball[0, 0])
    summary = summarize(problem, result.xs, result.us)
    assert summary["max_torque_over_limit"] <= 1.0 + 1e-9
    assert np.all(np.abs(result.us) <= problem.u_upper + 1e-12)


def test_playback_with_the_policy_reproduces_the_plan(forward_solve):
    problem, result = forward_solve
    assert result.converged
    same = play(result, problem.dynamics, PlaybackConfig(controller="ilqr", speed=1.0))
    assert np.allclose(same.xs, result.xs, atol=1e-9)
    fine = problem.dynamics.with_config(time_step=0.001)
    run = play(result, fine, PlaybackConfig(controller="ilqr"))
    assert run.xs.shape == (201, 27)
    planned, executed = ball_positions(problem, result.xs), ball_positions(problem, run.xs)
    # The plan's 10 ms steps against 1 ms ones: the policy must keep the ball on the planned
    # push, within a third of how far the plan moves it (measured: 0.9 mm of 6.3 cm on Drake
    # 1.51, 3.5 mm of 3.2 cm on 1.58).
    push = np.linalg.norm(planned[-1] - planned[0])
    assert np.linalg.norm(executed[-1] - planned[-1]) < push / 3
    pd_half = play(result, fine, PlaybackConfig(controller="pd", speed=0.5))
    assert pd_half.times[-1] == pytest.approx(0.4)
    assert ball_positions(problem, pd_half.xs)[-1, 0] > planned[0, 0]


def test_gravity_control_reference():
    """``gravity``: R acts on u - u_grav, so holding the start pose costs no torque."""
    paper = make_problem(scenario="left", horizon=5)
    grav = make_problem(scenario="left", horizon=5, control_reference="gravity")
    us = gravity_compensation(grav)
    xs = grav.dynamics.rollout(grav.x0, us)
    assert np.allclose(grav.running_cost.u_nom, us[0])
    torque_cost = paper.running_cost.values(xs[:-1], us) - grav.running_cost.values(xs[:-1], us)
    assert np.allclose(torque_cost, 0.01 * 0.01 * us[0] @ us[0])
    assert params_from_dict(grav.metadata["params"]).control_reference == "gravity"
    with pytest.raises(InputError, match="control reference"):
        make_problem(scenario="left", horizon=5, control_reference="tilted")


def test_target_weight():
    """``target_weight`` scales Qf's ball-position entries only (the penalized axes)."""
    paper_Q, paper_Qf = cost_weights(SCENARIOS["lift"])
    Q, Qf = cost_weights(SCENARIOS["lift"], 1000.0)
    assert np.array_equal(Q, paper_Q)
    changed = np.flatnonzero(Qf != paper_Qf)
    assert changed.tolist() == [12] and Qf[12] == 1000.0
    problem = make_problem(scenario="left", horizon=5, target_weight=1000.0)
    assert params_from_dict(problem.metadata["params"]).target_weight == 1000.0
    for bad in (0.0, -1.0, float("nan")):
        with pytest.raises(InputError, match="target weight"):
            make_problem(scenario="left", horizon=5, target_weight=bad)


def test_mpc_playback_never_does_worse_than_its_plan_on_the_planning_model(forward_solve):
    """Shrinking-horizon replanning on the exact model: each replan starts from the rest of the
    previous plan and only lowers its cost, so the executed cost cannot exceed the plan's."""
    problem, result = forward_solve
    config = PlaybackConfig(controller="mpc", replan_every=5, max_iterations=2)
    with ILQR(SolverOptions(derivative_method="autodiff")) as solver:
        run = play(result, problem.dynamics, config, problem=problem, solver=solver)
    assert run.xs.shape == result.xs.shape and run.us.shape == result.us.shape
    assert np.allclose(run.xs[0], result.xs[0])
    assert problem.cost(run.xs, run.us) <= result.cost + 1e-9
    assert run.solver_seconds > 0
    with pytest.raises(InputError, match="speed 1"):
        PlaybackConfig(controller="mpc", speed=0.5)
    with pytest.raises(InputError, match="needs the plan's problem"):
        play(result, problem.dynamics, config)


def test_cli_time_step_keeps_the_duration():
    from hydroilqr.cli.app import build_parser
    from hydroilqr.tasks.kinova_ball import EXAMPLE

    def built(*argv):
        args = build_parser().parse_args(["solve", "kinova-ball", *argv])
        return EXAMPLE.build(args)[0]

    paper = built()
    assert (paper.horizon, paper.dynamics.time_step) == (49, 0.01)
    fine = built("--time-step", "0.005")
    assert (fine.horizon, fine.dynamics.time_step) == (98, 0.005)
    assert built("--time-step", "0.005", "--horizon", "10").horizon == 10
    with pytest.raises(InputError, match="time-step"):
        built("--time-step", "-0.01")


def test_warm_start_stages():
    """Costs without a gradient from the initial guess are reached through a stage that has one."""
    from hydroilqr.tasks.kinova_ball import EXAMPLE

    def stages(**changes):
        return [params_from_dict(p.metadata["params"])
                for p in EXAMPLE.warm_start_stages(make_problem(horizon=5, **changes))]

    assert stages() == [] and stages(scenario="lift", control_reference="gravity") == []
    (paper,) = stages(scenario="left", control_reference="gravity", target_weight=1000.0,
                      torque_limits=False)
    assert (paper.control_reference, paper.target_weight, paper.torque_limits, paper.horizon) == (
        "zero", 100.0, False, 5)
    (limited,) = stages(scenario="lift", torque_limits=False, target_weight=1000.0)
    assert limited.torque_limits and limited.target_weight == 1000.0
    # A finer step starts at the paper's, through that problem's own stages.
    paper, coarse = stages(scenario="left", control_reference="gravity", time_step=0.005)
    assert [(p.control_reference, p.time_step) for p in (paper, coarse)] == [
        ("zero", 0.01), ("gravity", 0.01)]
    assert coarse.horizon == 3  # covers the 5 steps of 5 ms


def test_cli_solve_runs_the_warm_start_stage(tmp_path, capsys):
    from hydroilqr.cli.app import main

    out = tmp_path / "left"
    argv = ["solve", "kinova-ball", "--scenario", "left", "--control-reference", "gravity",
            "--horizon", "4", "--max-iterations", "1", "--workers", "1", "-o", str(out)]
    assert main(argv) == 0
    line = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert line["warm_start_iterations"] == 1
    stage = json.loads((out / "result.json").read_text())["summary"]["warm_start_stages"][0]
    assert stage["params"]["control_reference"] == "zero"
    assert main([*argv, "--init", str(out)]) == 0  # a warm start given: no stage
    assert "warm_start_iterations" not in capsys.readouterr().out
    # A stage at another time step hands its inputs over held onto the finer steps.
    fine = tmp_path / "fine"
    assert main(["solve", "kinova-ball", "--time-step", "0.005", "--horizon", "4",
                 "--max-iterations", "1", "--workers", "1", "-o", str(fine)]) == 0
    stage = json.loads((fine / "result.json").read_text())["summary"]["warm_start_stages"][0]
    assert (stage["params"]["time_step"], stage["params"]["horizon"]) == (0.01, 2)


def _materials(dynamics) -> dict[str, tuple[float, float, float]]:
    """(modulus, dissipation, static friction) of the ball and ground collision geometries."""
    inspector = dynamics.scene_graph.model_inspector()
    out = {}
    for gid in inspector.GetAllGeometryIds():
        name = inspector.GetName(gid).split("::")[-1]
        if name in ("ball", "ground"):
            props = inspector.GetProximityProperties(gid)
            out[name] = (props.GetProperty("hydroelastic", "hydroelastic_modulus"),
                         props.GetProperty("material", "hunt_crossley_dissipation"),
                         props.GetProperty("material", "coulomb_friction").static_friction())
    return out


def test_mismatch_changes_the_ball_only():
    """``--mismatch modulus=..,friction=..,mass=..`` scales the ball's; the ground stays."""
    from hydroilqr.tasks.kinova_ball import BALL_BODY, EXAMPLE, KinovaBallBuilder

    problem = make_problem(scenario="forward", horizon=2)
    planned = _materials(problem.dynamics)
    system = EXAMPLE.playback_system(problem, 0.001, {"modulus": 1.0, "friction": -0.5,
                                                       "mass": 0.2})
    played = _materials(system)
    assert played["ground"] == planned["ground"]
    assert played["ball"][0] == pytest.approx(2.0 * planned["ball"][0])
    assert played["ball"][2] == pytest.approx(0.5 * planned["ball"][2])
    ball = system.plant.GetBodyByName(BALL_BODY)
    assert ball.default_mass() == pytest.approx(1.2 * 0.258)
    # The plan's own scene: the ground shares the ball's material (the authors' code).
    assert planned["ground"][:2] == planned["ball"][:2]
    assert params_from_dict(make_problem(horizon=2, builder=KinovaBallBuilder(
        ground_material=system.builder.ground_material)).metadata["params"]).builder == (
        KinovaBallBuilder(ground_material=system.builder.ground_material))
