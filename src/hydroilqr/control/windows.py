"""What a receding-horizon run is given and gives back: the window settings, a push, each
resolve's stats and the stitched trajectory (the driver is :mod:`hydroilqr.control.receding`)."""

from __future__ import annotations

from dataclasses import dataclass, fields

import numpy as np

from hydroilqr.core.errors import InputError, positive_int

#: How often an executed plant's controller reads its state (see
#: :class:`~hydroilqr.control.receding.RecedingHorizon`).
FEEDBACK_RATES = ("knot", "step")


@dataclass(frozen=True)
class RecedingHorizonConfig:
    """Window settings.

    Attributes:
        window: Steps N per window (>= 1).
        shift: Steps executed per resolve, 1 <= shift <= window.
        resolves: Number of windows solved (>= 1).
        max_iterations: Iteration cap of each resolve (>= 1). The paper's runs took 5-6; more
            iterations per window measured a *higher* cost of the executed trajectory
            (0.33 with 8 vs 0.17 with 5 over ten Mini Cheetah windows).
        regularization: mu at the start of every resolve (>= 0), or None to carry the previous
            resolve's final mu.
        shrinking: Every window ends at knot ``window`` (see
            :mod:`~hydroilqr.control.receding`); needs ``(resolves - 1) * shift < window``.
        first_max_iterations: Iteration cap of resolve 0, which starts from the initial guess
            rather than a warm start (None: ``max_iterations``).
        resolve_budget: Seconds of solver time per resolve (> 0), or None for no budget. A
            resolve starts another iteration only while the seconds spent plus those of its
            longest iteration so far and of the final policy pass (estimated from the run's
            longest linearization) stay within it, and then executes its best iterate (iLQR
            accepts only decreases, so the latest). At least one iteration always runs, and
            ``max_iterations`` still caps them. Results then depend on the machine's speed.
        recovery_iterations: Iteration cap of a resolve that starts off its plan: when the
            previous resolve's executed steps ended further than ``recovery_threshold`` from
            the state it planned there (a push, a slip, a plant unlike the model), the warm
            start is far from the new optimum and one or two iterations do not reach it.
            None: ``max_iterations`` always. A run on its planning model without a push never
            starts off its plan, so this changes nothing there.
        recovery_threshold: That distance (> 0): the norm of the tangent-space difference of
            the two states (:meth:`~hydroilqr.core.state.StateSpace.diff`, velocities and
            angles alike).
    """

    window: int = 40
    shift: int = 4
    resolves: int = 100
    max_iterations: int = 5
    regularization: float | None = 0.0
    shrinking: bool = False
    first_max_iterations: int | None = None
    resolve_budget: float | None = None
    recovery_iterations: int | None = None
    recovery_threshold: float = 0.5

    def __post_init__(self) -> None:
        for name in ("window", "shift", "resolves", "max_iterations", "first_max_iterations",
                     "recovery_iterations"):
            value = getattr(self, name)
            if name in ("first_max_iterations", "recovery_iterations") and value is None:
                continue
            object.__setattr__(self, name, positive_int(name, value))
        if self.regularization is not None and not (
            np.isfinite(self.regularization) and self.regularization >= 0
        ):
            raise InputError(f"regularization must be >= 0, got {self.regularization!r}")
        budget = self.resolve_budget
        if budget is not None and (isinstance(budget, bool) or not isinstance(
                budget, int | float | np.integer | np.floating) or not (
                np.isfinite(budget) and budget > 0)):
            raise InputError(f"resolve_budget must be a positive number of seconds, got "
                             f"{budget!r}")
        threshold = self.recovery_threshold
        if isinstance(threshold, bool) or not isinstance(
                threshold, int | float | np.integer | np.floating) or not (
                np.isfinite(threshold) and threshold > 0):
            raise InputError(f"recovery_threshold must be a positive number, got {threshold!r}")
        if self.shift > self.window:
            raise InputError(f"shift ({self.shift}) must not exceed the window ({self.window})")
        if self.shrinking and (self.resolves - 1) * self.shift >= self.window:
            raise InputError(f"{self.resolves} shrinking windows shifted by {self.shift} do not "
                             f"fit in {self.window} steps")

    def iterations(self, resolve: int, deviation: float = 0.0) -> int:
        """Iteration cap of ``resolve``, whose start is ``deviation`` off the previous plan."""
        if resolve == 0 and self.first_max_iterations is not None:
            return self.first_max_iterations
        if self.recovery_iterations is not None and deviation > self.recovery_threshold:
            return self.recovery_iterations
        return self.max_iterations

    def horizon(self, resolve: int) -> int:
        """Steps planned by ``resolve``."""
        return self.window - resolve * self.shift if self.shrinking else self.window

    def executed(self, resolve: int) -> int:
        """Steps executed after ``resolve`` (the last shrinking window executes all it has)."""
        last = self.shrinking and resolve == self.resolves - 1
        return self.horizon(resolve) if last else min(self.shift, self.horizon(resolve))


