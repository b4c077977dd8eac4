"""The solver's control flow on a cheap fake system (no Drake): every branch in milliseconds.

Each test drives one branch of ``ILQR.step`` / ``StopRule`` and checks the bookkeeping that
branch must leave (statuses, mu schedule, counters, the returned policy).
"""

import itertools
import time
from concurrent.futures import ThreadPoolExecutor
from dataclasses import replace

import numpy as np
import pytest
from systems import FakeDynamics, FakeJacobian

from hydroilqr import (
    ILQR,
    InputError,
    Problem,
    QuadraticRunningCost,
    QuadraticTerminalCost,
    SolverOptions,
    SolveStatus,
)
from hydroilqr.derivatives.parallel import _jacobian_chunk
from hydroilqr.ilqr.backward import backward_pass
from hydroilqr.ilqr.line_search import _Trial
from hydroilqr.ilqr.state import StepOutcome
from hydroilqr.model.recipes import register_system
from hydroilqr.parallel.pool import WorkerPool


def Single(**fields):
    """SolverOptions of one solver (the default strategy is a portfolio)."""
    return SolverOptions(**{"strategy": "single", **fields})

N = 20
Q, R, QF = np.diag([1.0, 0.1]), np.array([[0.01]]), np.diag([50.0, 5.0])
X0, XNOM = np.array([1.0, -0.5]), np.array([0.3, 0.0])


def fake_problem(dynamics: FakeDynamics | None = None, R=R) -> Problem:
    dyn = dynamics or FakeDynamics()
    running = QuadraticRunningCost(dyn.state_space, dyn.nu, Q, R, XNOM)
    terminal = QuadraticTerminalCost(dyn.state_space, QF, XNOM)
    return Problem(dyn, X0, N, running, terminal)


def solve(problem, options, scale=1.0, **kwargs):
    jac = FakeJacobian(scale)
    result = ILQR(options, differentiator=jac).solve(problem, **kwargs)
    return result, jac


def fresh_gains(problem, xs, us, mu, regularization="control"):
    """The backward pass at (xs, us), computed from scratch."""
    A, B = FakeJacobian().jacobians(problem.dynamics, xs, us)
    running = problem.running_cost.expand(xs[:-1], us)
    terminal = problem.terminal_cost.expand(xs[-1])
    bp = backward_pass(A, B, running, terminal, mu, state_regularization=regularization == "state")
    return -bp.K, -bp.k


NONLINEAR = FakeDynamics(c=3.0)
FAILS_ABOVE_2 = FakeDynamics(fail_above=2.0)  # a Drake-like failure for |u| > 2


def test_exact_model_full_step_then_expected_reduction_stop():
    result, jac = solve(fake_problem(), Single(regularization="none"))
    first, second = result.history
    assert first.accepted and first.step_size == 1.0 and first.line_search_trials == 1
    assert first.actual_reduction == pytest.approx(first.expected_reduction, rel=1e-9)
    # The exact model expects nothing more: no line search, a distinct status.
    assert result.status is SolveStatus.CONVERGED_EXPECTED
    assert not second.accepted and second.line_search_trials == 0
    assert jac.calls == 2 + 0  # one linearization per trajectory; the policy is already current
    assert result.policy_time == 0.0


def test_full_step_with_negligible_relative_progress_converges():
    options = Single(regularization="none", expected_reduction_tolerance=0.0)
    result, _ = solve(fake_problem(NONLINEAR), options)
    last = result.history[-1]
    assert result.status is SolveStatus.CONVERGED
    assert last.accepted and last.step_size == 1.0
    previous_cost = result.history[-2].cost
    assert last.actual_reduction / previous_cost < options.rel_cost_tolerance
    for r in result.history[:-1]:  # earlier full steps made real progress
        assert r.actual_reduction / (r.cost + r.actual_reduction) >= options.rel_cost_tolerance


