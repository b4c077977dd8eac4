"""When a portfolio stops paying for a member: the cancellation rule, from the member's own
progress.

A member that does not hold the lowest cost is cut once the gap to that cost is more than
``factor`` times what it can plausibly still gain: the larger of its recent pace kept up for
the next ``horizon`` iterations (at most those its cap leaves; rate: its mean reduction per
iteration over the last ``window`` iterations) and ``expected`` times the reduction its own
model predicted for its last step -- a plateau with a large expected reduction is not a
stall. Costs
only decrease, so the lowest cost any member holds now bounds the portfolio's result from
above: a member cut by this rule would have had to beat it at ``factor`` times its pace.

The rule was chosen offline on full runs of every member over the robustness suite and a
held-out draw (``benchmarks/bench_member_runs.py``, ``benchmarks/replay_schedules.py``):
the cuts it makes there never dropped a member that would have ended lower.

A leader is never cut. With ``stall_leader``, a leader (other than a reference member) whose
last ``window`` iterations gained less than ``stall_progress`` of its cost, and whose model
expects no more, stops as converged once another member has stopped: it is polished no
further.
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
        expected: E >= 0: the model's predicted reduction counts E times.
        stall_leader: Stop a stalled leader once another member has stopped.
        stall_progress: Relative gain over ``window`` iterations below which a leader stalls.
    """

    factor: float = 3.0
    window: int = 3
    horizon: int = 10**9
    expected: float = 1.0
    stall_leader: bool = True
    stall_progress: float = 1e-2

    def __post_init__(self) -> None:
        if not self.factor > 0.0:
            raise InputError(f"factor must be > 0, got {self.factor!r}")
        object.__setattr__(self, "window", positive_int("window", self.window))
        object.__setattr__(self, "horizon", positive_int("horizon", self.horizon))
        for name in ("expected", "stall_progress"):
            if not getattr(self, name) >= 0.0:
                raise InputError(f"{name} must be >= 0, got {getattr(self, name)!r}")

    def cut(self, state, lead: float) -> str | None:
        """Why the member at ``state`` (running, not the leader) is cut, or None.

        Args:
            state: Its :class:`~hydroilqr.ilqr.state.SolverState`.
            lead: The lowest cost any member of the portfolio holds.
        """
        history = state.history
        k, cost = len(history), state.cost
        if cost <= lead or k < self.window:
            return None
        before = _cost_before(history, k - self.window)
        rate = (before - cost) / self.window
        remaining = min(max(state.max_iterations - k, 0), self.horizon)
        model = max(history[-1].expected_reduction, 0.0)
        plausible = max(rate * remaining, self.expected * model)
        gap = cost - lead
        if gap <= self.factor * plausible:
            return None
        return (f"{gap:.4g} above the leader, more than {self.factor:g} x what it could still "
                f"gain (max of {rate:.3g}/iteration x {remaining} iterations, "
                f"{self.expected:g} x expected {model:.3g})")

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


def _cost_before(history, index: int) -> float:
    """The cost before iteration ``index`` + 1 (0-based records: after ``index`` iterations)."""
    record = history[index]
    return record.cost + record.actual_reduction
