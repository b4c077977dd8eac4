"""Costs of a trajectory: named terms that sum (quadratic, frame, contact-seeking terms)."""

from hydroilqr.costs.base import (
    CostSum,
    CostTerm,
    InputTerm,
    QuadraticRunningCost,
    QuadraticTerminalCost,
    RunningCost,
    RunningExpansion,
    StateTerm,
    TermExpansion,
    TerminalCost,
    TerminalCostSum,
    TerminalExpansion,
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
