"""Costs of a trajectory: named terms that sum (quadratic, frame, contact-seeking terms)."""

from hydroilqr.costs.base import (
    CostSum,
    CostTerm,
    RunningCost,
    RunningExpansion,
    TermExpansion,
    TerminalCost,
    TerminalCostSum,
    TerminalExpansion,
)
from hydroilqr.costs.quadratic import (
    InputTerm,
    QuadraticRunningCost,
    QuadraticTerminalCost,
    StateTerm,
)

__all__ = [
    "CostSum",
    "CostTerm",
    "InputTerm",
    "QuadraticRunningCost",
    "QuadraticTerminalCost",
    "RunningCost",
    "RunningExpansion",
    "StateTerm",
    "TermExpansion",
    "TerminalCost",
    "TerminalCostSum",
    "TerminalExpansion",
]
