"""Open-loop playback of a plan in a separate, finer simulation (the paper's hardware stand-in).

The plan (x_bar, u_bar, K at the planning step dt) is executed on a system stepped at a finer
``time_step`` (1 ms), possibly with a mismatched model, by one of two controllers:

    pd:    u = u_bar - Kp (q_J - q_bar_J) - Kd (v_J - s v_bar_J)     (PD+, joints only)
    ilqr:  u = u_bar - K diff(x, x_ref),  x_ref = [q_bar; s v_bar]   (the plan's local policy)
    mpc:   the ilqr law, replanned every ``replan_every`` knots from the state reached
           (shrinking-horizon MPC towards the plan's final time, warm-started from the plan),
           read at every finer step against the plan interpolated between its knots
           (``mpc_feedback="step"``) or each knot's command held over its finer steps
           (``"knot"``)

References (u_bar, x_bar, K) are read from the plan at plan time s * t for execution time t and
speed s, and updated every ``reference_period`` seconds of execution time (by default once per
plan knot: 20 ms at the paper's half speed). At speed s the plan is stretched in time, so the
state it asks for at execution time t is x_ref(t) = [q_bar(s t); s v_bar(s t)]: positions follow
the stretched time and velocities are scaled by s, for both controllers. Torques are clipped to
the actuators' effort limits, as a real arm's drives would saturate.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import TYPE_CHECKING, Literal

import numpy as np

from hydroilqr.control.receding import RecedingHorizon
from hydroilqr.control.windows import FEEDBACK_RATES, RecedingHorizonConfig
from hydroilqr.core.errors import InputError, check_choice, positive_int
from hydroilqr.core.result import SolveResult
from hydroilqr.model.dynamics import DrakeDynamics

if TYPE_CHECKING:
    from hydroilqr.ilqr.solver import ILQR
    from hydroilqr.problem import Problem

Controller = Literal["pd", "ilqr", "mpc"]
CONTROLLERS = ("pd", "ilqr", "mpc")
#: Plan knots between replans of ``mpc`` playback (10 replanned less often and missed the Kinova
#: lift target by more: docs/gait_study.md).
REPLAN_EVERY = 5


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
        mpc_feedback: ``mpc``: ``step`` or ``knot`` (see the module docstring).
        replan_budget: ``mpc``: solver seconds per replan (None: no budget; see
            :attr:`~hydroilqr.control.windows.RecedingHorizonConfig.resolve_budget`).
    """

    controller: Controller = "pd"
    speed: float = 1.0
    reference_period: float | None = None
    kp: float = 500.0
    kd: float = 5.0
    clip_to_effort_limits: bool = True
    replan_every: int = REPLAN_EVERY
    max_iterations: int = 5
    mpc_feedback: str = "step"
    replan_budget: float | None = None

    def __post_init__(self) -> None:
        check_choice("controller", self.controller, CONTROLLERS)
        check_choice("mpc feedback", self.mpc_feedback, FEEDBACK_RATES)
        for name in ("replan_every", "max_iterations"):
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


@dataclass(frozen=True)
class PlaybackResult:
    """An executed trajectory.

    Attributes:
        times: (M+1,) execution times in s. xs: (M+1, nx) executed states. us: (M, nu) commands.
        plan_times: (N+1,) plan knot times mapped to execution time (t_k / speed).
        saturated_fraction: Fraction of commands clipped at an effort limit.
        config: The playback settings.
        solver_seconds: ``mpc``: time spent replanning (:attr:`real_time_factor`: per second
            of motion).
        reference: (N+1, nx) the plan's states as this execution should follow them (velocities
            scaled by the speed); compare ``xs[-1]`` with ``reference[-1]``.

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
    mpc_config = RecedingHorizonConfig(window=n, shift=min(config.replan_every, n),
                                       resolves=math.ceil(n / config.replan_every),
                                       max_iterations=config.max_iterations, shrinking=True,
                                       resolve_budget=config.replan_budget)

    def window_problem(k0: int, x_start: np.ndarray) -> Problem:
        return replace(problem, x0=x_start, horizon=n - k0)

    start = plan.xs[0] if x0 is None else x0
    result = RecedingHorizon(solver, window_problem, mpc_config, system,
                             feedback=config.mpc_feedback).run(start, plan.us)
    saturated = np.any((result.us >= system.u_upper) | (result.us <= system.u_lower), axis=1)
    return PlaybackResult(
        times=np.arange(n + 1) * plan.time_step,
        xs=result.xs,
        us=result.us,
        plan_times=np.arange(n + 1) * plan.time_step,
        saturated_fraction=float(np.mean(saturated)),
        config=config,
        solver_seconds=result.wall_time,
        reference=plan.xs,
    )
