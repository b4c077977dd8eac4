"""A portfolio of iLQR configurations advanced side by side; the cheapest final trajectory wins.

On contact problems the first steps decide the basin: strongly damped steps (the default's
``mu_init``) stay near the initial guess, the paper's undamped steps jump elsewhere, and which is
better depends on the problem, not on a setting one can pick beforehand (issue 10: on the
robustness suite the damped solver alone ended up to 70x above the paper's cost on 6 of 33
cases and 4-1000x below it on 12). A :class:`Portfolio` runs its members in rounds, one
:meth:`ILQR.iterate` each per round, and returns the member with the lowest final cost, with
the feedback policy of its trajectory. This is the default (``SolverOptions.strategy``, decided
in :mod:`hydroilqr.ilqr.strategy`).

With a pool of two or more workers the members of a round run *side by side*, each serially in
its own worker (a lone solve leaves a core idle in its backward pass and first line-search
trial), whatever the problem's size; with one process, or while the solver's own pool is
starting, they take turns. Either way the outcome is the same, bit for bit: a
member's trajectory does not depend on where its steps run, and the pruning below is decided
between rounds. When one member is left it continues on the whole pool.

Between rounds a :class:`~hydroilqr.ilqr.schedule.CancelRule` stops paying for losers: a
member that does not hold the lowest cost is cut once its gap to that cost exceeds a multiple
of what it can plausibly still gain (its recent pace, or its model's expected reduction: a
plateau with a large expected reduction is not a stall), and a leader that has stalled stops
polishing once another member has stopped on its own -- unless it is the *reference* member
(the paper's algorithm by default), which then runs to its own stop rule. A leader is never
cut, so the portfolio never ends above the paper's algorithm where that leads.
``SolveResult.members`` says which members were cut or stopped, and why.
"""
from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, replace
from typing import Literal, get_args

import numpy as np

from hydroilqr.core.errors import InputError, check_choice, positive_int
from hydroilqr.core.result import IterationRecord, SolveResult, SolveStatus
from hydroilqr.ilqr.options import problem_work
from hydroilqr.ilqr.schedule import CancelRule
from hydroilqr.ilqr.stop import callback_status
from hydroilqr.problem import Problem

