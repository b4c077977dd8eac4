"""No contact, no gradient: the status and hint, signed distances, the contact-seeking stage."""

import json
import shutil
from dataclasses import replace

import numpy as np
import pytest
from test_io_cli import run_cli

from hydroilqr import ILQR, CostSum, FramePositionTerm, SolverOptions
from hydroilqr.core.errors import InputError
from hydroilqr.core.result import SolveStatus
from hydroilqr.ilqr.diagnosis import closest_approach, contact_seeking_problem
from hydroilqr.storage.results import load_result
from hydroilqr.tasks.cart_pole_wall import make_problem, wall_overlap
from hydroilqr.tasks.robustness import pusher_problem, pusher_spec_path

SHORT_X = -0.1405  # the pusher sphere (r 0.04) 0.5 mm short of the box face at x = -0.1


def short_problem(horizon=10):
    problem, us0 = pusher_problem(0.0, (0.2, 0.0), horizon)
    x0 = problem.x0.copy()
    x0[0] = SHORT_X
    return replace(problem, x0=x0), us0


@pytest.mark.parametrize("options", [SolverOptions(max_iterations=30), SolverOptions.vanilla()],
                         ids=["default", "vanilla"])
def test_no_contact_gets_its_status_and_hint(options):
    problem, us0 = short_problem()
    result = ILQR(options).solve(problem, us0)
    assert result.cost == result.initial_cost
    assert result.status is SolveStatus.NO_CONTACT_GRADIENT and not result.converged
    assert "never touch: pusher-box 0.5 mm (knot 0)" in result.hint and "\n" not in result.hint
    assert "--seek-contact pusher,box" in result.hint


def test_in_contact_keeps_its_status():
    problem, us0 = pusher_problem(0.0, (0.2, 0.0), 10)  # 1 mm into the box
    result = ILQR(SolverOptions(max_iterations=30)).solve(problem, us0)
    assert result.cost < result.initial_cost
    assert result.status is not SolveStatus.NO_CONTACT_GRADIENT and result.hint == ""


def test_distances_match_the_geometry_and_their_gradient(rng):
    problem = make_problem()
    dyn = problem.dynamics
    for _ in range(3):
        x = np.array([rng.uniform(-0.1, 0.2), np.pi + rng.uniform(-0.6, 0.6), 0.0, 0.0])
        (pair,) = dyn.signed_distances(x, gradients=True)
        assert (pair.body_a, pair.body_b) == ("Pole", "world/wall")
        # Clear of the wall the distance is the tip's gap to the wall's face.
        tip_gap = -0.45 - (x[0] + 0.5 * np.sin(x[1]) - 0.05)
        assert wall_overlap(x) == 0.0 and pair.distance == pytest.approx(-tip_gap, abs=1e-9)
        numeric = np.zeros(4)
        for i in range(2):
            e = np.zeros(4)
            e[i] = 1e-6
            numeric[i] = (dyn.signed_distances(x + e)[0].distance
                          - dyn.signed_distances(x - e)[0].distance) / 2e-6
        assert np.allclose(pair.gradient, numeric, atol=1e-6)
    xs = np.array([[0.0, np.pi + 0.2, 0, 0], [0.0, np.pi + 0.5, 0, 0], [0.0, np.pi + 0.3, 0, 0]])
    ((a, b, distance, knot),) = closest_approach(dyn, xs)
    assert (a, b) == ("Pole", "world/wall")
    assert knot == 1 and distance == pytest.approx(0.45 - 0.5 * np.sin(0.5) - 0.05, abs=1e-9)


def test_contact_seeking_stage_gets_off_the_plateau():
    problem, us0 = short_problem(horizon=20)
    stage = contact_seeking_problem(problem, [("pusher", "box")])
    with ILQR(SolverOptions(max_iterations=40)) as solver:
        warm = solver.solve(stage, us0)
        result = solver.solve(problem, warm.us)
    assert min(d for _, _, d, _ in closest_approach(problem.dynamics, warm.xs)) < 0.0
    assert result.status is not SolveStatus.NO_CONTACT_GRADIENT
    # The user's cost, stuck at its initial value without the stage, falls by more than half.
    stuck = problem.cost(problem.dynamics.rollout(problem.x0, us0), us0)
    assert result.cost <= result.initial_cost < 0.5 * stuck
    assert result.xs[-1, 2] > 0.02  # the box was pushed


