"""hydroilqr: contact-implicit trajectory optimization with iLQR over hydroelastic contact."""

from hydroilqr import _legacy
from hydroilqr.core.errors import DynamicsError, HydroIlqrError, InputError
from hydroilqr.core.result import IterationRecord, Policy, SolveResult, SolveStatus
from hydroilqr.core.state import StateSpace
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
from hydroilqr.costs.frame import FrameOrientationTerm, FramePositionTerm
from hydroilqr.costs.quadratic import (
    InputTerm,
    QuadraticRunningCost,
    QuadraticTerminalCost,
    StateTerm,
)
from hydroilqr.derivatives.methods import (
    AutodiffJacobian,
    CentralDifference,
    Differentiator,
    ForwardDifference,
    make_differentiator,
)
from hydroilqr.ilqr.options import SolverOptions
from hydroilqr.ilqr.solver import ILQR, solve
from hydroilqr.model.dynamics import DrakeDynamics, DynamicsConfig, SystemBuilder
from hydroilqr.problem import Problem
from hydroilqr.storage.results import LoadedResult, load_result, save_result

_legacy.install()  # hydroilqr.solver, hydroilqr.io, ... as before the layers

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
