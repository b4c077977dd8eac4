"""The portfolio strategy on the fake system: the best member wins, bookkeeping, cancellation."""

import multiprocessing
import os
import time
from dataclasses import replace

import numpy as np
import pytest
from systems import FakeDynamics, FakeJacobian
from test_solver_flow import NONLINEAR, fake_problem

from hydroilqr import ILQR, InputError, SolverOptions, SolveStatus
from hydroilqr.ilqr.portfolio import DEFAULT_MEMBERS, PAPER_CHANGES, Member, Portfolio
from hydroilqr.ilqr.schedule import CancelRule


def Single(**fields):
    """SolverOptions of one solver (the default strategy is a portfolio)."""
    return SolverOptions(**{"strategy": "single", **fields})

FAST = Member("fast", {"regularization": "none"})  # exact Newton steps on the fake system
# mu barely relaxes (factor 1.001): it crawls, far above FAST, for its 60 iterations.
SLOW = Member("slow", {"mu_init": 1e6, "mu_factor": 1.001, "rel_cost_tolerance": 0.0,
                       "max_iterations": 60})
#: What the fake-system tests run as the default members (the keypoint scouts need Drake).
TWO = DEFAULT_MEMBERS[:2]


def solve_single(problem, options):
    return ILQR(options, differentiator=FakeJacobian()).solve(problem)


def test_the_cheapest_member_is_returned_as_its_single_solve_would_be():
    problem = fake_problem(NONLINEAR)
    options = Single(max_iterations=3)
    members = (Member("damped"), Member("undamped", {"mu_init": 0.0}), FAST)
    solver = ILQR(options, differentiator=FakeJacobian())
    result = Portfolio(solver, members, rule=None).solve(problem)
    singles = {m.name: solve_single(problem, Single(max_iterations=3, **m.changes))
               for m in members}
    best = min(singles, key=lambda name: singles[name].cost)
    assert result.member == best
    reference = singles[best]
    assert np.array_equal(result.xs, reference.xs) and result.cost == reference.cost
    assert np.array_equal(result.gains, reference.gains)  # the winner's final policy
    untimed = [(r.iteration, r.cost, r.step_size, r.regularization, r.accepted)
               for r in (*result.history, *reference.history)]
    assert untimed[: reference.iterations] == untimed[reference.iterations :]  # winner's own
    summary = {m["name"]: m for m in result.members}
    assert [m["name"] for m in result.members] == [m.name for m in members]
    assert sum(m["chosen"] for m in result.members) == 1 and summary[best]["chosen"]
    for name, single in singles.items():
        assert summary[name]["cost"] == single.cost
        assert summary[name]["iterations"] == single.iterations
        assert summary[name]["status"] == single.status.value


def test_a_stalled_member_worse_than_a_finished_one_is_cancelled():
    problem = fake_problem(NONLINEAR)
    solver = ILQR(Single(), differentiator=FakeJacobian())
    result = Portfolio(solver, (SLOW, FAST)).solve(problem)
    summary = {m["name"]: m for m in result.members}
    assert result.member == "fast" and summary["fast"]["status"] == "converged"
    assert summary["slow"]["status"] == "cancelled"
    assert "above the leader" in summary["slow"]["reason"]  # the result says why
    assert "reason" not in summary["fast"]
    alone = solve_single(problem, Single(**SLOW.changes))
    assert summary["slow"]["iterations"] < alone.iterations
    assert summary["slow"]["cost"] > result.cost
    # Without pruning it runs to its own end.
    full = Portfolio(solver, (SLOW, FAST), rule=None).solve(problem)
    assert {m["name"]: m["iterations"] for m in full.members}["slow"] == alone.iterations


def test_a_plateau_with_a_large_expected_reduction_then_a_drop_is_not_cancelled():
    # Issue 21: a member stuck for 9 iterations, longer than the rule's window (its trials
    # fail, like Drake's in contact) while its model expects a large reduction, which then
    # drops below the leader.
    problem = fake_problem(FakeDynamics(c=3.0, fail_above=2.0))
    solver = ILQR(Single(), differentiator=FakeJacobian())
    # mu starts at 0 and is raised from 1e-12 after each failed search: 9 failed iterations.
    plateau = Member("plateau", {"mu_init": 0.0, "min_step": 0.5, "mu_min": 1e-12})
    capped = Member("capped", {"max_iterations": 1, "mu_init": 1.0})  # stops at once, lower
    alone = solve_single(problem, Single(**plateau.changes))
    assert all(not r.accepted and r.expected_reduction > 500 for r in alone.history[:9])
    assert CancelRule().window < 9
    result = Portfolio(solver, (capped, plateau)).solve(problem)
    summary = {m["name"]: m for m in result.members}
    assert summary["capped"]["cost"] < alone.initial_cost  # the leader through the plateau
    assert result.member == "plateau" and summary["plateau"]["status"] != "cancelled"
    # Then, leading, it stops polishing once it gains < 3 % in the rule's window.
    assert alone.cost <= result.cost < 1.01 * alone.cost < summary["capped"]["cost"]
    # Judged by its pace alone (the expected reduction ignored), it would have been dropped.
    blind = Portfolio(solver, (capped, plateau), rule=CancelRule(expected=0.0)).solve(problem)
    assert {m["name"]: m["status"] for m in blind.members}["plateau"] == "cancelled"
    assert blind.cost > result.cost


