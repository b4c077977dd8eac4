"""What a solve returns: the trajectory, its local feedback policy and the iteration history.

Sign convention (the paper's): the local policy is

    u_k = clip(u_bar_k - eps * kappa_k - K_k diff(x, x_bar_k), u_lower, u_upper)

with eps = 0 once converged. ``diff`` is plain subtraction for states without quaternions.
"""

from __future__ import annotations

import math
import numbers
from dataclasses import asdict, dataclass, fields
from enum import StrEnum

import numpy as np

from hydroilqr.core.errors import InputError, as_array, as_vector, brief
from hydroilqr.core.state import StateSpace


class SolveStatus(StrEnum):
    """Why the solver stopped."""

    CONVERGED = "converged"  # relative/absolute cost change below tolerance
    CONVERGED_EXPECTED = "converged_expected_reduction"  # model predicts no further decrease
    MAX_ITERATIONS = "max_iterations"
    LINE_SEARCH_FAILED = "line_search_failed"  # no step decreased the cost (vanilla stops here)
    REGULARIZATION_LIMIT = "regularization_limit"  # mu grew past its maximum
    BACKWARD_PASS_FAILED = "backward_pass_failed"  # Quu not positive definite, no regularization
    STOPPED_BY_CALLBACK = "stopped_by_callback"  # the iteration callback returned True
    TIME_LIMIT = "time_limit"  # SolverOptions.time_limit ran out: the best trajectory so far
    INTERRUPTED = "interrupted"  # a signal (SIGTERM, Ctrl-C) stopped the CLI's solve
    # Cost unchanged, the model predicted no decrease, and some geometry pair never touched:
    # hydroelastic contact gives no gradient before contact (SolveResult.hint names the pairs).
    NO_CONTACT_GRADIENT = "no_contact_gradient"

    @property
    def converged(self) -> bool:
        """True for the two converged states."""
        return self in (SolveStatus.CONVERGED, SolveStatus.CONVERGED_EXPECTED)


@dataclass(frozen=True)
class IterationRecord:
    """One solver iteration.

    Attributes:
        iteration: 1-based index.
        cost: Cost after the iteration (unchanged when the step was rejected).
        expected_reduction: Reduction the quadratic model predicted for the taken (or last
            tried) step size.
        actual_reduction: Cost before minus cost after (0 when rejected).
        step_size: Accepted line-search step eps (0 when rejected).
        regularization: mu used in the backward pass.
        accepted: Whether the cost decreased enough to take the step.
        line_search_trials: Rollouts tried by the line search.
        time_derivatives, time_backward, time_forward: Seconds in each phase.
    """

    iteration: int
    cost: float
    expected_reduction: float
    actual_reduction: float
    step_size: float
    regularization: float
    accepted: bool
    line_search_trials: int
    time_derivatives: float
    time_backward: float
    time_forward: float

    @property
    def time_total(self) -> float:
        """Seconds spent in the iteration."""
        return self.time_derivatives + self.time_backward + self.time_forward


HISTORY_FIELDS: tuple[str, ...] = tuple(f.name for f in fields(IterationRecord))


@dataclass(frozen=True)
class Policy:
    """The local feedback policy u = clip(u_bar - K diff(x, x_bar)) around a nominal trajectory.

    Attributes:
        xs: (N+1, nx) nominal states. us: (N, nu) nominal inputs. gains: (N, nu, ndx) K.
        state_space: For ``diff``. u_lower, u_upper: (nu,) bounds applied to every output.
        time_step: dt, for :meth:`at_time`.
    """

    xs: np.ndarray
    us: np.ndarray
    gains: np.ndarray
    state_space: StateSpace
    u_lower: np.ndarray
    u_upper: np.ndarray
    time_step: float

    def __post_init__(self) -> None:
        space = self.state_space
        if not isinstance(space, StateSpace):
            raise InputError(f"state_space must be a StateSpace, got {brief(space)}")
        try:
            us = np.asarray(self.us, dtype=float)
        except (TypeError, ValueError) as exc:
            raise InputError(f"us must be numeric, got {brief(self.us)}") from exc
        if us.ndim != 2 or us.shape[0] < 1:
            raise InputError(f"us must be an (N, nu) array with N >= 1, got {brief(self.us)}")
        n, nu = us.shape
        object.__setattr__(self, "us", as_array("us", us, (n, nu)))
        object.__setattr__(self, "xs", as_array("xs", self.xs, (n + 1, space.nx)))
        object.__setattr__(self, "gains", as_array("gains", self.gains, (n, nu, space.ndx)))
        for name in ("u_lower", "u_upper"):
            try:
                bound = np.asarray(getattr(self, name), dtype=float)
            except (TypeError, ValueError) as exc:
                raise InputError(f"{name} must be numeric") from exc
            if bound.shape != (nu,) or np.isnan(bound).any():
                raise InputError(f"{name} must be {nu} numbers (inf for none), got "
                                 f"{brief(getattr(self, name))}")
            object.__setattr__(self, name, bound)
        if np.any(self.u_lower > self.u_upper):
            raise InputError("u_lower must not exceed u_upper")
        dt = self.time_step
        if isinstance(dt, bool) or not isinstance(dt, numbers.Real) or not (
                math.isfinite(dt) and dt > 0):
            raise InputError(f"time_step must be a positive number of seconds, got {brief(dt)}")

    def __call__(self, k: int, x: np.ndarray) -> np.ndarray:
        """Input at knot ``k`` (0 <= k < N) for state ``x`` (nx,).

        Raises:
            InputError: ``k`` outside [0, N) or not an integer; ``x`` of the wrong size or not
                finite.
        """
        return np.clip(self.command(k, x), self.u_lower, self.u_upper)

    def command(self, k: int, x: np.ndarray) -> np.ndarray:
        """u_bar - K diff(x, x_bar) at knot ``k`` before the bounds (to count saturation)."""
        horizon = self.us.shape[0]
        # A negative index would silently read the plan from its end.
        if isinstance(k, bool | np.bool_) or not isinstance(k, int | np.integer) or not (
            0 <= k < horizon
        ):
            raise InputError(f"policy knot must be an integer in [0, {horizon}), got {k!r}")
        x = as_vector("policy state x", x, self.xs.shape[1])
        dx = self.state_space.diff(x, self.xs[k])
        return self.us[k] - self.gains[k] @ dx

    def at_time(self, t: float, x: np.ndarray) -> np.ndarray:
        """Zero-order-hold policy at time ``t`` seconds (clamped to the horizon)."""
        if isinstance(t, bool) or not isinstance(t, numbers.Real) or not math.isfinite(t):
            raise InputError(f"time must be a finite number of seconds, got {brief(t)}")
        k = int(np.clip(np.floor(t / self.time_step + 1e-9), 0, self.us.shape[0] - 1))
        return self(k, x)


