"""The benchmark's same-quality timing: seconds until the baseline's cost is first reached."""

import numpy as np

from hydroilqr.benchmark import _time_to_cost
from hydroilqr.result import IterationRecord, SolveResult, SolveStatus
from hydroilqr.state import StateSpace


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

    from hydroilqr.progress import comparison_table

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