@pytest.mark.parametrize("regularization", ["control", "state"])
def test_a_heavily_damped_full_step_is_not_convergence(regularization):
    # Issue 24, bug 2: from mu_init = 1e6 the first full step lowers the cost by < 1e-4 of it
    # because it is damped; the relative-progress tests, like the expected-reduction one, only
    # count while mu < 1 (it used to stop "converged" after one iteration at 1034.9).
    damped, _ = solve(fake_problem(NONLINEAR), Single(mu_init=1e6, regularization=regularization))
    usual, _ = solve(fake_problem(NONLINEAR), Single(regularization=regularization))
    first = damped.history[0]
    assert first.step_size == 1.0 and first.regularization == 1e6
    assert first.actual_reduction / (first.cost + first.actual_reduction) < 1e-4
    assert damped.converged and damped.iterations > 3
    assert damped.cost == pytest.approx(usual.cost, rel=1e-6)
    assert damped.history[-1].regularization < 1.0


def test_drake_failure_in_a_trial_rejects_that_trial_and_backtracks():
    result, _ = solve(fake_problem(FAILS_ABOVE_2), Single(regularization="none",
                                                                  max_iterations=3))
    first = result.history[0]
    assert first.accepted and first.step_size == 0.5 and first.line_search_trials == 2
    assert np.all(np.abs(result.us) <= 2.0)
    assert result.status is SolveStatus.MAX_ITERATIONS and result.iterations == 3


def test_trials_still_running_after_an_accepted_step_are_cancelled(tmp_path):
    # Issue 24, bug 8: after the line search took the full step (tried here), the workers'
    # smaller trials kept rolling out to the horizon, and the next iteration queued behind them.
    from systems import SlowInWorkers

    from hydroilqr.ilqr.line_search import _line_search

    log = tmp_path / "steps.log"
    # The full step here takes 0.1 s, the workers have started the smaller one by then; a
    # worker's step takes 0.05 s, so a trial runs 1 s to the horizon if nobody cancels it (and a
    # loaded machine's late cancel still leaves it well short).
    problem = fake_problem(SlowInWorkers(str(log), delay=0.05, owner_delay=0.005))
    solver = ILQR(Single(regularization="none"), differentiator=FakeJacobian())
    state = solver.start(problem)
    state.A, state.B = FakeJacobian().jacobians(problem.dynamics, state.xs, state.us)
    bp, _, _ = solver._direction(problem, state, 0.0, 1.0)
    with WorkerPool(2) as pool:
        pool.warm_up(problem.dynamics)
        log.write_text("")
        accepted, eps, _, trials = _line_search(solver.options, problem, state.xs, state.us,
                                                state.cost, bp, pool, speculate=True)
        assert accepted is not None and eps == 1.0 and trials == 1  # the full step, here
        # The other trial (eps = 1/2) was in a worker; let the pool go idle, then count.
        for f in [pool.executor.submit(int) for _ in range(4)]:
            f.result()
    steps = len(log.read_text().split())
    assert steps < N // 2, f"the cancelled trial still took {steps} of {N} steps"


def test_trial_returns_infinite_cost_when_the_rollout_fails():
    problem = fake_problem(FAILS_ABOVE_2)
    state = ILQR(Single(), differentiator=FakeJacobian()).start(problem)
    bp = type("BP", (), {"k": np.full((N, 1), 10.0), "K": np.zeros((N, 1, 2))})()
    xs, us, cost = _Trial(problem, state.xs, state.us, bp)(1.0)
    assert xs is None and us is None and cost == np.inf


def test_rejected_line_search_raises_mu_until_the_limit():
    options = Single(mu_init=20.0, mu_max=1e3)
    result, jac = solve(fake_problem(), options, scale=-1.0)  # every model step goes uphill
    assert result.status is SolveStatus.REGULARIZATION_LIMIT
    assert not any(r.accepted for r in result.history)
    mus = [r.regularization for r in result.history]
    assert mus == [20.0, 40.0, 160.0]  # Tassa: delta = 2, 4, 8 (x mu_factor each time)
    assert result.final_regularization == 160.0 * 8.0 > options.mu_max
    assert jac.calls == 1  # a rejected step keeps the trajectory and its Jacobians
    assert result.cost == result.initial_cost
    assert all(r.line_search_trials == 11 for r in result.history)  # 1 .. 1/1024


