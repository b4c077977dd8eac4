"""A portfolio of iLQR configurations advanced side by side; the cheapest final trajectory wins.

On contact problems the first steps decide the basin: strongly damped steps (the default's
``mu_init``) stay near the initial guess, the paper's undamped steps jump elsewhere, and which is
better depends on the problem, not on a setting one can pick beforehand (issue 10: the damped
default ended up to 12x above the paper's cost on 5 of 9 untuned cart-pole variants, and 50x
below it on 3). A :class:`Portfolio` runs several members round-robin, one
:meth:`ILQR.step` each per round, on the solver's one worker pool and differentiator (each step
uses the whole pool; the members take turns), and returns the member with the lowest final cost,
with the feedback policy of its trajectory.

Once some member has stopped, a running member that has *stalled* (its last ``prune_window``
iterations together lowered its cost by less than ``prune_progress`` of it) stops too: it is
cancelled when a stopped member holds a lower cost (dominated), and otherwise ends as converged
(the lowest cost so far, polished no further: on the suite the damped member otherwise creeps to
its iteration cap at well under 1 % per iteration). Costs only decrease, so a member far above a
finished one that still moves fast is left to run: contact can open a new descent at any
iteration.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, replace

from .errors import InputError
from .problem import Problem
from .result import IterationRecord, SolveResult, SolveStatus

#: The paper's algorithm as a member, exactly ``SolverOptions.vanilla()`` (autodiff, plain
#: backtracking, no regularization, 1000 iterations) except for the workers: on the suite's
#: undamped first steps it is the member that leaves the initial guess's basin.
PAPER_CHANGES: dict = {
    "max_iterations": 1000,
    "derivative_method": "autodiff",
    "armijo": 0.0,
    "step_decrease": 0.5,
    "min_step": 1e-8,
    "regularization": "none",
    "mu_init": 0.0,
    "rel_cost_tolerance": 0.0,
    "abs_cost_tolerance": 1e-2,
    "expected_reduction_tolerance": 0.0,
    "keypoints": "off",
}


@dataclass(frozen=True)
class Member:
    """One configuration of a portfolio.

    Attributes:
        name: Label (in ``SolveResult.members``).
        changes: ``SolverOptions`` fields that differ from the portfolio's own options.
    """

    name: str
    changes: dict = field(default_factory=dict)


#: The default members: the solver's own (damped) options and the paper's undamped algorithm.
DEFAULT_MEMBERS: tuple[Member, ...] = (Member("damped"), Member("paper", PAPER_CHANGES))


@dataclass
class _Running:
    member: Member
    solver: object  # ILQR
    state: object  # SolverState
    cancelled: bool = False
    stalled: bool = False  # stopped by the portfolio while best: see the module docstring

    @property
    def running(self) -> bool:
        return self.state.status is None and not self.cancelled


_DERIVATIVE_FIELDS = ("derivative_method", "keypoints", "keypoint_interval", "keypoint_tolerance")


def _member_solver(solver, member: Member):
    """The member's solver: the portfolio's differentiator unless the member changes the
    derivative settings (then its own, on the same pool)."""
    from .solver import ILQR

    options = replace(solver.options, strategy="single", **member.changes)
    if any(getattr(options, f) != getattr(solver.options, f) for f in _DERIVATIVE_FIELDS):
        return ILQR(options, pool=solver.pool)
    return solver.with_options(options)


class Portfolio:
    """Runs the members of a portfolio on one solver's pool and differentiator.

    Args:
        solver: The :class:`~hydroilqr.solver.ILQR` whose options, pool and differentiator the
            members share (each member's options are the solver's with ``member.changes``).
        members: The configurations (default :data:`DEFAULT_MEMBERS`), at least one, with
            distinct names.
        prune_progress: Relative cost reduction over the last ``prune_window`` iterations below
            which a running member stops once another has (0: members run to their own end).
        prune_window: Iterations (>= 1) that ``prune_progress`` is measured over.
    """

    def __init__(self, solver, members: Sequence[Member] | None = None,
                 prune_progress: float = 1e-2, prune_window: int = 3) -> None:
        members = tuple(DEFAULT_MEMBERS if members is None else members)
        if not members:
            raise InputError("a portfolio needs at least one member")
        names = [m.name for m in members]
        if len(set(names)) != len(names):
            raise InputError(f"portfolio member names must be distinct, got {names}")
        if not prune_progress >= 0.0:
            raise InputError(f"prune_progress must be >= 0, got {prune_progress!r}")
        if not (isinstance(prune_window, int) and prune_window >= 1):
            raise InputError(f"prune_window must be a positive integer, got {prune_window!r}")
        self.solver = solver
        self.members = members
        self.prune_progress = prune_progress
        self.prune_window = prune_window
        self._solvers = [_member_solver(solver, m) for m in members]

    def solve(
        self,
        problem: Problem,
        us0=None,
        callback: Callable[[IterationRecord], object] | None = None,
        *,
        max_iterations: int | None = None,
        final_policy: bool | None = None,
    ) -> SolveResult:
        """Solves ``problem`` with every member from ``us0``; returns the best member's result.

        ``callback`` sees every member's records as they complete; returning ``True`` stops all
        members (status ``stopped_by_callback``). ``max_iterations`` caps each member.
        ``SolveResult.members`` lists each member's outcome (its status, ``cancelled`` or
        ``stalled``); ``solve_time`` is the whole portfolio's.
        """
        started = time.perf_counter()
        runs = [
            _Running(m, s, s.start(problem, us0, max_iterations=max_iterations))
            for m, s in zip(self.members, self._solvers, strict=True)
        ]
        stopped = False
        while not stopped and any(r.running for r in runs):
            for run in runs:
                if not run.running:
                    continue
                run.solver.iterate(run.state, None)
                if callback is not None and callback(run.state.history[-1]) is True:
                    stopped = True
                    break
            self._prune(runs)
        if stopped:
            for run in runs:
                if run.running:
                    run.state.status = SolveStatus.STOPPED_BY_CALLBACK
        # The lowest cost wins; ties go to the earlier member.
        best = min(runs, key=lambda r: r.state.cost)
        result = best.solver.finish(best.state, final_policy)
        summary = tuple(
            {
                "name": r.member.name,
                "cost": float(r.state.cost),
                "iterations": r.state.iteration,
                "status": "cancelled" if r.cancelled else (
                    "stalled" if r.stalled else r.state.status.value),
                "time_s": sum(rec.time_total for rec in r.state.history) + r.state.policy_time,
                "chosen": r is best,
            }
            for r in runs
        )
        return replace(result, solve_time=time.perf_counter() - started, members=summary,
                       member=best.member.name)

    def _prune(self, runs: list[_Running]) -> None:
        done = [r.state.cost for r in runs if r.state.status is not None and not r.cancelled]
        if not done or self.prune_progress <= 0.0:
            return
        best_done = min(done)
        for run in runs:
            if run.running and self._stalled(run.state):
                if run.state.cost > best_done:
                    run.cancelled = True
                else:
                    run.state.status = SolveStatus.CONVERGED
                    run.stalled = True

    def _stalled(self, state) -> bool:
        history = state.history
        if len(history) < self.prune_window:
            return False
        recent = history[-self.prune_window :]
        before = recent[0].cost + recent[0].actual_reduction
        progress = sum(r.actual_reduction for r in recent)
        return progress < self.prune_progress * abs(before)
