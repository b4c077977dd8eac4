"""Open-loop playback of a plan in a separate, finer simulation (the paper's hardware stand-in).

The plan (x_bar, u_bar, K at the planning step dt) is executed on a system stepped at a finer
``time_step`` (1 ms), possibly with a mismatched model, by one of three controllers:

    pd:    u = u_bar - Kp (q_J - q_bar_J) - Kd (v_J - s v_bar_J)     (PD+, joints only)
    ilqr:  u = u_bar - K diff(x, x_ref),  x_ref = [q_bar; s v_bar]   (the plan's local policy)
    mpc:   the ilqr law, replanned every ``replan_every`` knots from the state reached
           (shrinking-horizon MPC towards the plan's final time), read at every finer step
           against the plan interpolated between its knots (``mpc_feedback="step"``) or each
           knot's command held over its finer steps (``"knot"``)

The replans of ``mpc`` (knots k0 = 0, r, 2r, ... for r = ``replan_every``): replan k0 solves the
plan's problem over knots k0..N from the state x the finer simulation reached there, at most
``max_iterations`` iterations (``early_iterations`` while k0 < N / 2), starting at
regularization ``replan_regularization``, warm-started from the previous replan's solution
shifted to k0. ``warm_start="policy"`` rolls that solution's own feedback law
u_t = u_bar_t - K_t diff(x_t, x_bar_t) out from x on the planning model (the trajectory the
executed policy would follow), ``"inputs"`` replays its inputs open loop (a contact task's
open-loop rollout from a slightly different start can end far from the plan: a Kinova lift
replan's started at 21x the plan's cost). The plan itself is the solution of the replan at
k0 = 0 when the run starts at its x_0, so that replan is skipped unless ``replan_at_start``.
Then the first ``replan_every`` knots of the newest solution's policy are executed
(:func:`~hydroilqr.control.receding.execute`). ``solver_seconds`` counts the solves and the
policy warm starts' rollouts; a pool's workers build the system before the motion starts
(``setup_seconds``).

References (u_bar, x_bar, K) are read from the plan at plan time s * t for execution time t and
speed s, and updated every ``reference_period`` seconds of execution time (by default once per
plan knot: 20 ms at the paper's half speed). At speed s the plan is stretched in time, so the
state it asks for at execution time t is x_ref(t) = [q_bar(s t); s v_bar(s t)]: positions follow
the stretched time and velocities are scaled by s, for both controllers. Torques are clipped to
the actuators' effort limits, as a real arm's drives would saturate.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, replace
from typing import TYPE_CHECKING, Literal, get_args

import numpy as np

from hydroilqr.control.receding import IterationBudget, execute, longest_times
from hydroilqr.control.windows import FEEDBACK_RATES
from hydroilqr.core.errors import (
    DynamicsError,
    InputError,
    check_choice,
    positive_int,
    real_number,
)
from hydroilqr.core.result import SolveResult
from hydroilqr.derivatives.methods import Differentiator
from hydroilqr.ilqr.options import problem_work
from hydroilqr.model.dynamics import DrakeDynamics

if TYPE_CHECKING:
    from hydroilqr.ilqr.solver import ILQR
    from hydroilqr.problem import Problem

Controller = Literal["pd", "ilqr", "mpc"]
CONTROLLERS = ("pd", "ilqr", "mpc")
WarmStart = Literal["policy", "inputs"]
WARM_STARTS: tuple[str, ...] = get_args(WarmStart)
#: Plan knots between replans of ``mpc`` playback (10 replanned less often and missed the Kinova
#: lift target by more: docs/gait_study.md).
REPLAN_EVERY = 5
#: ``mpc``'s replans by default (measured on the three Kinova targets: docs/gait_study.md): 3
#: iterations (2 in the first half of the plan) from mu = 1 with the policy warm start (before:
#: 5 from mu = 0, inputs).
REPLAN_ITERATIONS, EARLY_ITERATIONS, REPLAN_REGULARIZATION = 3, 2, 1.0


@dataclass(frozen=True)
class PlaybackConfig:
    """How a plan is executed.

    Attributes:
        controller: ``pd`` (PD+ on the actuated joints), ``ilqr`` (the plan's feedback policy)
            or ``mpc`` (that policy, replanned in the loop; speed 1 only).
        speed: Execution speed relative to the plan, in (0, 1] (0.5 = half speed).
        reference_period: Seconds of execution time between reference updates (> 0); None
            updates once per plan knot, i.e. every dt / speed (20 ms at half speed, as in the
            paper).
        kp, kd: PD+ gains (N m/rad, N m s/rad).
        clip_to_effort_limits: Saturate commands at the actuators' effort limits (``mpc``
            always does).
        replan_every: ``mpc``: plan knots executed between replans (>= 1).
        max_iterations: ``mpc``: iteration cap of each replan (>= 1).
        early_iterations: ``mpc``: iteration cap of the replans in the first half of the plan
            (k0 < N / 2; >= 1), whose windows are the longest and whose errors the later
            replans still correct (None: ``max_iterations``).
        mpc_feedback: ``mpc``: ``step`` or ``knot`` (see the module docstring).
        replan_budget: ``mpc``: solver seconds per replan (None: no budget; see
            :attr:`~hydroilqr.control.windows.RecedingHorizonConfig.resolve_budget`).
        warm_start: ``mpc``: ``policy`` or ``inputs`` (see the module docstring).
        replan_regularization: ``mpc``: mu at the start of each replan (>= 0; relative to
            diag(Q_uu) under the solver's ``control`` regularization). 0 takes undamped Newton
            steps, which on the Kinova replans were cut back to 1/16-1/4 by the line search.
        replan_at_start: ``mpc``: replan at knot 0 too, although the plan already solves that
            replan's problem (runs before this option existed did).
        carry_jacobians: ``mpc``: a replan's first linearization is the previous replan's
            last (at its final trajectory) shifted to the window instead of one at the warm
            start: first-order accurate as far as the warm start stays near that trajectory;
            the line search still judges every step on the true dynamics and the executed
            gains come from the final policy pass, at the replan's own trajectory.
        stop_on_rejection: ``mpc``: a replan ends at the first step its line search rejects
            and keeps its trajectory (the warm start, or its last accepted step): near the
            optimum a replan's model predicts almost nothing (relative reductions of 1e-5 on
            the Kinova) and further tries at higher regularization rarely find it. False
            iterates on with more regularization up to the cap (runs before this option).
    """

    controller: Controller = "pd"
    speed: float = 1.0
    reference_period: float | None = None
    kp: float = 500.0
    kd: float = 5.0
    clip_to_effort_limits: bool = True
    replan_every: int = REPLAN_EVERY
    max_iterations: int = REPLAN_ITERATIONS
    early_iterations: int | None = EARLY_ITERATIONS
    mpc_feedback: str = "step"
    replan_budget: float | None = None
    warm_start: WarmStart = "policy"
    replan_regularization: float = REPLAN_REGULARIZATION
    replan_at_start: bool = False
    carry_jacobians: bool = False
    stop_on_rejection: bool = True

    def __post_init__(self) -> None:
        check_choice("controller", self.controller, CONTROLLERS)
        check_choice("mpc feedback", self.mpc_feedback, FEEDBACK_RATES)
        check_choice("warm start", self.warm_start, WARM_STARTS)
        _check_number("replan_regularization", self.replan_regularization,
                      lambda mu: mu >= 0.0, "a number >= 0")
        if self.replan_budget is not None:
            _check_number("replan_budget", self.replan_budget, lambda s: s > 0.0,
                          "a positive number of seconds")
        for name in ("replan_every", "max_iterations", "early_iterations"):
            if getattr(self, name) is not None:
                object.__setattr__(self, name, positive_int(name, getattr(self, name)))
        if self.controller == "mpc" and self.speed != 1.0:
            raise InputError("mpc playback runs at speed 1 only")
        if not (np.isfinite(self.speed) and 0.0 < self.speed <= 1.0):
            raise InputError(f"speed must be in (0, 1], got {self.speed!r}")
        if self.reference_period is not None and not (
            np.isfinite(self.reference_period) and self.reference_period > 0.0
        ):
            raise InputError(f"reference_period must be > 0 s, got {self.reference_period!r}")
        for name in ("kp", "kd"):
            if not (np.isfinite(getattr(self, name)) and getattr(self, name) >= 0.0):
                raise InputError(f"{name} must be >= 0, got {getattr(self, name)!r}")


def _check_number(name: str, value, valid, what: str) -> None:
    """InputError unless ``value`` is a finite real number that ``valid`` accepts."""
    if not (np.isfinite(real_number(name, value)) and valid(value)):
        raise InputError(f"{name} must be {what}, got {value!r}")


@dataclass(frozen=True)
class PlaybackResult:
    """An executed trajectory.

    Attributes:
        times: (M+1,) execution times in s. xs: (M+1, nx) executed states. us: (M, nu) commands.
        plan_times: (N+1,) plan knot times mapped to execution time (t_k / speed).
        saturated_fraction: Fraction of commands clipped at an effort limit.
        config: The playback settings.
        solver_seconds: ``mpc``: time spent replanning, warm starts included
            (:attr:`real_time_factor`: per second of motion).
        reference: (N+1, nx) the plan's states as this execution should follow them (velocities
            scaled by the speed); compare ``xs[-1]`` with ``reference[-1]``.
        carried_knots: ``mpc``: knots whose Jacobians were carried from the previous replan
            (:attr:`PlaybackConfig.carry_jacobians`).
        replans: ``mpc``: (k0, iterations) of each replan.
        setup_seconds: ``mpc``: time the solver's workers took to build the system before
            the motion started (not in ``solver_seconds``).

    ``mpc`` records the states at the plan's knots only (its controller runs at that rate).
    """

    times: np.ndarray
    xs: np.ndarray
    us: np.ndarray
    plan_times: np.ndarray
    saturated_fraction: float
    config: PlaybackConfig
    solver_seconds: float = 0.0
    reference: np.ndarray | None = None
    carried_knots: int = 0
    replans: tuple[tuple[int, int], ...] = ()
    setup_seconds: float = 0.0

    @property
    def real_time_factor(self) -> float:
        """Solver seconds per second of executed motion (``mpc``; 0 for the others)."""
        return self.solver_seconds / float(self.times[-1] - self.times[0])


def actuated_indices(dynamics: DrakeDynamics) -> tuple[np.ndarray, np.ndarray]:
    """Indices in q and in v of the actuated joints, in actuator order."""
    plant = dynamics.plant
    q_idx, v_idx = [], []
    for index in plant.GetJointActuatorIndices():
        joint = plant.get_joint_actuator(index).joint()
        if joint.num_velocities() != 1:
            raise InputError(f"PD playback needs 1-dof actuated joints; {joint.name()} is not")
        q_idx.append(joint.position_start())
        v_idx.append(joint.velocity_start())
    return np.array(q_idx), np.array(v_idx)


def reference_states(plan: SolveResult, nq: int, speed: float) -> np.ndarray:
    """(N+1, nx) the plan's states executed at ``speed``: the same positions, velocities * speed."""
    reference = np.array(plan.xs, dtype=float)
    reference[:, nq:] *= speed
    return reference


