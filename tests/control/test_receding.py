"""Receding horizon on small systems: executing a plan on a finer plant, the checkpoint's record
of the run, reuse of Jacobians across resolves, iteration caps and time budgets."""

import json
from dataclasses import replace

import numpy as np
import pytest
from systems import (
    DoubleIntegrator,
    FloatingBodyOnGround,
    SpinningBody,
    hinge_problem,
    hinge_start,
    tiny_problem,
)

from hydroilqr import (
    ILQR,
    DrakeDynamics,
    DynamicsConfig,
    InputError,
    SolverOptions,
)
from hydroilqr.control.checkpoint import CHECKPOINT_JSON
from hydroilqr.control.receding import RecedingHorizon, execute
from hydroilqr.control.windows import Push, RecedingHorizonConfig
from hydroilqr.core.errors import HydroIlqrWarning
from hydroilqr.core.result import SolveResult, SolveStatus

DT, N, V = 0.1, 10, 1.0


def coasting_plan(dynamics: DrakeDynamics, gains=(20.0, 5.0)) -> SolveResult:
    """A mass coasting at V for N knots (1 s) with no input, and PD gains on its error."""
    ks = np.arange(N + 1)
    xs = np.column_stack([V * DT * ks, np.full(N + 1, V)])
    return SolveResult(xs=xs, us=np.zeros((N, 1)), gains=np.tile([[list(gains)]], (N, 1, 1)),
                       feedforward=np.zeros((N, 1)), cost=0.0, status=SolveStatus.CONVERGED,
                       history=(), solve_time=0.0, state_space=dynamics.state_space,
                       u_lower=dynamics.u_lower, u_upper=dynamics.u_upper, time_step=DT,
                       initial_cost=0.0)


@pytest.mark.parametrize("feedback", ["step", "knot"])
def test_a_plant_on_its_plan_stays_on_it(feedback):
    """The plan is exact on the finer plant too (coasting under semi-implicit Euler), so the
    controller must see no error between knots: with ``step`` feedback the reference is the
    plan interpolated between its knots, not the knot's state held over the interval (which
    pulled the mass back: 0.095 m behind after 1 s)."""
    planning = DrakeDynamics(DoubleIntegrator(2.0), DynamicsConfig(DT))
    plan = coasting_plan(planning)
    fine = planning.with_config(time_step=0.01)
    xs, us = execute(fine, plan, N, feedback=feedback)
    np.testing.assert_allclose(xs, plan.xs[1:], rtol=0, atol=1e-12)
    np.testing.assert_allclose(us, 0.0, atol=1e-9)


def test_step_feedback_interpolates_rotations_on_the_manifold():
    """A body spinning at a constant rate in zero gravity, planned at 20 ms from its own 5 ms
    simulation (every fourth state): between knots the plan interpolated on the quaternion
    manifold is where the body is, so the controller (gains on the base's pose) sees no error
    and the executed knots are the plan's."""
    fine = DrakeDynamics(SpinningBody(), DynamicsConfig(0.005))
    space = fine.state_space
    x0 = fine.default_state()
    x0[space.nq : space.nq + 3] = [0.0, 0.0, 2.0]  # yaw rate about world z, a principal axis
    n, sub = 5, 4
    us = np.zeros((n, fine.nu))
    xs = fine.rollout(x0, np.zeros((n * sub, fine.nu)))[::sub]
    gains = np.zeros((n, fine.nu, space.ndx))
    gains[:, :, :6] = 50.0  # any error in the base's pose moves the hinge
    plan = SolveResult(xs=xs, us=us, gains=gains, feedforward=np.zeros_like(us), cost=0.0,
                       status=SolveStatus.CONVERGED, history=(), solve_time=0.0,
                       state_space=space, u_lower=fine.u_lower, u_upper=fine.u_upper,
                       time_step=sub * 0.005, initial_cost=0.0)
    executed, commands = execute(fine, plan, n, feedback="step")
    assert np.max(np.abs(np.diff(xs[:, :4], axis=0))) > 0.01  # it does turn
    np.testing.assert_allclose(commands, 0.0, atol=1e-9)
    np.testing.assert_allclose(space.diff(executed, xs[1:]), 0.0, atol=1e-10)


# ---- what a checkpoint records of the run ---------------------------------------------------

CONFIG = RecedingHorizonConfig(window=6, shift=2, resolves=3, max_iterations=3)
FORWARD = SolverOptions(derivative_method="forward")


def interrupted(directory, **driver_args):
    """A run killed right after resolve 0's checkpoint."""
    def stop(stats):
        raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        driver(**driver_args).run(np.zeros(2), np.zeros((6, 1)), checkpoint_dir=directory,
                                  identity={"tiny": 1}, on_resolve=stop)