def test_the_rule_is_checked():
    with pytest.raises(InputError, match="factor"):
        CancelRule(factor=0.0)
    with pytest.raises(InputError, match="window"):
        CancelRule(window=0)
    with pytest.raises(InputError, match="expected"):
        CancelRule(expected=-1.0)
    with pytest.raises(InputError, match="rule"):
        Portfolio(ILQR(Single(), differentiator=FakeJacobian()), rule="aggressive")


def test_a_member_still_descending_is_not_cancelled():
    problem = fake_problem(NONLINEAR)
    solver = ILQR(Single(), differentiator=FakeJacobian())
    # Damped: worse than FAST after FAST stops, but each iteration still gains > 1 %.
    result = Portfolio(solver, (Member("damped"), FAST)).solve(problem)
    damped = result.members[0]
    assert damped["status"] != "cancelled"
    assert damped["iterations"] == solve_single(problem, Single()).iterations


def test_callback_true_stops_every_member():
    problem = fake_problem(NONLINEAR)
    solver = ILQR(Single(), differentiator=FakeJacobian())
    seen = []

    def stop_at_third(record):
        seen.append(record)
        return len(seen) == 3

    result = Portfolio(solver, (Member("damped"), FAST)).solve(problem, callback=stop_at_third)
    assert len(seen) == 3  # damped 1, fast 1, damped 2
    assert result.status is SolveStatus.STOPPED_BY_CALLBACK
    assert {m["status"] for m in result.members} == {"stopped_by_callback"}


def test_strategy_option_runs_the_default_members_and_a_warm_start_runs_single():
    problem = fake_problem(NONLINEAR)
    # With the paper's derivative method, every member shares the fake differentiator.
    options = Single(strategy="portfolio", derivative_method="autodiff")
    solver = ILQR(options, differentiator=FakeJacobian())
    result = solver.solve(problem)
    # All four join a problem this small; with the caller's Jacobians the scouts use them too.
    assert [m["name"] for m in result.members] == [m.name for m in DEFAULT_MEMBERS]
    paper = solve_single(problem, Single(**PAPER_CHANGES))
    damped = solve_single(problem, Single())
    assert result.cost == min(paper.cost, damped.cost)
    warm = solver.solve(problem, mu0=1e-3)
    assert warm.members == () and warm.member == ""
    single = ILQR(Single(), differentiator=FakeJacobian()).solve(problem, mu0=1e-3)
    assert warm.cost == single.cost and warm.iterations == single.iterations


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    return True


def test_members_on_a_pool_leave_no_processes_behind():
    problem = fake_problem(FakeDynamics(c=3.0, fail_above=2.0))
    options = Single(strategy="portfolio", workers=2, derivative_method="autodiff",
                     pool_min_work=0)
    with ILQR(options, differentiator=FakeJacobian()) as s:  # workers rebuild the fake
        s.pool.warm_up(problem.dynamics)
        result = s.solve(problem)
        pids = {f.result() for f in [s.pool.executor.submit(os.getpid) for _ in range(4)]}
    assert result.member in [m.name for m in DEFAULT_MEMBERS] and len(result.members) == 4
    assert pids and os.getpid() not in pids
    deadline = time.monotonic() + 10.0
    while any(_alive(pid) for pid in pids) and time.monotonic() < deadline:
        time.sleep(0.05)
    assert not any(_alive(pid) for pid in pids)
    assert multiprocessing.active_children() == []


def test_portfolio_arguments_are_checked():
    solver = ILQR(Single(), differentiator=FakeJacobian())
    with pytest.raises(InputError, match="at least one"):
        Portfolio(solver, ())
    with pytest.raises(InputError, match="distinct"):
        Portfolio(solver, (FAST, FAST))
    with pytest.raises(InputError, match="strategy"):
        Single(strategy="best")


def test_the_paper_member_is_the_vanilla_baseline():
    # Except for the iteration cap, which is the portfolio's (vanilla's 1000 is never needed).
    paper = replace(Single(), **PAPER_CHANGES)
    assert replace(paper, max_iterations=1000) == SolverOptions.vanilla()