def test_vanilla_stops_when_the_line_search_fails():
    result, _ = solve(fake_problem(), SolverOptions.vanilla(max_iterations=10), scale=-1.0)
    assert result.status is SolveStatus.LINE_SEARCH_FAILED
    assert not result.history[-1].accepted
    assert all(r.regularization == 0.0 for r in result.history)


def test_mu_schedule_decreases_after_long_steps_and_increases_after_short_ones():
    options = Single(mu_init=1e-3, max_iterations=6)
    result, _ = solve(fake_problem(FAILS_ABOVE_2), options)
    eps = [r.step_size for r in result.history]
    mus = [r.regularization for r in result.history]
    assert all(r.accepted for r in result.history)
    assert any(e < options.damping_step for e in eps[:-1])
    assert any(e >= options.damping_step for e in eps[:-1])
    delta = 1.0
    for (e, mu), next_mu in zip(zip(eps, mus, strict=True), [*mus[1:], None], strict=True):
        if e < options.damping_step:
            delta = max(2.0, 2.0 * delta)
            expected = max(options.mu_min, mu * delta)
        else:
            delta = min(0.5, delta / 2.0)
            expected = mu * delta if mu * delta >= options.mu_min else 0.0
        if next_mu is not None:
            assert next_mu == pytest.approx(expected, rel=1e-12)
    assert result.final_regularization == pytest.approx(expected, rel=1e-12)


def test_mu_falls_to_zero_below_mu_min():
    result, _ = solve(fake_problem(NONLINEAR), Single(mu_init=1e-3, mu_min=2e-4))
    mus = [r.regularization for r in result.history]
    assert mus == [1e-3, 5e-4, 0.0]  # 1e-3 / 2 / 4 < mu_min


def test_stall_rule_stops_after_several_short_steps():
    options = Single(regularization="none", rel_cost_tolerance=0.2, stall_iterations=2)
    result, _ = solve(fake_problem(FAILS_ABOVE_2), options)
    assert result.status is SolveStatus.CONVERGED
    history = result.history
    assert all(r.accepted and r.step_size < 1.0 for r in history)  # never the full-step rule
    relative = [r.actual_reduction / (r.cost + r.actual_reduction) for r in history]
    assert sum(relative[-2:]) < 0.2
    for window in itertools.pairwise(relative[:-1]):
        assert sum(window) >= 0.2


def test_absolute_tolerance_stops_at_the_first_small_reduction():
    options = Single(regularization="none", abs_cost_tolerance=1.0, rel_cost_tolerance=0.0)
    result, _ = solve(fake_problem(FAILS_ABOVE_2), options)
    assert result.status is SolveStatus.CONVERGED
    reductions = [r.actual_reduction for r in result.history]
    assert reductions[-1] < 1.0 and all(r >= 1.0 for r in reductions[:-1])


def test_backward_pass_failure_without_regularization_is_reported_to_the_callback():
    seen = []
    # B = 0 and R = 0: Q_uu = 0 is not positive definite.
    result, _ = solve(fake_problem(R=np.zeros((1, 1))), Single(regularization="none"),
                      scale=0.0, callback=seen.append)
    assert result.status is SolveStatus.BACKWARD_PASS_FAILED
    assert result.iterations == 1 and seen == list(result.history)
    assert np.all(result.gains == 0.0)