def driver(options=FORWARD, plant=None, feedback="step"):
    return RecedingHorizon(ILQR(options), tiny_problem, CONFIG, plant, feedback=feedback)


def test_resume_refuses_another_feedback_plant_or_solver(tmp_path):
    """The library's checkpoint records what the driver executes, not only what the caller
    names in ``identity`` (which said nothing of them: each resume below was accepted and
    diverged)."""
    fine = DrakeDynamics(DoubleIntegrator(), DynamicsConfig(0.01))
    interrupted(tmp_path, plant=fine, feedback="step")
    others = {"feedback": {"plant": fine, "feedback": "knot"},
              "plant": {"plant": DrakeDynamics(DoubleIntegrator(), DynamicsConfig(0.025)),
                        "feedback": "step"},
              "solver options": {"plant": fine, "options": replace(FORWARD, mu_init=1.0)}}
    for what, args in others.items():
        with pytest.raises(InputError, match=f"different {what};"):
            driver(**args).run(np.zeros(2), np.zeros((6, 1)), checkpoint_dir=tmp_path,
                               resume=True, identity={"tiny": 1})
    with pytest.raises(InputError, match="different plant;"):  # the planning model instead
        driver().resolves_done(tmp_path, {"tiny": 1})
    # The worker count, the strategy and the options' cap (the config's governs) do not count.
    same = driver(replace(FORWARD, strategy="portfolio", max_iterations=9), plant=fine)
    assert same.resolves_done(tmp_path, {"tiny": 1}) == 1
    full = driver(plant=fine).run(np.zeros(2), np.zeros((6, 1)))
    resumed = same.run(np.zeros(2), np.zeros((6, 1)), checkpoint_dir=tmp_path, resume=True,
                       identity={"tiny": 1})
    np.testing.assert_array_equal(resumed.xs, full.xs)


def test_a_checkpoint_without_the_run_record_needs_its_defaults(tmp_path):
    interrupted(tmp_path)
    meta = json.loads((tmp_path / CHECKPOINT_JSON).read_text())
    del meta["run"]  # as written before the driver recorded it
    (tmp_path / CHECKPOINT_JSON).write_text(json.dumps(meta))
    with pytest.raises(InputError, match=r"predates the record of its run \(feedback, plant, "
                                         r"options, differentiator\);"):
        driver().resolves_done(tmp_path, {"tiny": 1})
    current = driver()
    with pytest.warns(HydroIlqrWarning, match="predates run.feedback, run.plant, run.options"):
        assert current.resolves_done(tmp_path, {"tiny": 1},
                                     run_defaults=current.run_record) == 1


# ---- reuse across resolves, iteration caps and budgets --------------------------------------

HINGE = RecedingHorizonConfig(window=8, shift=2, resolves=4, max_iterations=3)


def hinge_run(options=FORWARD, config=HINGE, **driver_args):
    with ILQR(options) as solver:
        return RecedingHorizon(solver, hinge_problem, config, **driver_args).run(*hinge_start())


@pytest.mark.parametrize("workers", [1, 2])
def test_reuse_gives_the_windows_of_recomputation(workers):
    """Each resolve after the first reuses the Jacobians of all but its last ``shift`` knots
    from the previous resolve's final policy pass, and every window comes out bit for bit as
    when every knot is linearized again."""
    options = replace(FORWARD, workers=workers)
    fresh = hinge_run(options, reuse=False)
    reused = hinge_run(options)
    for name in ("xs", "us", "gains"):
        np.testing.assert_array_equal(getattr(reused, name), getattr(fresh, name))
    assert [s.cost for s in reused.stats] == [s.cost for s in fresh.stats]
    assert [s.reused for s in reused.stats] == [0] + [HINGE.window - HINGE.shift] * 3
    assert [s.jacobians for s in fresh.stats] == [0] * 4  # no reuse, nothing counted
    iterations = [s.iterations for s in reused.stats]
    # Every linearization but the reused knots: one per iteration moved plus the final pass.
    for s in reused.stats:
        assert s.jacobians + s.reused <= (s.iterations + 1) * HINGE.window
    assert reused.stats[1].jacobians < iterations[1] * HINGE.window + HINGE.window
    if workers == 1:  # on a finer plant each window starts where the plant went: no repeats
        fine = DrakeDynamics(FloatingBodyOnGround(), DynamicsConfig(0.005))
        assert [s.reused for s in hinge_run(options, plant=fine).stats] == [0] * 4


