"""hydroilqr: contact-implicit trajectory optimization with iLQR over hydroelastic contact."""

from .costs import (
    QuadraticRunningCost,
    QuadraticTerminalCost,
    RunningCost,
    RunningExpansion,
    TerminalCost,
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
    "Differentiator",
    "DrakeDynamics",
    "DynamicsConfig",
    "DynamicsError",
    "ForwardDifference",
    "HydroIlqrError",
    "InputError",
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
    "SystemBuilder",
    "TerminalCost",
    "TerminalExpansion",
    "load_result",
    "make_differentiator",
    "save_result",
    "solve",
]
