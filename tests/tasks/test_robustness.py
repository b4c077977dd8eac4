"""The robustness suite's machinery on two tiny cases: records, ratios, summary, CLI files."""

import json

import numpy as np
import pytest
from test_io_cli import run_cli

from hydroilqr.core.errors import InputError
from hydroilqr.tasks.robustness import (
    CART_POLE_RANGES,
    latin_hypercube,
    run_suite,
    select_cases,
    suite_cases,
    summarize,
)


def test_the_grid_is_fixed_and_large_enough():
    cases = suite_cases()
    names = [c.name for c in cases]
    assert len(names) == len(set(names)) >= 30
    assert {c.system for c in cases} == {"cart-pole", "kinova", "pusher", "acrobot", "push-box"}
    assert sum(c.system == "kinova" for c in cases) >= 6
    # Same seed, same sample: the grid does not move between runs.
    assert [c.params for c in suite_cases()] == [c.params for c in cases]
    for case in (c for c in cases if c.system == "cart-pole"):
        for name, low, high in CART_POLE_RANGES:
            assert low <= case.params[name] <= high


def test_latin_hypercube_fills_every_stratum():
    points = latin_hypercube(7, 3, seed=1)
    assert points.shape == (7, 3)
    for column in points.T:  # one point in each seventh of [0, 1), per dimension
        assert sorted(np.floor(column * 7).astype(int)) == list(range(7))


def test_case_globs_and_unknown_pattern():
    assert [c.name for c in select_cases(["kinova-right*"])] == ["kinova-right",
                                                               "kinova-right-unlimited"]
    with pytest.raises(InputError, match="no robustness case"):
        select_cases(["nothing-*"])


def test_suite_records_and_ratio_arithmetic():
    cases = select_cases(["cart-pole-01", "pusher-ahead-y+0.06"])
    emitted = []
    records = run_suite(cases, workers=1, horizon=8, emit=emitted.append)
    assert records == emitted and len(records) == 6
    solves = [r for r in records if r["kind"] == "solve"]
    comparisons = [r for r in records if r["kind"] == "comparison"]
    assert [c["case"] for c in comparisons] == ["cart-pole-01", "pusher-ahead-y+0.06"]
    for r in solves:
        assert r["solver"] in ("default", "vanilla")
        for key in ("cost", "initial_cost", "iterations", "status", "time_s", "metric",
                    "derivative_method"):
            assert key in r
        assert r["cost"] <= r["initial_cost"] and np.isfinite(r[r["metric"]])
    for c in comparisons:
        d, v = (next(r for r in solves if r["case"] == c["case"] and r["solver"] == s)
                for s in ("default", "vanilla"))
        assert c["cost_ratio"] == d["cost"] / v["cost"]
        assert c["time_ratio"] == d["time_s"] / v["time_s"]
        assert c[f"{c['metric']}_default"] == d[d["metric"]]
        assert c["params"] == next(x.params for x in cases if x.name == c["case"])
        # When the default first held the paper's final cost, read off its trace.
        times, costs = zip(*d["trace"], strict=True)
        assert costs[0] == d["initial_cost"] and list(costs) == sorted(costs, reverse=True)
        assert list(times) == sorted(times) and costs[-1] == pytest.approx(d["cost"])
        reached = c["time_to_vanilla_cost_s"]
        if d["cost"] <= v["cost"]:
            first = next(t for t, cost in d["trace"] if cost <= v["cost"] * (1 + 1e-12))
            assert reached == first <= d["time_s"]
        else:
            assert reached is None
    s = summarize(records)
    ratios = [c["cost_ratio"] for c in comparisons]
    assert s["worst_cost_ratio"] == max(ratios) and s["median_cost_ratio"] == np.median(ratios)
    assert s["time_default_s"] == pytest.approx(sum(d["time_s"] for d in solves
                                                    if d["solver"] == "default"))
    assert s["total_time_ratio"] == s["time_default_s"] / s["time_vanilla_s"]


def test_summary_of_known_ratios():
    records = [{"kind": "comparison", "case": n, "cost_ratio": r, "time_default_s": td,
                "time_vanilla_s": tv, "time_to_vanilla_cost_s": reach}
               for n, r, td, tv, reach in (("a", 0.5, 1.0, 2.0, 0.25), ("b", 1.2, 3.0, 1.0, None),
                                           ("c", 0.9, 1.0, 1.0, 0.5))]
    s = summarize(records)
    assert (s["worst_case"], s["worst_cost_ratio"], s["median_cost_ratio"]) == ("b", 1.2, 0.9)
    assert s["cases_worse_than_1.01"] == 1 and s["total_time_ratio"] == 5.0 / 4.0
    assert s["cases_reaching_vanilla_cost"] == 2 and s["time_to_vanilla_cost_s"] == 0.75