def play(plan: SolveResult, system: DrakeDynamics, config: PlaybackConfig,
         x0: np.ndarray | None = None, *, problem: Problem | None = None,
         solver: ILQR | None = None) -> PlaybackResult:
    """Executes ``plan`` on ``system`` (a finer-step copy of the planning system).

    Args:
        plan: The optimized trajectory and policy.
        system: The execution system; its state layout must match the plan's.
        config: Controller and timing.
        x0: Start state (default the plan's x_0).
        problem, solver: ``mpc`` only: the plan's problem (with a knot-independent cost) and
            the solver that replans it.

    Raises:
        InputError: Mismatched systems or settings. DynamicsError: the simulation failed.
    """
    if system.nx != plan.xs.shape[1] or system.nu != plan.us.shape[1]:
        raise InputError("the playback system's state/input sizes differ from the plan's")
    dt_plan, dt = plan.time_step, system.time_step
    if dt > dt_plan + 1e-12:
        raise InputError(f"playback step {dt} s must not be coarser than the plan's {dt_plan} s")
    if config.controller == "mpc":
        if problem is None or solver is None:
            raise InputError("mpc playback needs the plan's problem and a solver")
        return _play_mpc(plan, system, config, problem, solver, x0)
    n_plan = plan.us.shape[0]
    duration = n_plan * dt_plan / config.speed
    steps = round(duration / dt)
    q_idx, v_idx = actuated_indices(system)
    nq = system.state_space.nq
    reference = reference_states(plan, nq, config.speed)
    policy = replace(plan.policy(), xs=reference)  # u_bar - K diff(x, x_ref)
    lower, upper = (system.u_lower, system.u_upper) if config.clip_to_effort_limits else (
        np.full(system.nu, -np.inf), np.full(system.nu, np.inf))
    xs = np.empty((steps + 1, system.nx))
    us = np.empty((steps, system.nu))
    xs[0] = plan.xs[0] if x0 is None else x0
    period = config.reference_period or dt_plan / config.speed
    next_update, k = 0.0, 0
    saturated = 0
    for i in range(steps):
        t = i * dt
        if t + 1e-12 >= next_update:
            k = min(int(np.floor(config.speed * t / dt_plan + 1e-9)), n_plan - 1)
            next_update += period
        x = xs[i]
        if config.controller == "ilqr":
            u = policy.command(k, x)
        else:
            q_err = x[q_idx] - reference[k, q_idx]
            v_err = x[nq + v_idx] - reference[k, nq + v_idx]
            u = plan.us[k] - config.kp * q_err - config.kd * v_err
        clipped = np.clip(u, lower, upper)
        saturated += int(np.any(clipped != u))
        us[i] = clipped
        xs[i + 1] = system.step(x, clipped)
    return PlaybackResult(
        times=np.arange(steps + 1) * dt,
        xs=xs,
        us=us,
        plan_times=np.arange(n_plan + 1) * dt_plan / config.speed,
        saturated_fraction=saturated / max(steps, 1),
        config=config,
        reference=reference,
    )