@dataclass(frozen=True)
class ResolveStats:
    """One resolve: its iterations, final cost, status and timings.

    Attributes:
        resolve: Index. iterations: Iterations run. cost, initial_cost: Final and warm-start
            cost of the window. status: Why the solve stopped.
        solve_time: Solver seconds. time_derivatives, time_backward, time_forward: Seconds of
            each phase over the iterations. time_policy: Seconds of the final policy pass.
        executed_time: Seconds of motion this resolve executed (its steps times dt).
        jacobians: Knots linearized by the Jacobian method. reused: Knots whose Jacobians were
            reused from the previous resolve (:mod:`~hydroilqr.derivatives.reuse`).
        deviation: How far the state after the executed steps is from the state this resolve
            planned there (norm of their tangent-space difference; 0 on the planning model
            without a push). The next resolve compares it with
            :attr:`RecedingHorizonConfig.recovery_threshold`.

    A checkpoint from before the last five fields existed loads them as 0.
    """

    resolve: int
    iterations: int
    cost: float
    initial_cost: float
    status: str
    solve_time: float
    time_derivatives: float
    time_backward: float
    time_forward: float
    time_policy: float = 0.0
    executed_time: float = 0.0
    jacobians: int = 0
    reused: int = 0
    deviation: float = 0.0

    @property
    def real_time_factor(self) -> float:
        """Solver seconds per second of executed motion (< 1: faster than real time)."""
        return self.solve_time / self.executed_time if self.executed_time > 0 else float("nan")


STATS_FIELDS = tuple(f.name for f in fields(ResolveStats))
#: Integer-valued stats (a checkpoint stores the numeric ones as one float array).
INT_STATS = ("resolve", "iterations", "jacobians", "reused")


@dataclass(frozen=True)
class Push:
    """A disturbance of the executed system: ``delta_v`` added to v at time ``time``.

    Attributes:
        time: Seconds from the start (>= 0); it acts at the nearest planning knot, before that
            knot's input is computed.
        delta_v: (nv,) change of the generalized velocities (e.g. a floating base's world-frame
            linear velocity).
    """

    time: float
    delta_v: tuple[float, ...]

    def __post_init__(self) -> None:
        if not (np.isfinite(self.time) and self.time >= 0):
            raise InputError(f"the push time must be finite and >= 0 s, got {self.time!r}")
        if not np.all(np.isfinite(self.delta_v)):
            raise InputError(f"the push velocity must be finite, got {self.delta_v!r}")

    def knot(self, time_step: float) -> int:
        """The planning knot the push acts at."""
        return round(self.time / time_step)


@dataclass(frozen=True)
class RecedingHorizonResult:
    """The stitched trajectory.

    Attributes:
        xs: (R * shift + 1, nx) executed states (window + 1 if shrinking). us: (len(xs) - 1, nu)
            executed inputs.
        gains: (len(us), nu, ndx) feedback gains of the executed steps (paper sign).
        stats: One :class:`ResolveStats` per resolve.
        iteration_times: Seconds of every iteration of every resolve (for box plots).
        derivative_method: The Jacobian method used.
        time_step: dt in s.
    """

    xs: np.ndarray
    us: np.ndarray
    gains: np.ndarray
    stats: tuple[ResolveStats, ...]
    iteration_times: np.ndarray
    derivative_method: str
    time_step: float

    @property
    def wall_time(self) -> float:
        """Total solver seconds over all resolves."""
        return float(sum(s.solve_time for s in self.stats))

    @property
    def real_time_factor(self) -> float:
        """Solver seconds per second of executed motion over the whole run."""
        return self.wall_time / ((len(self.xs) - 1) * self.time_step)
