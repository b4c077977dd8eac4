"""The benchmark's same-quality timing: seconds until the baseline's cost is first reached."""

import numpy as np

from hydroilqr.core.result import IterationRecord, SolveResult, SolveStatus
from hydroilqr.core.state import StateSpace
from hydroilqr.tasks.benchmark import _time_to_cost


def result_with_costs(costs, initial=10.0):
    history = tuple(IterationRecord(i + 1, c, 1.0, 1.0, 1.0, 0.0, True, 1, 0.5, 0.25, 0.25)
                    for i, c in enumerate(costs))
    return SolveResult(np.zeros((2, 2)), np.zeros((1, 1)), np.zeros((1, 1, 2)), np.zeros((1, 1)),
                       costs[-1], SolveStatus.CONVERGED, history, 3.0, StateSpace(1, 1),
                       np.array([-np.inf]), np.array([np.inf]), 0.1, initial)


def test_time_to_cost():
    r = result_with_costs([8.0, 5.0, 4.0])
    assert _time_to_cost(r, 5.0) == 2.0  # two iterations of 1 s each
    assert _time_to_cost(r, 4.5) == 3.0
    assert _time_to_cost(r, 3.0) is None
    assert _time_to_cost(r, 12.0) == 0.0  # the initial guess was already as good


def test_comparison_table_lists_every_comparison():
    from rich.console import Console

    from hydroilqr.viz.progress import comparison_table

    records = [
        {"case": "a", "kind": "solve"},
        {"case": "cart-pole-wall", "kind": "comparison", "cost_vanilla": 16.9,
         "cost_default": 4.79, "cost_not_worse": True, "speedup": 4.8,
         "speedup_to_baseline_cost": 14.3},
        {"case": "kinova-forward", "kind": "comparison", "cost_vanilla": 1.42,
         "cost_default": 2.44, "cost_not_worse": False, "speedup": 1.3,
         "speedup_to_baseline_cost": None},
    ]
    console = Console(record=True, width=120)
    comparison_table(records, console)
    text = console.export_text()
    assert "cart-pole-wall" in text and "14.30x" in text and "yes" in text
    row = next(line for line in text.splitlines() if "kinova-forward" in line)
    assert "no" in row and row.rstrip(" │").endswith("-")


def test_one_timed_solve_record_for_benchmark_and_robustness(monkeypatch):
    from systems import DoubleIntegrator

    from hydroilqr import (
        DrakeDynamics,
        DynamicsConfig,
        Problem,
        QuadraticRunningCost,
        QuadraticTerminalCost,
        SolverOptions,
    )
    from hydroilqr.tasks import robustness
    from hydroilqr.tasks.benchmark import _solve_record, solve_record

    dynamics = DrakeDynamics(DoubleIntegrator(), DynamicsConfig(0.05))
    space = dynamics.state_space
    problem = Problem(dynamics, np.array([0.5, 0.0]), 6,
                      QuadraticRunningCost(space, 1, np.eye(2), 0.1 * np.eye(1), np.zeros(2)),
                      QuadraticTerminalCost(space, 10 * np.eye(2), np.zeros(2)))
    options = SolverOptions(derivative_method="forward", max_iterations=3, strategy="single")
    us0 = np.zeros((6, 1))
    record, result = solve_record("tiny", "default", problem, us0, options, None)
    assert record == {"case": "tiny", "solver": "default", "kind": "solve", "cost": result.cost,
                      "status": result.status.value, "iterations": result.iterations,
                      "time_s": record["time_s"], "derivative_method": "forward", "workers": 1,
                      "trace": record["trace"]}
    assert [c for _, c in record["trace"]] == [result.initial_cost,
                                               *(r.cost for r in result.history)]
    assert record["time_s"] >= result.solve_time > 0
    full, _ = _solve_record("tiny", "default", problem, us0, options, None)
    assert set(full) == set(record) | {"phase_times_s", "iteration_times_s"}

    calls = []

    def spy(*args):
        calls.append(args[:2])
        return solve_record(*args)

    monkeypatch.setattr(robustness, "solve_record", spy)
    case = robustness.SuiteCase("tiny", "double-integrator", lambda horizon: (problem, us0),
                                lambda problem, xs, us: float(abs(xs[-1, 0])), "miss", {})
    row = robustness._solve(case, "vanilla", problem, us0, options, None)
    assert calls == [("tiny", "vanilla")]
    assert list(row)[:2] == ["case", "system"]
    assert set(row) == {"case", "system", "solver", "kind", "cost", "initial_cost", "miss",
                        "metric", "iterations", "status", "time_s", "derivative_method",
                        "workers", "trace"}
    assert (row["system"], row["metric"], row["solver"]) == ("double-integrator", "miss",
                                                             "vanilla")