def test_cli_suite_writes_lines_and_figure(tmp_path, capsys):
    out = tmp_path / "suite"
    code, stdout, stderr = run_cli(capsys, "benchmark", "--suite", "robustness", "--quick",
                                   "--cases", "cart-pole-*", "--workers", "1",
                                   "--option", "mu_init=1", "-o", str(out))
    assert code == 0
    lines = [json.loads(line) for line in stdout.splitlines()]
    assert [r["kind"] for r in lines] == ["solve", "solve", "comparison", "summary"]
    assert (out / "ratios.png").stat().st_size > 0
    assert len((out / "robustness.jsonl").read_text().splitlines()) == 4
    assert "worst cost ratio" in stderr


def test_cli_suite_bad_options(tmp_path, capsys):
    bad = tmp_path / "opts.json"
    bad.write_text('{"mu_inti": 1}')
    code, _, stderr = run_cli(capsys, "benchmark", "--suite", "robustness", "--quick",
                              "--solver-options", str(bad), "-o", str(tmp_path / "x"))
    assert code == 2 and "mu_inti" in stderr and not (tmp_path / "x").exists()
    code, _, stderr = run_cli(capsys, "benchmark", "--quick", "-o", str(tmp_path / "y"))
    assert code == 2 and "--suite" in stderr


def test_a_diverged_state_is_an_error_not_an_abort():
    # Found by the suite: an undamped line-search trial overflowed the cart-pole's state, and
    # Drake aborted the whole process on the next step. Run apart so an abort fails this test.
    import subprocess
    import sys

    code = ("import numpy as np\n"
            "from hydroilqr.errors import DynamicsError\n"
            "from hydroilqr.examples.cart_pole_wall import make_problem\n"
            "dyn = make_problem().dynamics\n"
            "try:\n"
            "    dyn.step(np.array([0.0, np.nan, 0.0, 0.0]), np.zeros(1))\n"
            "except DynamicsError as exc:\n"
            "    print('DynamicsError:', exc)\n")
    run = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         timeout=120)
    assert run.returncode == 0, run.stderr
    assert "DynamicsError: the state has NaN or inf entries" in run.stdout


def test_a_holdout_seed_draws_other_cases_from_the_same_ranges():
    from hydroilqr.tasks.robustness import CART_POLE_RANGES, select_cases

    suite = select_cases(["cart-pole-*", "pusher-*"])
    held = select_cases(["cart-pole-*", "pusher-*"], holdout_seed=7)
    again = select_cases(["cart-pole-*", "pusher-*"], holdout_seed=7)
    assert len(held) == len(suite) == 27
    assert [c.params for c in held] == [c.params for c in again]
    assert not {c.name for c in held} & {c.name for c in suite}
    for case in held:
        if case.system == "cart-pole":
            for name, low, high in CART_POLE_RANGES:
                assert low <= case.params[name] <= high
        else:
            assert -0.06 <= case.params["pusher_offset"] <= 0.06


def test_users_cases_run_with_their_users_options_unless_the_caller_set_them():
    from hydroilqr import SolverOptions
    from hydroilqr.tasks.robustness import USER_OPTIONS, with_case_changes

    acrobot, push_box = select_cases(["acrobot-swingup"])[0], select_cases(["push-box-wall"])[0]
    assert with_case_changes(SolverOptions(), acrobot) == SolverOptions(**USER_OPTIONS)
    mine = SolverOptions(max_iterations=7)
    assert with_case_changes(mine, acrobot).max_iterations == 7
    assert with_case_changes(mine, acrobot).stall_iterations == USER_OPTIONS["stall_iterations"]
    assert with_case_changes(mine, push_box) == mine
    problem, us0 = acrobot.build(3)
    assert problem.horizon == 3 and problem.nu == 1 and us0.shape == (3, 1)
    xs = problem.dynamics.rollout(problem.x0, us0)
    assert acrobot.metric(problem, xs, us0) == pytest.approx(np.pi)  # still hanging