def _play_mpc(plan: SolveResult, system: DrakeDynamics, config: PlaybackConfig,
              problem: Problem, solver: ILQR, x0: np.ndarray | None) -> PlaybackResult:
    """Shrinking-horizon MPC in the loop (see the module docstring)."""
    n = plan.us.shape[0]
    if problem.horizon != n or problem.running_cost.horizon is not None:
        raise InputError("mpc playback needs the plan's problem with a knot-independent cost")
    # Each replan is warm-started from the last: one solver, not a portfolio (sharing the pool).
    options = replace(solver.options, strategy="single")
    setup = 0.0
    if solver.pool is not None and problem_work(problem) >= options.pool_min_work:
        # A controller's workers are up before the motion starts (setup_seconds, not solver
        # time); the shorter windows near the end then keep them, since starting them is paid.
        started = time.perf_counter()
        solver.pool.warm_up(problem.dynamics)
        setup = time.perf_counter() - started
        options = replace(options, pool_min_work=0)
    solver = solver.with_options(options)
    carried = None
    if config.carry_jacobians:
        solver.differentiator = carried = CarriedJacobians(solver.differentiator)
    start = plan.xs[0] if x0 is None else np.asarray(x0, dtype=float)
    current, seconds, longest = plan, 0.0, (0.0, 0.0)
    xs, us, replans = [start], [], []
    for k0 in range(0, n, config.replan_every):
        if k0 > 0 or config.replan_at_start or not np.array_equal(start, plan.xs[0]):
            started = time.perf_counter()
            window = replace(problem, x0=xs[-1], horizon=n - k0)
            shift = current.us.shape[0] - window.horizon
            guess = warm_start(current, shift, window, config.warm_start)
            if carried is not None:
                carried.carry(shift)
            budget = (None if config.replan_budget is None
                      else IterationBudget(config.replan_budget, *longest))
            early = config.early_iterations is not None and 2 * k0 < n
            current = solver.solve(window, guess, _replan_callback(budget, config),
                                   mu0=config.replan_regularization,
                                   max_iterations=config.early_iterations if early
                                   else config.max_iterations)
            seconds += time.perf_counter() - started
            replans.append((k0, current.iterations))
            longest = longest_times(longest, current)
        # From current.xs[0]: the state reached (or the plan's start, which the run's is).
        executed_xs, executed_us = execute(system, current, min(config.replan_every, n - k0),
                                           feedback=config.mpc_feedback)
        xs.extend(executed_xs)
        us.extend(executed_us)
    xs, us = np.array(xs), np.array(us)
    saturated = np.any((us >= system.u_upper) | (us <= system.u_lower), axis=1)
    return PlaybackResult(
        times=np.arange(n + 1) * plan.time_step,
        xs=xs,
        us=us,
        plan_times=np.arange(n + 1) * plan.time_step,
        saturated_fraction=float(np.mean(saturated)),
        config=config,
        solver_seconds=seconds,
        reference=plan.xs,
        carried_knots=0 if carried is None else carried.carried,
        replans=tuple(replans),
        setup_seconds=setup,
    )