@pytest.mark.parametrize("regularization", ["control", "state"])
def test_backward_pass_failure_at_every_mu_is_the_regularization_limit(regularization):
    seen = []
    options = Single(regularization=regularization, mu_max=1.0)
    result, _ = solve(fake_problem(R=np.zeros((1, 1))), options, scale=0.0, mu0=1e-3,
                      callback=seen.append)
    assert result.status is SolveStatus.REGULARIZATION_LIMIT
    assert result.iterations == 1 and seen == list(result.history)
    record = result.history[0]
    assert record.line_search_trials == 0 and record.regularization > options.mu_max
    assert result.final_regularization == record.regularization


def test_iteration_cap_and_solve_override():
    result, _ = solve(fake_problem(NONLINEAR), Single(), max_iterations=2)
    assert result.status is SolveStatus.MAX_ITERATIONS and result.iterations == 2


def test_callback_returning_true_stops_the_solve():
    def stop_at_two(record):
        return record.iteration == 2

    result, _ = solve(fake_problem(NONLINEAR), Single(), callback=stop_at_two)
    assert result.status is SolveStatus.STOPPED_BY_CALLBACK and result.iterations == 2
    assert not result.converged
    # Only True stops: any other return value (e.g. a truthy record) is ignored.
    full, _ = solve(fake_problem(NONLINEAR), Single(), callback=lambda r: r)
    assert full.status is SolveStatus.CONVERGED and full.iterations > 2


def test_stop_rule_wins_over_the_callback():
    result, _ = solve(fake_problem(NONLINEAR), Single(max_iterations=3),
                      callback=lambda r: True if r.iteration == 3 else None)
    assert result.status is SolveStatus.MAX_ITERATIONS


def test_final_policy_is_the_backward_pass_at_the_returned_trajectory():
    problem = fake_problem(NONLINEAR)
    options = Single(max_iterations=4)
    result, jac = solve(problem, options)
    assert result.history[-1].accepted  # the last iteration moved the trajectory
    gains, feedforward = fresh_gains(problem, result.xs, result.us, result.final_regularization)
    assert np.array_equal(result.gains, gains)
    assert np.array_equal(result.feedforward, feedforward)
    assert result.iterations == 4 and jac.calls == 5  # one more linearization, no iteration
    assert result.policy_time > 0.0
    # Without it the gains are those of the previous trajectory (what solves used to return).
    stale, _ = solve(problem, options, final_policy=False)
    previous, _ = solve(problem, Single(max_iterations=3, final_policy=False))
    mu = stale.history[-1].regularization
    old_gains, _ = fresh_gains(problem, previous.xs, previous.us, mu)
    assert np.array_equal(stale.xs, result.xs) and stale.cost == result.cost
    assert np.array_equal(stale.gains, old_gains)
    assert not np.allclose(stale.gains, result.gains)
    assert stale.policy_time == 0.0


def test_policy_rejects_bad_knots_and_states():
    result, _ = solve(fake_problem(NONLINEAR), Single())
    policy = result.policy()
    assert policy(N - 1, result.xs[N - 1]) == pytest.approx(result.us[N - 1])
    for k in (-1, N, 1.5, True, "0"):
        with pytest.raises(InputError, match="policy knot"):
            policy(k, result.xs[0])
    for x in (np.array([np.nan, 0.0]), np.zeros(3)):
        with pytest.raises(InputError, match="policy state"):
            policy(0, x)


def test_step_api_matches_solve_and_refuses_to_go_past_a_stop():
    problem = fake_problem(NONLINEAR)
    solver = ILQR(Single(), differentiator=FakeJacobian())
    state = solver.start(problem)
    outcomes = []
    while solver.iterate(state) is None:
        outcomes.append(state.outcome)
    stepped = solver.finish(state)
    reference, _ = solve(problem, Single())
    assert np.array_equal(stepped.xs, reference.xs) and stepped.cost == reference.cost
    assert stepped.status is reference.status and np.array_equal(stepped.gains, reference.gains)
    assert set(outcomes) == {StepOutcome.ACCEPTED}
    with pytest.raises(Exception, match="already stopped"):
        solver.step(state)