#: The paper's algorithm as a member, exactly ``SolverOptions.vanilla()`` (autodiff, plain
#: backtracking, no regularization) except for the workers and the iteration cap, which is the
#: portfolio's (vanilla's 1000 is never reached on the robustness suite, 82 at most): on the
#: suite's undamped first steps it is the member that leaves the initial guess's basin.
PAPER_CHANGES: dict = {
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


MemberGuess = Literal["given", "zero", "gravity"]
MEMBER_GUESSES: tuple[str, ...] = get_args(MemberGuess)


@dataclass(frozen=True)
class Member:
    """One configuration of a portfolio.

    Attributes:
        name: Label (in ``SolveResult.members``).
        changes: ``SolverOptions`` fields that differ from the portfolio's own options.
        reference: Never stopped early while it holds the lowest cost: it runs to its own
            stop rule then, so the portfolio's cost is never above this member's alone unless
            it stalls above a finished member's cost (then it is cancelled).
        guess: Where it starts: ``given`` (the solve's initial guess), ``zero`` (no input) or
            ``gravity`` (the actuation that holds x0 against gravity, held), within the
            input bounds.
        max_work: Joins only problems smaller than this, in knots x partials N (ndx + nu)
            (None: every problem).
    """

    name: str
    changes: dict = field(default_factory=dict)
    reference: bool = False
    guess: MemberGuess = "given"
    max_work: int | None = None

    def __post_init__(self) -> None:
        check_choice("member guess", self.guess, MEMBER_GUESSES)
        if self.max_work is not None:
            object.__setattr__(self, "max_work", positive_int("max_work", self.max_work))

    def joins(self, problem: Problem) -> bool:
        """Whether this member runs on ``problem`` (see ``max_work``)."""
        return self.max_work is None or problem_work(problem) < self.max_work

    def initial_inputs(self, problem: Problem, us0) -> np.ndarray | None:
        """This member's initial guess (N, nu) for ``problem`` given the solve's ``us0``."""
        if self.guess == "given":
            return us0
        if self.guess == "zero":
            return np.zeros((problem.horizon, problem.nu))
        from hydroilqr.model.statics import gravity_compensation_input

        u = gravity_compensation_input(problem.dynamics.plant, problem.x0)
        return np.tile(np.clip(u, problem.u_lower, problem.u_upper), (problem.horizon, 1))


#: Problems smaller than this (knots x partials) also get the keypoint scouts: there they
#: moved the suite's median (4 cart-pole cases of 18 below 0.9 of the paper's cost that the two
#: others leave at 1.0) for little time; on larger systems they found nothing the others did
#: not and halved the others' share of the workers (``docs/robustness.md``).
SCOUT_MAX_WORK = 1000

#: The default members: the solver's own (damped) options; the paper's undamped algorithm, the
#: reference (the default is never worse than the paper's algorithm where that leads); and, on
#: small problems, each of the two with adaptive keypoint derivatives (cheap scouts whose
#: interpolated Jacobians lead elsewhere).
DEFAULT_MEMBERS: tuple[Member, ...] = (
    Member("damped"),
    Member("paper", PAPER_CHANGES, reference=True),
    Member("damped-kp", {"keypoints": "adaptive"}, max_work=SCOUT_MAX_WORK),
    Member("paper-kp", {**PAPER_CHANGES, "keypoints": "adaptive"}, max_work=SCOUT_MAX_WORK),
)


@dataclass
class _Running:
    member: Member
    solver: object  # ILQR
    state: object  # SolverState
    cancelled: bool = False
    stalled: bool = False  # stopped by the portfolio while best: see the module docstring
    reason: str = ""  # why the portfolio cut or stopped it
    _remote: tuple | None = None

    @property
    def running(self) -> bool:
        return self.state.status is None and not self.cancelled

    def remote(self) -> tuple:
        """(solver class, options, differentiator) for :func:`_iterate_remote`: the member's own
        chain made serial, with ``auto`` derivatives resolved here, once, on the current
        trajectory (as a local step would); the options no longer wrap it in keypoints, the
        chain does. Made once per solve: the choice of ``auto`` is fixed after its first call."""
        if self._remote is None:
            state = self.state
            chain = _serial(self.solver.differentiator, state.problem.dynamics, state.xs,
                            state.us)
            options = replace(self.solver.options, workers=1, strategy="single",
                              keypoints="off")
            self._remote = (type(self.solver), options, chain)
        return self._remote


_DERIVATIVE_FIELDS = ("derivative_method", "keypoints", "keypoint_interval", "keypoint_tolerance")


def _serial(differentiator, dynamics, xs, us):
    """``differentiator`` without its worker-pool layer (and ``auto`` decided): what a worker
    runs for a whole member step. The Jacobians are the same either way."""
    from hydroilqr.derivatives.keypoints import KeypointDifferentiator
    from hydroilqr.derivatives.methods import AutoSelect
    from hydroilqr.derivatives.parallel import ParallelDifferentiator

    if isinstance(differentiator, KeypointDifferentiator):
        return differentiator.with_inner(_serial(differentiator.inner, dynamics, xs, us))
    if isinstance(differentiator, ParallelDifferentiator):
        return _serial(differentiator.inner, dynamics, xs, us)
    if isinstance(differentiator, AutoSelect):
        return differentiator.choose(dynamics, xs, us)
    return differentiator


def _iterate_remote(solver_class, options, differentiator, state):
    """One member's :meth:`ILQR.iterate` in a worker process (serial there), by a
    ``solver_class`` made there (a class pickles by reference); returns the state without its
    problem, which the caller re-attaches."""
    solver_class(options, differentiator=differentiator).iterate(state, None)
    state.problem = None
    return state


#: The rule of the default portfolio (chosen on full runs: see :mod:`hydroilqr.ilqr.schedule`).
DEFAULT_RULE = CancelRule()


def _snapshot(state):
    """A copy of a solver state that a later step leaves as it is (steps replace its arrays
    and append to its lists)."""
    return replace(state, history=list(state.history), recent=list(state.recent))


def _tell(callback, run: _Running) -> SolveStatus | None:
    """Hands the run's latest record to ``callback`` (naming the member first if the callback
    has a ``member`` attribute, as :class:`~hydroilqr.viz.progress.IterationTable` does); the
    status its answer asks for (:func:`~hydroilqr.ilqr.stop.callback_status`), or None."""
    if callback is None:
        return None
    if hasattr(callback, "member"):
        callback.member = run.member.name
    return callback_status(callback(run.state.history[-1]))


def _member_solver(solver, member: Member):
    """The member's solver, of ``solver``'s class: the portfolio's differentiator unless the
    member changes the derivative settings (then its own, on the same pool) and the caller gave
    none."""
    options = replace(solver.options, strategy="single", **member.changes)
    if solver.custom_differentiator:  # the caller's Jacobians serve every member
        options = replace(options, **{f: getattr(solver.options, f) for f in _DERIVATIVE_FIELDS})
    if any(getattr(options, f) != getattr(solver.options, f) for f in _DERIVATIVE_FIELDS):
        own = type(solver)(options, pool=solver.pool)
        own._background_pool = solver._background_pool
        return own
    return solver.with_options(options)


class Portfolio:
    """Runs the members of a portfolio on one solver's pool and differentiator.

    Args:
        solver: The :class:`~hydroilqr.ilqr.solver.ILQR` whose options, pool and differentiator the
            members share (each member's options are the solver's with ``member.changes``).
        members: The configurations (default :data:`DEFAULT_MEMBERS`), at least one, with
            distinct names.
        rule: When a member is cut or a leader stops polishing (default :class:`CancelRule`;
            None: every member runs to its own end).
        side_by_side: Run a round's members in the pool's workers at once (default: with a
            pool of two or more); False: they take turns.
    """

    def __init__(self, solver, members: Sequence[Member] | None = None,
                 rule: CancelRule | None = DEFAULT_RULE,
                 side_by_side: bool | None = None) -> None:
        members = tuple(DEFAULT_MEMBERS if members is None else members)
        if not members:
            raise InputError("a portfolio needs at least one member")
        names = [m.name for m in members]
        if len(set(names)) != len(names):
            raise InputError(f"portfolio member names must be distinct, got {names}")
        if rule is not None and not isinstance(rule, CancelRule):
            raise InputError(f"rule must be a CancelRule or None, got {type(rule).__name__}")
        self.solver = solver
        self.members = members
        self.rule = rule
        pool = solver.pool
        self.side_by_side = (pool is not None and pool.size >= 2) if side_by_side is None else (
            bool(side_by_side) and pool is not None)
        self._solvers = [_member_solver(solver, m) for m in members]

    def solve(
        self,
        problem: Problem,
        us0=None,
        callback: Callable[[IterationRecord], object] | None = None,
        *,
        max_iterations: int | None = None,
        final_policy: bool | None = None,
        time_limit: float | None = None,
    ) -> SolveResult:
        """Solves ``problem`` with every member from ``us0``; returns the best member's result.

        ``callback`` sees every member's records as they complete (after each round, in member
        order, when side by side; a ``member`` attribute is set to the member's name first);
        returning ``True`` (or a :class:`SolveStatus`) stops all members (status
        ``stopped_by_callback``, or that one). ``max_iterations`` caps each member;
        ``time_limit`` (default ``options.time_limit``) is the whole portfolio's, checked
        after each round.
        ``SolveResult.members`` lists each member's outcome (its status, ``cancelled`` or
        ``stalled``); ``solve_time`` is the whole portfolio's.
        """
        started = time.perf_counter()
        limit = self.solver.options.time_limit if time_limit is None else time_limit
        runs = [
            _Running(m, s, s.start(problem, m.initial_inputs(problem, us0),
                                   max_iterations=max_iterations, time_limit=0.0))
            for m, s in zip(self.members, self._solvers, strict=True) if m.joins(problem)
        ]
        if not runs:
            raise InputError(f"no portfolio member joins a problem of size {problem_work(problem)}")
        stopped: SolveStatus | None = None
        while stopped is None and any(r.running for r in runs):
            stopped = self._round(problem, [r for r in runs if r.running], callback)
            self._prune(runs)
            if stopped is None and limit > 0.0 and time.perf_counter() - started >= limit:
                stopped = SolveStatus.TIME_LIMIT
        if stopped is not None:
            for run in runs:
                if run.running:
                    run.state.status = stopped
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
                **({"reason": r.reason} if r.reason else {}),
            }
            for r in runs
        )
        return replace(result, solve_time=time.perf_counter() - started, members=summary,
                       member=best.member.name)

    def _round(self, problem: Problem, running: list[_Running], callback):
        """One iteration of each running member (side by side or taking turns), each record
        handed to ``callback``; the status a callback's answer asks for, or None."""
        if (self.side_by_side and len(running) > 1
                and self.solver.pool_for(problem, whole_iterations=True)):
            before = self._round_side_by_side(problem, running)
            for i, run in enumerate(running):
                status = _tell(callback, run)
                if status is not None:
                    # Taking turns, the later members would not have run this round: their
                    # records never reach the callback, so their steps are undone.
                    for later, state in zip(running[i + 1 :], before[i + 1 :], strict=True):
                        later.state = state
                    return status
            return None
        for run in running:
            run.solver.iterate(run.state, None)
            status = _tell(callback, run)
            if status is not None:
                return status
        return None

    def _round_side_by_side(self, problem: Problem, running: list[_Running]) -> list:
        """One iteration of every running member at once, each serially in its own worker;
        returns the members' states from before the round (the workers stepped copies).

        Each member's trajectory does not depend on where its steps run (the parallel paths
        are bit-identical to the serial ones), so this gives the outcome of the round-robin
        while both cores work: alone, a solve leaves a core idle in its backward pass and in
        the first line-search trial.
        """
        executor = self.solver.pool.executor
        # Copies, in case the executor runs in this process and steps the states in place.
        before = [_snapshot(run.state) for run in running]
        futures = [executor.submit(_iterate_remote, *run.remote(), run.state) for run in running]
        for run, future in zip(running, futures, strict=True):
            state = future.result()
            state.problem = problem
            run.state = state
        return before

    def _prune(self, runs: list[_Running]) -> None:
        """The rule, between rounds: cut members that cannot plausibly catch the leader; once
        a member has stopped on its own, stop stalled leaders (not the reference)."""
        rule = self.rule
        if rule is None:
            return
        lead = min(r.state.cost for r in runs)
        stopped = any(r.state.status is not None and not (r.cancelled or r.stalled)
                      for r in runs)
        for run in runs:
            if not run.running:
                continue
            reason = rule.cut(run.state, lead, run.solver.options)
            if reason is not None:
                run.cancelled, run.reason = True, reason
            elif stopped and not run.member.reference and run.state.cost <= lead:
                reason = rule.stalled(run.state)
                if reason is not None:
                    run.state.status = SolveStatus.CONVERGED
                    run.stalled, run.reason = True, reason