def test_a_resolve_simulates_only_the_steps_the_previous_plan_did_not(monkeypatch):
    """With reuse, a resolve's first rollout takes the previous plan's steps and simulates only
    its last ``shift`` (the windows are those of recomputation: the test above)."""
    steps = []
    start = ILQR.start

    def counting_start(self, problem, *args, **kwargs):
        calls = []
        step = problem.dynamics.step
        monkeypatch.setattr(problem.dynamics, "step", lambda x, u: calls.append(1) or step(x, u))
        try:
            return start(self, problem, *args, **kwargs)
        finally:
            monkeypatch.delattr(problem.dynamics, "step")
            steps.append(len(calls))

    monkeypatch.setattr(ILQR, "start", counting_start)
    hinge_run()
    assert steps == [HINGE.window] + [HINGE.shift] * 3
    steps.clear()
    hinge_run(reuse=False)
    assert steps == [HINGE.window] * 4


def test_a_tiny_budget_executes_the_first_iterate(monkeypatch):
    """With no time left after the first iteration every resolve stops there and executes
    that iterate (iLQR only accepts decreases: the best so far), as a cap of one would."""
    one = hinge_run(config=replace(HINGE, max_iterations=1))
    budget = hinge_run(config=replace(HINGE, resolve_budget=1e-9))
    np.testing.assert_array_equal(budget.xs, one.xs)
    np.testing.assert_array_equal(budget.gains, one.gains)
    assert all(s.iterations == 1 and s.cost <= s.initial_cost for s in budget.stats)
    assert {s.status for s in budget.stats} <= {"stopped_by_callback", "converged",
                                                "converged_expected_reduction"}
    assert "stopped_by_callback" in {s.status for s in budget.stats}
    assert all(s.real_time_factor == s.solve_time / (HINGE.shift * 0.01) for s in budget.stats)


def test_the_budget_stops_iterating_when_the_next_iteration_would_not_fit(monkeypatch):
    """On a clock that ticks one second per reading the solver's phases take whole seconds,
    so how many iterations fit in a budget is known: the resolve stops with the seconds spent
    plus its longest iteration and linearization just past the budget, and executes what a
    cap at that many iterations gives."""
    import time

    ticks = iter(range(10**6))
    monkeypatch.setattr(time, "perf_counter", lambda: float(next(ticks)))
    # No convergence test ends a resolve before the budget or the cap.
    endless = replace(FORWARD, rel_cost_tolerance=0.0, expected_reduction_tolerance=0.0)
    config = replace(HINGE, max_iterations=20, resolves=2)
    counts = {}
    for seconds in (12.0, 30.0):
        budgeted = hinge_run(endless, replace(config, resolve_budget=seconds))
        counts[seconds] = [s.iterations for s in budgeted.stats]
        assert all(s.status == "stopped_by_callback" for s in budgeted.stats)
        capped = hinge_run(endless, replace(config, resolves=1,
                                            max_iterations=counts[seconds][0]))
        np.testing.assert_array_equal(budgeted.xs[: HINGE.shift + 1], capped.xs)
        np.testing.assert_array_equal(budgeted.gains[: HINGE.shift], capped.gains)
    assert 1 < min(counts[12.0]) and max(counts[12.0]) < min(counts[30.0]) < 20, counts
    with pytest.raises(InputError, match="resolve_budget"):
        replace(HINGE, resolve_budget=0.0)


def test_a_resolve_that_starts_off_its_plan_iterates_up_to_the_recovery_cap():
    """A push during resolve 1's steps leaves its end off the plan (every other resolve ends
    exactly on it, deviation 0): resolve 2 alone iterates up to ``recovery_iterations``, the
    resolves before it are those of a run without the rule, and a threshold above the push's
    deviation (here the default) changes nothing."""
    endless = replace(FORWARD, rel_cost_tolerance=0.0, expected_reduction_tolerance=0.0)
    push = Push(0.02, (0.0,) * 6 + (3.0,))  # the arm's velocity, at knot 2: resolve 1's first
    config = replace(HINGE, max_iterations=1)
    plain = hinge_run(endless, replace(config, recovery_iterations=3), push=push)
    deviations = [s.deviation for s in plain.stats]
    assert deviations[0] == deviations[2] == deviations[3] == 0.0 < deviations[1]
    assert [s.iterations for s in plain.stats] == [1, 1, 1, 1]
    assert deviations[1] < RecedingHorizonConfig().recovery_threshold  # a small push
    recovering = hinge_run(endless, replace(config, recovery_iterations=3,
                                            recovery_threshold=0.5 * deviations[1]), push=push)
    assert [s.iterations for s in recovering.stats] == [1, 1, 3, 1]
    steps = 2 * HINGE.shift
    np.testing.assert_array_equal(recovering.xs[: steps + 1], plain.xs[: steps + 1])
    assert not np.array_equal(recovering.xs, plain.xs)
    assert recovering.stats[2].cost < plain.stats[2].cost
    without = hinge_run(endless, config, push=push)
    np.testing.assert_array_equal(without.xs, plain.xs)
    with pytest.raises(InputError, match="recovery_threshold"):
        replace(HINGE, recovery_threshold=0.0)