def test_step_and_stop_rule_loop_finishes_with_the_rules_status():
    # The README's other loop: step() and stop_rule() by hand, no iterate() to store the status.
    problem = fake_problem(NONLINEAR)
    solver = ILQR(Single(), differentiator=FakeJacobian())
    state = solver.start(problem)
    solver.step(state)
    while (status := solver.stop_rule(state)) is None:
        solver.step(state)
    result = solver.finish(state)
    reference, _ = solve(problem, Single())
    assert status is reference.status is SolveStatus.CONVERGED
    assert result.status is status and result.cost == reference.cost


class _CountingExecutor(ThreadPoolExecutor):
    """Threads (the fake system needs no processes) that count what is submitted."""

    def __init__(self, workers):
        super().__init__(workers)
        self.trials = 0
        self.chunks = 0

    def submit(self, fn, *args, **kwargs):
        if isinstance(fn, _Trial):
            self.trials += 1
        elif fn is _jacobian_chunk:
            self.chunks += 1
        return super().submit(fn, *args, **kwargs)


@pytest.mark.parametrize("workers", [1, 2, 3])
def test_a_solve_uses_only_the_workers_it_is_given(workers):
    problem = fake_problem(FAILS_ABOVE_2)
    register_system(problem.dynamics.recipe, problem.dynamics)
    options = Single(mu_init=1e-3, max_iterations=6, pool_min_work=0)
    serial, _ = solve(problem, options)
    with _CountingExecutor(3) as executor:
        solver = ILQR(options, differentiator=FakeJacobian(), pool=WorkerPool(3, executor))
        state = solver.start(problem, workers=workers)
        while solver.iterate(state) is None:
            pass
        result = solver.finish(state)
    assert np.array_equal(result.xs, serial.xs) and result.cost == serial.cost
    assert np.array_equal(result.gains, serial.gains)
    strip = [r.__dict__ | {"time_derivatives": 0, "time_backward": 0, "time_forward": 0}
             for r in (*result.history, *serial.history)]
    assert strip[: len(serial.history)] == strip[len(serial.history) :]
    linearizations = result.accepted_iterations + 1  # + the final policy's
    # The first call splits into 2 chunks per worker, later ones by measured cost into at most
    # 1 per worker.
    assert linearizations + 1 <= executor.chunks <= 2 * workers + (linearizations - 1) * workers
    if workers == 1:
        assert executor.chunks == linearizations + 1
    if workers == 1:
        assert executor.trials == 0
    else:
        assert executor.trials > 0


def test_start_validates_its_arguments():
    solver = ILQR(Single(), differentiator=FakeJacobian())
    problem = fake_problem()
    for bad in (np.nan, -1.0, np.inf, "abc", True):
        with pytest.raises(InputError, match="mu0"):
            solver.solve(problem, mu0=bad)
    for bad in (-5, 0, 2.5, True, "3"):
        with pytest.raises(InputError, match="max_iterations"):
            solver.solve(problem, max_iterations=bad)
    with pytest.raises(InputError, match="workers"):
        solver.start(problem, workers=2)  # no pool: one worker at most
    assert solver.solve(problem, mu0=0, max_iterations=np.int64(1)).iterations == 1


@pytest.mark.parametrize(
    ("field", "value"),
    [
        ("workers", True),
        ("max_iterations", True),
        ("stall_iterations", 2.0),
        ("keypoint_interval", "5"),
        ("mu_init", "abc"),
        ("armijo", None),
        ("mu_factor", [2.0]),
        ("mu_factor", np.inf),
        ("min_step", True),
        ("keypoint_tolerance", "0.1"),
        ("regularization", 3),
        ("derivative_method", None),
        ("final_policy", "yes"),
        ("final_policy", 1),
    ],
)
def test_options_reject_wrong_types_with_an_input_error(field, value):
    with pytest.raises(InputError, match=field.replace("_", "[_ ]")):
        Single(**{field: value})


def test_options_accept_numpy_numbers():
    options = Single(workers=np.int64(2), mu_init=np.float32(1.0), final_policy=np.True_)
    assert type(options.workers) is int and options.workers == 2
    assert options.final_policy is True


