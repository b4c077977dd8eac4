"""One solve in progress: the iterate and the solver's bookkeeping, advanced by ``ILQR.step``.

(The state *space* of a system is :mod:`hydroilqr.core.state`.)
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from enum import StrEnum

import numpy as np

from hydroilqr.core.result import IterationRecord, SolveStatus
from hydroilqr.problem import Problem


class StepOutcome(StrEnum):
    """What one :meth:`ILQR.step` did (``SolverState.outcome``)."""

    ACCEPTED = "accepted"  # the line search took a step
    REJECTED = "rejected"  # no trial step decreased the cost enough
    NO_DIRECTION = "no_direction"  # the backward pass failed at every allowed mu
    MODEL_CONVERGED = "model_converged"  # negligible expected reduction: no line search run


@dataclass(eq=False)
class SolverState:
    """One solve in progress: the iterate and the solver's bookkeeping (see :meth:`ILQR.start`).

    Attributes:
        problem: The problem being solved.
        xs: (N+1, nx) current states. us: (N, nu) current inputs. cost: Their cost.
        initial_cost: Cost of the initial guess.
        mu: Regularization of the next backward pass. delta: Factor of Tassa's mu schedule.
        max_iterations: Iteration cap. workers: Pool workers a step uses (1 without a pool).
        gains: (N, nu, ndx) K and feedforward: (N, nu) kappa of the latest backward pass
            (paper sign). policy_current: Whether they belong to ``xs``/``us``.
        started: ``time.perf_counter()`` at the start.
        history: The iteration records so far. recent: Relative cost reductions of the
            accepted steps. last_step: eps of the latest accepted step (0 after a rejection).
        A, B: Jacobians along ``xs``/``us``, None when they must be recomputed.
        outcome: What the latest step did. status: Why the solve stopped (None while running).
        policy_time: Seconds of the final policy's linearization and backward pass.
        time_limit: Seconds after ``started`` at which :meth:`ILQR.iterate` stops the solve
            (``time_limit`` status; 0: no limit).
        mu_raised: Whether the mu schedule has raised mu in this solve (after a rejection, a
            short step or a failed backward pass; see :class:`StopRule`).
    """

    problem: Problem
    xs: np.ndarray
    us: np.ndarray
    cost: float
    initial_cost: float
    mu: float
    max_iterations: int
    workers: int
    gains: np.ndarray
    feedforward: np.ndarray
    started: float
    delta: float = 1.0
    policy_current: bool = False
    history: list[IterationRecord] = field(default_factory=list)
    recent: list[float] = field(default_factory=list)
    last_step: float = 1.0
    A: np.ndarray | None = None
    B: np.ndarray | None = None
    outcome: StepOutcome | None = None
    status: SolveStatus | None = None
    policy_time: float = 0.0
    time_limit: float = 0.0
    mu_raised: bool = False

    def out_of_time(self) -> bool:
        """Whether the solve has used up its ``time_limit``."""
        return self.time_limit > 0.0 and time.perf_counter() - self.started >= self.time_limit

    @property
    def iteration(self) -> int:
        """Iterations run so far."""
        return len(self.history)

    def record(self, record: IterationRecord) -> IterationRecord:
        """Appends ``record`` to the history and returns it."""
        self.history.append(record)
        return record