def _replan_callback(budget: IterationBudget | None, config: PlaybackConfig):
    """A replan's solver callback: its budget, and (``stop_on_rejection``) a stop at the
    first step the line search rejects."""
    if not config.stop_on_rejection:
        return budget

    def callback(record) -> bool:
        stop = budget(record) if budget is not None else False
        return bool(stop or not record.accepted)

    return callback


def warm_start(previous: SolveResult, shift: int, window: Problem,
               mode: WarmStart = "policy") -> np.ndarray:
    """The initial inputs of a replan: ``previous`` from its knot ``shift`` on.

    Args:
        previous: The last solution (x_bar (M+1, nx), u_bar (M, nu), gains K (M, nu, ndx)).
        shift: Knots of ``previous`` already executed; ``window.horizon`` must be M - shift.
        window: The replan's problem (its x0 is the state reached).
        mode: ``inputs``: u_bar[shift:] as they are; ``policy``: the inputs of previous's
            feedback law rolled out from window.x0 on window's model, u_t = clip(u_bar_t -
            K_t diff(x_t, x_bar_t)) for t >= shift (equal to ``inputs`` when x0 is on x_bar).
            A Drake failure in that rollout falls back to ``inputs``.

    Returns:
        (M - shift, nu) inputs.
    """
    check_choice("warm start", mode, WARM_STARTS)
    us_bar = previous.us[shift:]
    if us_bar.shape[0] != window.horizon:
        raise InputError(f"a warm start of {us_bar.shape[0]} knots for a window of "
                         f"{window.horizon}")
    if mode == "inputs":
        return us_bar.copy()
    policy = replace(previous.policy(), u_lower=window.u_lower, u_upper=window.u_upper)
    us = np.empty_like(us_bar)
    x = window.x0
    try:
        for t in range(us.shape[0]):
            us[t] = policy(shift + t, x)
            x = window.dynamics.step(x, us[t])
    except DynamicsError:
        return us_bar.copy()
    return us


