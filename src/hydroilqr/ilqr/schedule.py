"""When a portfolio stops paying for a member: the cancellation rule, from the member's own
progress.

A member that does not hold the lowest cost is cut once the gap to that cost is more than
``factor`` times what it can plausibly still gain: the larger of

- its recent pace kept up for the next ``horizon`` iterations (at most those its cap leaves;
  the pace is its mean reduction per iteration over the last ``window`` iterations), and
- ``expected`` times what its own model promises: the reduction the model predicted for the
  last step divided by that step's size, i.e. per unit step. A plateau of tiny backtracked
  steps whose model still promises a large reduction is not a stall: on a held-out cart-pole
  such a member crept for 12 iterations at 0.02 per iteration, its model promising ~300, then
  fell from 233 to 120.

Costs only decrease, so the lowest cost any member holds now bounds the portfolio's result from
above. No member is cut before ``window`` iterations; a leader is never cut.

With ``stall_leader`` (off by default), a leader (other than a reference member) whose last
``window`` iterations gained less than ``stall_progress`` of its cost, and whose model expects
no more of a step either, stops as converged once another member has stopped on its own: it is
polished no further. Off, because a leader's plateau is not its end: on the Kinova lift in
target mode the damped member gained 1.13 of 44 in 8 iterations, was stopped at 43.07 (20 cm
from the target), and alone went on to 2.96 (8.6 mm) after 92; in real suite runs 23 of the 24
leaders it stopped would have ended lower.

The defaults were chosen offline on full runs of every candidate member over the robustness
suite and a held-out draw (``benchmarks/bench_member_runs.py``, then
``benchmarks/replay_schedules.py``): there they never cut a member that would have ended lower
than the portfolio's result, and ``window=8`` is one iteration longer than the shortest window
that did not (see ``docs/robustness.md``).
"""

from __future__ import annotations

from dataclasses import dataclass

from hydroilqr.core.errors import InputError, positive_int


@dataclass(frozen=True)
class CancelRule:
    """The cancellation rule of a :class:`~hydroilqr.ilqr.portfolio.Portfolio`.

    Attributes:
        factor: K > 0: cut when the gap exceeds K times the plausible gain.
        window: Iterations (>= 1) the pace is measured over; no member is cut before.
        horizon: Iterations (>= 1) the pace is extrapolated over (at most those left).
        expected: E >= 0: the model's promise (predicted reduction per unit step) counts E
            times.
        stall_leader: Stop a stalled leader once another member has stopped (off: see the
            module docstring).
        stall_progress: Relative gain over ``window`` iterations below which a leader stalls.
    """

    factor: float = 1.0
    window: int = 8
    horizon: int = 50
    expected: float = 0.3
    stall_leader: bool = False
    stall_progress: float = 0.03

    def __post_init__(self) -> None:
        if not self.factor > 0.0:
            raise InputError(f"factor must be > 0, got {self.factor!r}")
        object.__setattr__(self, "window", positive_int("window", self.window))
        object.__setattr__(self, "horizon", positive_int("horizon", self.horizon))
        for name in ("expected", "stall_progress"):
            if not getattr(self, name) >= 0.0:
                raise InputError(f"{name} must be >= 0, got {getattr(self, name)!r}")

    def cut(self, state, lead: float, options) -> str | None:
        """Why the member at ``state`` (running, not the leader) is cut, or None.

        Args:
            state: Its :class:`~hydroilqr.ilqr.state.SolverState`.
            lead: The lowest cost any member of the portfolio holds.
            options: Its :class:`~hydroilqr.ilqr.options.SolverOptions` (the smallest step
                its line search tries, to which a rejected step's expectation belongs).
        """
        history = state.history
        k, cost = len(history), state.cost
        if cost <= lead or k < self.window:
            return None
        before = _cost_before(history, k - self.window)
        rate = (before - cost) / self.window
        remaining = min(max(state.max_iterations - k, 0), self.horizon)
        last = history[-1]
        # Per unit step: the expectation belongs to the step taken, or (rejected) the last tried.
        eps = last.step_size if last.step_size > 0.0 else smallest_step(options)
        promise = max(last.expected_reduction, 0.0) / eps
        plausible = max(rate * remaining, self.expected * promise)
        gap = cost - lead
        if gap <= self.factor * plausible:
            return None
        return (f"{gap:.4g} above the leader, more than {self.factor:g} x what it could still "
                f"gain (max of {rate:.3g}/iteration x {remaining} iterations, "
                f"{self.expected:g} x its model's {promise:.3g} per unit step)")

    def stalled(self, state) -> str | None:
        """Why the leader at ``state`` stops polishing (once another member stopped), or None:
        its last ``window`` iterations gained less than ``stall_progress`` of its cost, and its
        model expects no more than that of a step either."""
        history = state.history
        k = len(history)
        if not self.stall_leader or k < self.window:
            return None
        before = _cost_before(history, k - self.window)
        small = self.stall_progress * abs(before)
        model = self.expected * max(history[-1].expected_reduction, 0.0)
        if before - state.cost >= small or model >= small:
            return None
        return (f"gained {before - state.cost:.3g} (< {self.stall_progress:g} of its cost) in "
                f"{self.window} iterations after another member stopped")


def smallest_step(options) -> float:
    """The smallest eps the line search of ``options`` tries (1, d, d^2, ... >= min_step)."""
    eps = 1.0
    while eps * options.step_decrease >= options.min_step:
        eps *= options.step_decrease
    return eps


def _cost_before(history, index: int) -> float:
    """The cost before iteration ``index`` + 1 (0-based records: after ``index`` iterations)."""
    record = history[index]
    return record.cost + record.actual_reduction