def test_contact_seeking_keeps_per_knot_cost_terms():
    # A running CostSum with per-knot targets covers knots 0..N (N + 1 rows, as a spec's
    # [[cost.frame]] target per knot): the stage must accept what its problem accepted.
    problem, us0 = short_problem()
    n = problem.horizon
    targets = np.tile([0.2, 0.0, 0.05], (n + 1, 1))
    reach = FramePositionTerm(problem.dynamics, "box", targets, 1.0, name="box_path")
    problem = replace(problem, running_cost=CostSum(problem.running_cost, reach))
    stage = contact_seeking_problem(problem, [("pusher", "box")])
    xs = problem.dynamics.rollout(problem.x0, us0)
    assert stage.cost(xs, us0) > problem.cost(xs, us0)  # the gap is priced on top


def test_contact_seeking_needs_a_real_pair():
    problem, _ = short_problem()
    with pytest.raises(InputError, match="'pusher' and 'table'"):
        contact_seeking_problem(problem, [("pusher", "table")])
    with pytest.raises(InputError, match="weight"):
        contact_seeking_problem(problem, [("pusher", "box")], weight=-1.0)


def write_short_spec(tmp_path):
    source = pusher_spec_path()
    shutil.copy(source.replace(".toml", ".urdf"), tmp_path / "pusher_box.urdf")
    text = open(source).read().replace("x0 = [-0.139,", f"x0 = [{SHORT_X},")
    text = text.replace("horizon = 50", "horizon = 10")
    spec = tmp_path / "short.toml"
    spec.write_text(text)
    return spec


def test_cli_prints_the_hint_and_saves_it(tmp_path, capsys):
    spec, out = write_short_spec(tmp_path), tmp_path / "run"
    code, stdout, stderr = run_cli(capsys, "solve", "model", "--spec", str(spec),
                                   "--max-iterations", "20", "-o", str(out))
    assert code == 0
    line = json.loads(stdout.strip().splitlines()[-1])
    assert line["status"] == "no_contact_gradient" and "pusher-box" in line["hint"]
    (hint_line,) = [s for s in stderr.splitlines() if "no_contact_gradient" in s]
    assert "pusher-box 0.5 mm" in hint_line
    loaded = load_result(out).result
    assert loaded.status is SolveStatus.NO_CONTACT_GRADIENT and loaded.hint == line["hint"]


def test_cli_seek_contact(tmp_path, capsys):
    spec = write_short_spec(tmp_path)
    code, stdout, _ = run_cli(capsys, "solve", "model", "--spec", str(spec), "--max-iterations",
                              "40", "--seek-contact", "pusher,box", "-o", str(tmp_path / "r"))
    assert code == 0
    line = json.loads(stdout.strip().splitlines()[-1])
    assert line["status"] != "no_contact_gradient" and "hint" not in line
    assert line["warm_start_iterations"] > 0
    code, _, stderr = run_cli(capsys, "solve", "model", "--spec", str(spec), "--seek-contact",
                              "pusher", "-o", str(tmp_path / "bad"))
    assert code == 2 and "BODY_A,BODY_B" in stderr and not (tmp_path / "bad").exists()


def test_nothing_to_touch_keeps_the_solver_status():
    from systems import DoubleIntegrator

    from hydroilqr import DrakeDynamics, DynamicsConfig, Problem
    from hydroilqr.costs.quadratic import QuadraticRunningCost, QuadraticTerminalCost

    dyn = DrakeDynamics(DoubleIntegrator(), DynamicsConfig(0.1))
    x = np.array([0.3, 0.0])  # at its target, so the cost cannot fall; no geometry at all
    problem = Problem(dyn, x, 5, QuadraticRunningCost(dyn.state_space, 1, np.eye(2), 1.0, x),
                      QuadraticTerminalCost(dyn.state_space, np.eye(2), x))
    result = ILQR(SolverOptions(max_iterations=5)).solve(problem)
    assert result.cost == result.initial_cost == 0.0
    assert result.status is not SolveStatus.NO_CONTACT_GRADIENT and result.hint == ""
