"""Receding-horizon optimization: solve a window, execute its first steps, shift, warm start.

For resolve r = 0..R-1 the window starts at knot k0 = r * shift from the state reached so far:

    1. problem = make_problem(k0, x_start)            (the target may move with k0)
    2. solve it from the warm start (the previous window's inputs shifted by ``shift``, the last
       input repeated), at most ``max_iterations`` iterations (and, with a ``resolve_budget``,
       while its seconds last)
    3. execute the first ``shift`` steps of the solution: they join the stitched trajectory and
       x_start becomes the state after them

Reuse: on the planning model, step 2's first rollout repeats the previous plan from its knot
``shift`` on bit for bit, so the first linearization of the window finds all but its last
``shift`` knots already linearized by the previous resolve's final policy pass; the driver
wraps the solver's differentiator in :class:`~hydroilqr.derivatives.reuse.ReuseJacobians`,
which passes those exact Jacobians on, and hands the rollout the previous plan's steps
(:class:`~hydroilqr.derivatives.reuse.KnownSteps`: it simulates only the last ``shift``);
results are identical with ``reuse=False``. Each
resolve's :class:`ResolveStats` counts its linearized and reused knots and its real-time factor
(solver seconds per second executed).

Every resolve starts its regularization at ``regularization`` (0 by default: a warm start is
close to optimal, so it takes undamped Newton steps as in the paper; the solver still raises mu
after a rejected step). ``None`` carries the previous resolve's final mu instead.

With the planning model as the executed model, step 3 is exactly the plan's first ``shift``
states. Given a separate ``plant`` (e.g. the same scene at 1 ms), step 3 instead runs the plan's
policy u = clip(u_bar_k - K_k diff(x(t), x_ref(t))) as a controller at the plant's rate (the
state read at every plant step between knots k and k + 1 and compared with the plan
interpolated on the state manifold between x_bar_k and x_bar_{k+1}; ``feedback="knot"`` reads
it at the knots only and holds u_k in between), and the next window starts from the state the
plant reached: model predictive control in the loop against a different simulator (its start
then differs from the plan's, so the first rollout meets no knot seen before).
With ``shrinking`` the windows share one final knot instead (resolve r plans the remaining
window - r * shift steps, warm-started from the rest of the previous plan): shrinking-horizon
MPC for a task with a fixed end time, such as replanning a Kinova plan while it is executed.
A :class:`Push` adds a velocity change to the executed state at one knot (a shove the planner
does not know about; the next window starts from its effect), on ``plant`` or, without one, on
the planning model running the plan's policy.

After every resolve the driver can write a checkpoint (:mod:`hydroilqr.control.checkpoint`); a
run resumed from it computes exactly the same trajectory as an uninterrupted one. The window
settings, the push and what a run returns are defined in :mod:`hydroilqr.control.windows` and
importable from here.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from hydroilqr.control.checkpoint import RunState, checkpoint_meta, resolves_done, run_record
from hydroilqr.control.windows import (
    FEEDBACK_RATES,
    Push,
    RecedingHorizonConfig,
    RecedingHorizonResult,
    ResolveStats,
)
from hydroilqr.core.errors import InputError, check_choice
from hydroilqr.core.result import IterationRecord, SolveResult
from hydroilqr.derivatives.methods import AutoSelect, innermost, make_differentiator, method_name
from hydroilqr.derivatives.reuse import KnownSteps, reuse_of, with_reuse
from hydroilqr.ilqr.solver import ILQR
from hydroilqr.model.dynamics import DrakeDynamics
from hydroilqr.problem import Problem

__all__ = [
    "FEEDBACK_RATES",
    "Push",
    "RecedingHorizon",
    "RecedingHorizonConfig",
    "RecedingHorizonResult",
    "ResolveStats",
    "execute",
]


class RecedingHorizon:
    """Drives :class:`~hydroilqr.ilqr.solver.ILQR` in receding horizon (see module docstring).

    Args:
        solver: The solver (its worker pool, if any, is reused by every resolve).
        make_problem: ``make_problem(k0, x_start)`` -> the window's :class:`Problem` with horizon
            ``config.horizon(r)`` starting at absolute knot ``k0`` from ``x_start``.
        config: Window settings.
        plant: The executed system, if not the planning model: same state layout, a time step
            that divides the planning step (see module docstring).
        push: A disturbance of the executed system, if any.
        feedback: How often the executed plant's controller reads its state: ``step`` (at
            every plant step, against the plan interpolated between its knots: a controller
            running at the plant's rate) or ``knot`` (at the planning
            knots, the command held over the plant steps in between; what runs before this
            option existed did).
        reuse: Pass each resolve's exact Jacobians and steps on to the next (see module
            docstring); results are identical either way.
    """

    def __init__(self, solver: ILQR, make_problem: Callable[[int, np.ndarray], Problem],
                 config: RecedingHorizonConfig, plant: DrakeDynamics | None = None,
                 push: Push | None = None, feedback: str = "step", reuse: bool = True) -> None:
        check_choice("feedback", feedback, FEEDBACK_RATES)
        # Each resolve is warm-started from the last: one solver, not a portfolio. A copy
        # sharing the caller's pool, so that the reuse wrapper stays this driver's.
        solver = solver.with_options(replace(solver.options, strategy="single"))
        if reuse:
            solver.differentiator = with_reuse(solver.differentiator)
        self.solver = solver
        self.make_problem = make_problem
        self.config = config
        self.plant = plant
        self.push = push
        self.feedback = feedback
        self.reuse = reuse_of(solver.differentiator)
        # Seconds of the longest iteration and linearization so far (for the budget).
        self._longest = (0.0, 0.0)
        self._known: KnownSteps | None = None  # the last plan's steps (with reuse)

    def run(
        self,
        x0: np.ndarray,
        us0: np.ndarray,
        checkpoint_dir: str | Path | None = None,
        resume: bool = False,
        on_resolve: Callable[[ResolveStats], None] | None = None,
        identity: dict | None = None,
        identity_defaults: dict | None = None,
        run_defaults: dict | None = None,
    ) -> RecedingHorizonResult:
        """Runs all resolves (or the remaining ones when resuming).

        Args:
            x0: (nx,) start state. us0: (window, nu) initial guess of the first window.
            checkpoint_dir: Where to write a checkpoint after every resolve (None: no
                checkpoints).
            resume: Continue from the checkpoint in ``checkpoint_dir``.
            on_resolve: Called after each resolve (e.g. to advance a progress bar).
            identity: JSON-able description of the run (problem parameters); a resume refuses
                a checkpoint written by a run with a different identity or config.
            identity_defaults: What each (nested) key of ``identity`` meant in runs whose
                checkpoints predate it; a resume fills a key the checkpoint lacks from here
                (warning once), and refuses the checkpoint if a lacking key has no entry.
            run_defaults: The same for the entries of :attr:`run_record` (a checkpoint written
                before they were recorded has none); a caller whose ``identity`` already pins
                them (the CLI's does) may pass :attr:`run_record` itself.

        A resume also refuses a checkpoint whose :attr:`run_record` differs from this driver's.
        """
        cfg = self.config
        meta = checkpoint_meta(cfg, identity, identity_defaults, self.push, self.run_record,
                               run_defaults)
        state = RunState.start(np.asarray(x0, dtype=float), np.asarray(us0, dtype=float))
        if resume:
            if checkpoint_dir is None:
                raise InputError("--resume needs the output directory of the interrupted run")
            state = RunState.load(Path(checkpoint_dir), meta)
            self._restore_method(state.method)
        for r in range(state.next_resolve, cfg.resolves):
            self._resolve(r, state)
            if checkpoint_dir is not None:
                state.save(Path(checkpoint_dir), meta)
            if on_resolve is not None:
                on_resolve(state.stats[-1])
        return state.result()

    def _resolve(self, r: int, state: RunState) -> None:
        """Solves window ``r`` from ``state`` and executes its first steps (steps 1-3)."""
        cfg = self.config
        k0 = r * cfg.shift
        problem = self.make_problem(k0, state.x)
        if problem.horizon != cfg.horizon(r):
            raise InputError(f"make_problem gave horizon {problem.horizon}, not {cfg.horizon(r)}")
        if self.plant is not None:
            _substeps(self.plant, problem.dynamics.time_step)  # fail before solving
        mu0 = state.mu if cfg.regularization is None else cfg.regularization
        budget = None if cfg.resolve_budget is None else IterationBudget(cfg.resolve_budget,
                                                                         *self._longest)
        before = (0, 0) if self.reuse is None else (self.reuse.computed, self.reuse.reused)
        deviation = state.stats[-1].deviation if state.stats else 0.0
        solver = self.solver
        # One configuration, warm-started (what solve() runs here), with the known steps.
        run = solver.start(problem, state.guess, mu0=mu0, known=self._known,
                           max_iterations=cfg.iterations(r, deviation))
        while solver.iterate(run, budget) is None:
            pass
        result = solver.finish(run)
        if self.reuse is not None:
            self._known = KnownSteps(problem.dynamics, result.xs, result.us)
        counts = (0, 0) if self.reuse is None else (self.reuse.computed - before[0],
                                                    self.reuse.reused - before[1])
        self._longest = longest_times(self._longest, result)
        steps = cfg.executed(r)
        kick = self._kick(k0, steps, result.time_step)
        plant = self.plant if self.plant is not None or kick is None else problem.dynamics
        executed = None if plant is None else execute(plant, result, steps, kick, self.feedback)
        _advance(state, r, result, cfg, self.solver.differentiator, executed, counts)

    @property
    def run_record(self) -> dict:
        """What this driver executes, as its checkpoints record it
        (:func:`~hydroilqr.control.checkpoint.run_record`)."""
        return run_record(self.solver.options, self.feedback, self.plant,
                          type(innermost(self.solver.differentiator)).__name__)

    def resolves_done(self, checkpoint_dir: str | Path, identity: dict | None = None,
                      identity_defaults: dict | None = None,
                      run_defaults: dict | None = None) -> int:
        """The resolves a resume from ``checkpoint_dir`` would skip, or the refusal it would
        raise (:class:`~hydroilqr.core.errors.InputError`), before any work; the arguments are
        those of :meth:`run`."""
        return resolves_done(checkpoint_dir, self.config, identity, identity_defaults,
                             self.push, self.run_record, run_defaults)

    def _kick(self, k0: int, steps: int, time_step: float) -> tuple[int, np.ndarray] | None:
        """(knot within this resolve's executed steps, delta_v) of the push, if it falls there."""
        if self.push is None:
            return None
        local = self.push.knot(time_step) - k0
        return (local, np.asarray(self.push.delta_v, float)) if 0 <= local < steps else None

    def _restore_method(self, method: str) -> None:
        """Makes an ``auto`` differentiator keep the method the interrupted run had chosen."""
        base = innermost(self.solver.differentiator)
        if isinstance(base, AutoSelect) and method:
            base.chosen = make_differentiator(method)


def _advance(state: RunState, r: int, result: SolveResult, cfg: RecedingHorizonConfig,
             differentiator, executed: tuple[np.ndarray, np.ndarray] | None = None,
             jacobians: tuple[int, int] = (0, 0)) -> None:
    """Adds resolve ``r``'s executed steps to ``state`` and shifts its warm start (step 3);
    ``jacobians``: (knots linearized, knots reused) by the resolve."""
    s = cfg.executed(r)
    xs, us = (result.xs[1 : s + 1], result.us[:s]) if executed is None else executed
    state.xs.extend(xs)
    state.us.extend(us)
    state.gains.extend(result.gains[:s])
    state.x = xs[-1].copy()
    # Exactly 0 when the planning model executed the plan: the next resolve starts on it.
    deviation = 0.0 if executed is None else float(np.linalg.norm(
        result.state_space.diff(state.x, result.xs[s])))
    state.guess = (result.us[s:] if cfg.shrinking else
                   np.concatenate([result.us[s:], np.repeat(result.us[-1:], s, axis=0)]))
    phases = result.phase_times()
    state.stats.append(ResolveStats(r, result.iterations, result.cost, result.initial_cost,
                                    result.status.value, result.solve_time,
                                    phases["derivatives"], phases["backward"],
                                    phases["forward"], result.policy_time,
                                    s * result.time_step, *jacobians, deviation))
    state.iteration_times.extend(result.iteration_times().tolist())
    state.method = _method_of(differentiator)
    state.time_step = result.time_step
    state.mu = result.final_regularization
    state.next_resolve = r + 1


def execute(plant: DrakeDynamics, plan: SolveResult, steps: int,
            kick: tuple[int, np.ndarray] | None = None,
            feedback: str = "step") -> tuple[np.ndarray, np.ndarray]:
    """Runs the first ``steps`` knots of ``plan``'s policy on ``plant`` from ``plan.xs[0]``.

    ``kick = (j, delta_v)`` adds delta_v to the plant's velocities at knot j, before the
    policy reads the state there. ``feedback``: ``step`` recomputes the command from the state
    at every plant step, u = u_bar_k - K_k diff(x(t), x_ref(t)), against the plan interpolated
    on the state manifold between its knots, x_ref(t) = x_bar_k (+) s diff(x_bar_{k+1},
    x_bar_k) at the fraction s of the interval (u_bar_k and K_k are held, as the plan held its
    input); ``knot`` holds each knot's command over the plant steps to the next knot. Returns
    the plant's states at the knot times (steps, nx) and the commands at the knots (steps, nu).
    """
    check_choice("feedback", feedback, FEEDBACK_RATES)
    if plant.nx != plan.xs.shape[1] or plant.nu != plan.us.shape[1]:
        raise InputError("the executed plant's state/input sizes differ from the plan's")
    space = plant.state_space
    nq = space.nq
    if kick is not None and len(kick[1]) != plant.nx - nq:
        raise InputError(f"the push has {len(kick[1])} velocities, the plant {plant.nx - nq}")
    sub = _substeps(plant, plan.time_step)
    # The plant's actuators saturate, whatever bounds the plan was solved with.
    lower, upper = plant.u_lower, plant.u_upper
    policy = replace(plan.policy(), u_lower=lower, u_upper=upper)
    x = plan.xs[0]
    xs, us = np.empty((steps, plant.nx)), np.empty((steps, plant.nu))
    for k in range(steps):
        if kick is not None and k == kick[0]:
            x = x.copy()
            x[nq:] += kick[1]
        us[k] = u = policy(k, x)
        # Holding x_bar_k over the interval would read the plan's own motion as an error.
        along = space.diff(plan.xs[k + 1], plan.xs[k]) if feedback == "step" else None
        for i in range(sub):
            if i and along is not None:
                reference = space.integrate(plan.xs[k], (i / sub) * along)
                u = np.clip(plan.us[k] - plan.gains[k] @ space.diff(x, reference), lower, upper)
            x = plant.step(x, u)
        xs[k] = x
    return xs, us


@dataclass
class IterationBudget:
    """The solver callback of :attr:`RecedingHorizonConfig.resolve_budget` (and of the
    playback's replan budget): stop once another iteration and the final policy pass would not
    fit in the seconds left.

    Attributes:
        seconds: The budget. longest_iteration, longest_linearization: Seconds of the longest
            iteration and Jacobian phase seen so far (this resolve's and earlier ones').
        started: ``time.perf_counter()`` when the resolve started.
    """

    seconds: float
    longest_iteration: float = 0.0
    longest_linearization: float = 0.0
    started: float = 0.0

    def __post_init__(self) -> None:
        self.started = time.perf_counter()

    def __call__(self, record: IterationRecord) -> bool:
        self.longest_iteration = max(self.longest_iteration, record.time_total)
        self.longest_linearization = max(self.longest_linearization, record.time_derivatives)
        spent = time.perf_counter() - self.started
        # A plain bool: the solver stops on ``True`` itself, not on a numpy True.
        return bool(spent + self.longest_iteration + self.longest_linearization > self.seconds)


def longest_times(longest: tuple[float, float], result) -> tuple[float, float]:
    """(longest iteration, longest Jacobian phase) in seconds over ``longest`` and the
    iterations of ``result``: what the next :class:`IterationBudget` starts from."""
    return (max([longest[0], *result.iteration_times().tolist()]),
            max([longest[1], *(h.time_derivatives for h in result.history)]))


def _substeps(plant: DrakeDynamics, time_step: float) -> int:
    """Plant steps per planning step; an error unless the plant's step divides ``time_step``."""
    sub = round(time_step / plant.time_step)
    if sub < 1 or abs(sub * plant.time_step - time_step) > 1e-9 * time_step:
        raise InputError(f"the plant's step {plant.time_step} s must divide the planning step "
                         f"{time_step} s")
    return sub


def _method_of(differentiator) -> str:
    return method_name(differentiator).removesuffix(" (auto)")
