"""hydroilqr: contact-implicit trajectory optimization with iLQR over hydroelastic contact."""

from .costs import (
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
from .derivatives import (
    AutodiffJacobian,
    CentralDifference,
    Differentiator,
    ForwardDifference,
    make_differentiator,
)
from .dynamics import DrakeDynamics, DynamicsConfig, SystemBuilder
from .errors import DynamicsError, HydroIlqrError, InputError
from .frame_costs import FrameOrientationTerm, FramePositionTerm
from .io import LoadedResult, load_result, save_result
from .problem import Problem
from .result import IterationRecord, Policy, SolveResult, SolveStatus
from .solver import ILQR, SolverOptions, solve
from .state import StateSpace

__version__ = "0.1.0"

__all__ = [
    "ILQR",
    "AutodiffJacobian",
    "CentralDifference",
    "CostSum",
    "CostTerm",
    "Differentiator",
    "DrakeDynamics",
    "DynamicsConfig",
    "DynamicsError",
    "ForwardDifference",
    "FrameOrientationTerm",
    "FramePositionTerm",
    "HydroIlqrError",
    "InputError",
    "InputTerm",
    "IterationRecord",
    "LoadedResult",
    "Policy",
    "Problem",
    "QuadraticRunningCost",
    "QuadraticTerminalCost",
    "RunningCost",
    "RunningExpansion",
    "SolveResult",
    "SolveStatus",
    "SolverOptions",
    "StateSpace",
    "StateTerm",
    "SystemBuilder",
    "TermExpansion",
    "TerminalCost",
    "TerminalCostSum",
    "TerminalExpansion",
    "load_result",
    "make_differentiator",
    "save_result",
    "solve",
]