def test_a_stalled_leader_stops_once_another_member_has():
    problem = fake_problem(NONLINEAR)
    solver = ILQR(Single(), differentiator=FakeJacobian())
    capped = Member("capped", {"max_iterations": 1, "mu_init": 1e8})  # one tiny step
    crawl = Member("crawl", {"mu_init": 1e5, "mu_factor": 1.001, "rel_cost_tolerance": 0.0})
    rule = CancelRule(stall_leader=True)
    result = Portfolio(solver, (capped, crawl), rule=rule).solve(problem)
    summary = {m["name"]: m for m in result.members}
    assert result.member == "crawl" and summary["crawl"]["status"] == "stalled"
    assert result.status is SolveStatus.CONVERGED
    assert summary["crawl"]["iterations"] == CancelRule().window
    assert "gained" in summary["crawl"]["reason"]
    assert summary["crawl"]["cost"] < summary["capped"]["cost"]
    alone = solve_single(problem, Single(**crawl.changes))
    assert alone.iterations > 3 and alone.cost < result.cost  # it would have gone on


def test_by_default_a_leader_on_a_plateau_runs_to_its_own_end():
    # The stalled-leader stop is off by default: a leader's slow stretch is not its end (the
    # Kinova lift's damped member crept at 43 for 8 iterations, then fell to 2.96 alone).
    problem = fake_problem(NONLINEAR)
    solver = ILQR(Single(), differentiator=FakeJacobian())
    capped = Member("capped", {"max_iterations": 1, "mu_init": 1e8})
    crawl = Member("crawl", {"mu_init": 1e5, "mu_factor": 1.001, "rel_cost_tolerance": 0.0})
    result = Portfolio(solver, (capped, crawl)).solve(problem)
    alone = solve_single(problem, Single(**crawl.changes))
    summary = {m["name"]: m for m in result.members}
    assert result.member == "crawl" and summary["crawl"]["status"] == alone.status.value
    assert result.iterations == alone.iterations > CancelRule().window
    assert result.cost == alone.cost


def test_a_reference_member_leading_runs_to_its_own_end():
    problem = fake_problem(NONLINEAR)
    solver = ILQR(Single(), differentiator=FakeJacobian())
    capped = Member("capped", {"max_iterations": 1, "mu_init": 1e8})
    crawl = Member("crawl", {"mu_init": 1e5, "mu_factor": 1.001, "rel_cost_tolerance": 0.0},
                   reference=True)
    result = Portfolio(solver, (capped, crawl)).solve(problem)
    alone = solve_single(problem, Single(**crawl.changes))
    summary = {m["name"]: m for m in result.members}
    assert result.member == "crawl" and summary["crawl"]["status"] == alone.status.value
    assert result.iterations == alone.iterations > 3 and result.cost == alone.cost


def _untimed(result):
    members = [{k: v for k, v in m.items() if k != "time_s"} for m in result.members]
    history = [(r.iteration, r.cost, r.step_size, r.regularization, r.accepted,
                r.line_search_trials) for r in result.history]
    return members, history


@pytest.mark.parametrize("members", [TWO, (SLOW, FAST, Member("damped"))])
def test_side_by_side_rounds_equal_taking_turns(members):
    problem = fake_problem(NONLINEAR)
    with ILQR(Single(workers=2, derivative_method="autodiff", pool_min_work=0)) as s:
        s.differentiator.inner = FakeJacobian()
        s.pool.warm_up(problem.dynamics)
        both = [Portfolio(s, members, side_by_side=flag).solve(problem) for flag in (True, False)]
    assert both[0].member == both[1].member
    for name in ("xs", "us", "gains", "feedforward"):
        assert np.array_equal(getattr(both[0], name), getattr(both[1], name))
    assert _untimed(both[0]) == _untimed(both[1])


@pytest.mark.parametrize("stop_at", [1, 3, 4])
def test_a_callback_stop_side_by_side_equals_taking_turns(stop_at):
    # Issue 24, bug 3: side by side, a round's later members had stepped (their records never
    # reaching the callback) when an earlier member's record stopped the solve.
    problem = fake_problem(NONLINEAR)
    members = (Member("damped"), FAST, SLOW)
    outcomes = []
    with ILQR(Single(workers=2, derivative_method="autodiff", pool_min_work=0)) as s:
        s.differentiator.inner = FakeJacobian()
        s.pool.warm_up(problem.dynamics)
        for flag in (True, False):
            seen = []

            def stop(record, seen=seen):
                seen.append((stop.member, record.iteration, record.cost))
                return len(seen) == stop_at

            stop.member = ""
            result = Portfolio(s, members, side_by_side=flag).solve(problem, callback=stop)
            outcomes.append((result, seen))
    (both, seen_both), (turns, seen_turns) = outcomes
    assert seen_both == seen_turns and len(seen_turns) == stop_at
    assert both.status is turns.status is SolveStatus.STOPPED_BY_CALLBACK
    assert _untimed(both) == _untimed(turns)
    for name in ("xs", "us", "gains"):
        assert np.array_equal(getattr(both, name), getattr(turns, name))
    # Every member's iterations are those the callback saw.
    counts = {m["name"]: m["iterations"] for m in both.members}
    assert counts == {m.name: sum(1 for s in seen_both if s[0] == m.name) for m in members}