def test_time_limit_stops_with_the_best_so_far_and_its_policy():
    problem = fake_problem(NONLINEAR)
    full, _ = solve(problem, Single())
    limited, _ = solve(problem, Single(time_limit=1e-9))  # spent after the first iteration
    assert limited.status is SolveStatus.TIME_LIMIT and limited.iterations == 1
    assert limited.cost == full.history[0].cost < limited.initial_cost
    gains, _ = fresh_gains(problem, limited.xs, limited.us,
                           limited.final_regularization)
    np.testing.assert_allclose(limited.gains, gains, rtol=1e-12, atol=1e-12)
    # The per-solve override, and a limit never reached changes nothing.
    override, _ = solve(problem, Single(), time_limit=1e-9)
    assert override.status is SolveStatus.TIME_LIMIT and override.iterations == 1
    roomy, _ = solve(problem, Single(time_limit=3600.0))
    assert roomy.status is full.status and np.array_equal(roomy.us, full.us)
    with pytest.raises(InputError, match="time_limit"):
        Single(time_limit=-1.0)
    with pytest.raises(InputError, match="time_limit"):
        solve(problem, Single(), time_limit=float("nan"))


def test_a_callback_answering_a_status_stops_with_it():
    result, _ = solve(fake_problem(NONLINEAR), Single(),
                      callback=lambda r: SolveStatus.INTERRUPTED if r.iteration == 2 else None)
    assert result.status is SolveStatus.INTERRUPTED and result.iterations == 2


def test_a_problem_below_pool_min_work_runs_serially_and_alike():
    # Issue 21, item 3: a system so small that its Jacobians cost less than the workers' start
    # (and the shipping) runs serially; the results are the same either way.
    from hydroilqr.ilqr.options import problem_work

    problem = fake_problem(FAILS_ABOVE_2)
    register_system(problem.dynamics.recipe, problem.dynamics)
    work = problem_work(problem)
    assert work == N * (2 + 1)
    serial, _ = solve(problem, Single(mu_init=1e-3, max_iterations=6))
    submitted = {}
    for threshold in (work + 1, work, 0):
        with _CountingExecutor(2) as executor:
            options = Single(mu_init=1e-3, max_iterations=6, pool_min_work=threshold)
            solver = ILQR(options, differentiator=FakeJacobian(), pool=WorkerPool(2, executor))
            result = solver.solve(problem)
        submitted[threshold] = executor.chunks + executor.trials
        assert np.array_equal(result.xs, serial.xs) and result.cost == serial.cost
        assert np.array_equal(result.gains, serial.gains)
    assert submitted[work + 1] == 0 < submitted[work] == submitted[0]


def test_the_solvers_own_pool_starts_in_the_background_and_is_used_once_warm():
    from hydroilqr.tasks.cart_pole_wall import make_problem

    problem = make_problem(horizon=30)  # 150 partial-knots
    options = Single(max_iterations=4, derivative_method="forward")
    serial = ILQR(options).solve(problem)
    with ILQR(replace(options, workers=2)) as small:  # below the default pool_min_work
        alike = small.solve(problem)
        assert small.pool.executor._processes in (None, {})  # no worker was ever started
    with ILQR(replace(options, workers=2, pool_min_work=0)) as solver:
        state = solver.start(problem)
        assert solver.pool_for(problem) is None  # starting: this step runs here
        solver.iterate(state)
        deadline = time.monotonic() + 120
        while solver.pool_for(problem) is None and time.monotonic() < deadline:
            time.sleep(0.05)
        assert solver.pool_for(problem) is solver.pool  # warm: the next steps use it
        while solver.iterate(state) is None:
            pass
        pooled = solver.finish(state)
    for result in (alike, pooled):
        assert np.array_equal(result.xs, serial.xs) and result.cost == serial.cost
        assert np.array_equal(result.gains, serial.gains)