class CarriedJacobians(Differentiator):
    """The solver's Jacobians, except that a replan's first linearization may be the previous
    replan's last one, shifted (an approximation: see :attr:`PlaybackConfig.carry_jacobians`).

    Args:
        inner: The solver's differentiator.

    Attributes:
        last: (A (M, ndx, ndx), B (M, ndx, nu)) of the latest call on a whole trajectory.
        pending: What the next whole-trajectory call returns instead of computing (used once).
        carried: Knots served from ``pending`` so far.
    """

    def __init__(self, inner: Differentiator) -> None:
        self.inner = inner
        self.name = inner.name
        self.last: tuple[np.ndarray, np.ndarray] | None = None
        self.pending: tuple[np.ndarray, np.ndarray] | None = None
        self.carried = 0

    def knot(self, dynamics, x, u, x_next):
        return self.inner.knot(dynamics, x, u, x_next)

    def carry(self, shift: int) -> None:
        """Makes the next linearization the latest one from knot ``shift`` on."""
        self.pending = None if self.last is None else (self.last[0][shift:],
                                                       self.last[1][shift:])

    def jacobians(self, dynamics, xs, us, knots=None):
        if knots is not None:
            return self.inner.jacobians(dynamics, xs, us, knots)
        pending, self.pending = self.pending, None
        if pending is not None and pending[0].shape[0] == us.shape[0]:
            self.carried += us.shape[0]
            self.last = pending
            return pending[0].copy(), pending[1].copy()
        self.last = self.inner.jacobians(dynamics, xs, us)
        return self.last[0].copy(), self.last[1].copy()