@dataclass(frozen=True)
class SolveResult:
    """A solve's output.

    Attributes:
        xs: (N+1, nx) optimal states. us: (N, nu) optimal inputs.
        gains: (N, nu, ndx) feedback gains K (paper sign). feedforward: (N, nu) kappa.
        cost: Final cost. status: Why the solver stopped.
        history: One :class:`IterationRecord` per iteration.
        solve_time: Wall-clock seconds of the whole solve.
        state_space, u_lower, u_upper, time_step: What :meth:`policy` needs.
        initial_cost: Cost of the initial guess.
        derivative_method: The Jacobian method used (what ``auto`` chose, if it was asked for).
        final_regularization: mu when the solver stopped (to warm-start the next solve).
        policy_time: Seconds of the linearization and backward pass after the last iteration
            that made ``gains``/``feedforward`` those of ``xs``/``us`` (0 if none was needed or
            asked for; not part of ``history``).
        member: With ``strategy="portfolio"``: the member whose result this is.
        members: With ``strategy="portfolio"``: per member a dict of name, cost, iterations,
            status (``cancelled`` or ``stalled`` when the portfolio stopped it, with a
            ``reason``), seconds and whether it was chosen.
        hint: One line on what to do next, or "" (e.g. the pairs that never touch for
            ``NO_CONTACT_GRADIENT``).
    """

    xs: np.ndarray
    us: np.ndarray
    gains: np.ndarray
    feedforward: np.ndarray
    cost: float
    status: SolveStatus
    history: tuple[IterationRecord, ...]
    solve_time: float
    state_space: StateSpace
    u_lower: np.ndarray
    u_upper: np.ndarray
    time_step: float
    initial_cost: float
    derivative_method: str = ""
    final_regularization: float = 0.0
    policy_time: float = 0.0
    member: str = ""
    members: tuple[dict, ...] = ()
    hint: str = ""

    @property
    def iterations(self) -> int:
        """Number of iterations run (accepted or not)."""
        return len(self.history)

    @property
    def accepted_iterations(self) -> int:
        """Number of iterations whose step was taken."""
        return sum(1 for r in self.history if r.accepted)

    @property
    def converged(self) -> bool:
        """True when the solver stopped on a convergence test."""
        return self.status.converged

    def policy(self) -> Policy:
        """The local feedback policy around the optimal trajectory."""
        return Policy(
            self.xs,
            self.us,
            self.gains,
            self.state_space,
            self.u_lower,
            self.u_upper,
            self.time_step,
        )

    def history_arrays(self) -> dict[str, np.ndarray]:
        """The history as one array per field (for npz files and plots)."""
        rows = [asdict(r) for r in self.history]
        return {
            name: np.array([row[name] for row in rows], dtype=float if name != "accepted" else bool)
            for name in HISTORY_FIELDS
        }

    def iteration_times(self) -> np.ndarray:
        """(iterations,) seconds spent in each iteration (:attr:`IterationRecord.time_total`)."""
        return np.array([r.time_total for r in self.history], dtype=float)

    def phase_times(self) -> dict[str, float]:
        """Total seconds per phase over all iterations."""
        arrays = self.history_arrays()
        return {
            phase: float(np.sum(arrays[f"time_{phase}"]))
            for phase in ("derivatives", "backward", "forward")
        }