def test_side_by_side_on_drake_equals_taking_turns():
    from hydroilqr.tasks import cart_pole_wall

    problem = cart_pole_wall.make_problem(horizon=25)
    with ILQR(SolverOptions(workers=2, pool_min_work=0)) as s:  # the default: a portfolio
        s.pool.warm_up(problem.dynamics)
        both = [Portfolio(s, side_by_side=flag).solve(problem) for flag in (True, False)]
    for name in ("xs", "us", "gains"):
        assert np.array_equal(getattr(both[0], name), getattr(both[1], name))
    assert _untimed(both[0]) == _untimed(both[1])
    assert both[0].cost < both[0].initial_cost


def test_cli_strategy_flag_and_member_rows(tmp_path, capsys):
    import json

    from hydroilqr.cli.app import main

    base = ["solve", "cart-pole-wall", "--horizon", "5", "--workers", "1", "--verbose"]
    assert main([*base, "-o", str(tmp_path / "p")]) == 0
    captured = capsys.readouterr()
    line = json.loads(captured.out.strip().splitlines()[-1])
    assert line["member"] in ("damped", "paper")
    rows = [r.split()[0] for r in captured.err.splitlines()[2:] if r.strip()]
    assert {"damped", "paper"} <= set(rows)  # each row names its member
    assert main([*base, "--strategy", "single", "-o", str(tmp_path / "s")]) == 0
    captured = capsys.readouterr()
    assert "member" not in json.loads(captured.out.strip().splitlines()[-1])
    assert "member" not in captured.err


@pytest.mark.parametrize("side_by_side", [True, False])
def test_a_portfolio_time_limit_stops_every_member_after_the_round(side_by_side):
    problem = fake_problem(NONLINEAR)
    members = (Member("damped"), FAST, SLOW)
    with ILQR(Single(workers=2, derivative_method="autodiff", time_limit=1e-9,
                     pool_min_work=0)) as s:
        s.differentiator.inner = FakeJacobian()
        s.pool.warm_up(problem.dynamics)
        result = Portfolio(s, members, side_by_side=side_by_side).solve(problem)
    first = {m.name: solve_single(problem, Single(**{**m.changes, "max_iterations": 1}))
             for m in members}
    assert result.status is SolveStatus.TIME_LIMIT
    assert [m["iterations"] for m in result.members] == [1, 1, 1]
    assert {m["status"] for m in result.members} == {"time_limit"}
    best = min(first, key=lambda name: first[name].cost)
    assert result.member == best and result.cost == first[best].cost
    assert np.array_equal(result.gains, first[best].gains)  # the policy of its trajectory


def test_a_member_may_start_from_its_own_guess():
    problem = fake_problem(NONLINEAR)
    given = np.full((problem.horizon, problem.nu), 0.5)
    solver = ILQR(Single(max_iterations=4), differentiator=FakeJacobian())
    members = (Member("given"), Member("zero", guess="zero"))
    result = Portfolio(solver, members, rule=None).solve(problem, given)
    from_zero = ILQR(Single(max_iterations=4), differentiator=FakeJacobian()).solve(problem)
    summary = {m["name"]: m for m in result.members}
    assert summary["zero"]["cost"] == from_zero.cost
    assert summary["given"]["cost"] == solve_single_from(problem, given).cost != from_zero.cost
    with pytest.raises(InputError, match="member guess"):
        Member("x", guess="random")


def solve_single_from(problem, us0):
    return ILQR(Single(max_iterations=4), differentiator=FakeJacobian()).solve(problem, us0)


def test_a_gravity_guess_holds_the_start_against_gravity():
    from pathlib import Path

    from hydroilqr.tasks.spec import problem_from_spec, read_spec

    spec = read_spec(Path(__file__).parents[2] / "examples" / "own_robot" / "reach.toml")
    problem, us0 = problem_from_spec(spec, horizon=3)  # its initial_guess is "gravity"
    guess = Member("g", guess="gravity").initial_inputs(problem, np.zeros_like(us0))
    np.testing.assert_allclose(guess, us0, rtol=0, atol=1e-12)
    assert np.any(np.abs(guess) > 0.1)
