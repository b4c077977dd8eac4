"""When a solve stops: the stop rule, judged after each ``ILQR.step`` on its outcome."""

from __future__ import annotations

from dataclasses import dataclass

from hydroilqr.core.result import SolveStatus
from hydroilqr.ilqr.options import SolverOptions
from hydroilqr.ilqr.state import SolverState, StepOutcome


@dataclass(frozen=True)
class StopRule:
    """The stop test, applied after each :meth:`ILQR.step` to its outcome.

    - ``NO_DIRECTION``: ``regularization_limit`` (or ``backward_pass_failed`` without
      regularization);
    - ``MODEL_CONVERGED`` (see :meth:`model_converged`): ``converged_expected_reduction``;
    - ``REJECTED``: ``line_search_failed`` without regularization, ``regularization_limit``
      once mu exceeds ``mu_max``;
    - ``ACCEPTED``: ``converged`` when the step lowered the cost by less than
      ``abs_cost_tolerance``, or was a full step lowering it by less than
      ``rel_cost_tolerance`` of it, or the last ``stall_iterations`` accepted steps together did
      (the relative tests count steps taken at mu >= 1 only once the schedule has raised mu);
    - otherwise ``max_iterations`` at the cap, else None (go on).
    """

    options: SolverOptions

    def model_converged(self, state: SolverState, expected: float) -> bool:
        """Whether a full step expected to lower the cost by ``expected`` is not worth trying.

        Only while mu < 1: a heavily damped model predicts little because it is damped.
        """
        tolerance = self.options.expected_reduction_tolerance
        return (
            tolerance > 0.0
            and expected <= tolerance * max(abs(state.cost), 1e-12)
            and state.mu < 1.0
        )

    def _negligible_progress(self, state: SolverState) -> bool:
        """Whether the latest full step, or the last ``stall_iterations`` accepted steps
        together, lowered the cost by less than ``rel_cost_tolerance`` of it.

        With regularization, steps taken at mu >= 1 count only once the schedule has raised mu
        (``state.mu_raised``: a rejection, a short step or a failed backward pass showed that
        larger steps fail). Until then a small step is small because the solve *started*
        damped, and mu is still coming down: from ``mu_init=1e6`` the fake system otherwise
        "converged" after one step at 300x the optimum's cost (issue 24, bug 2)."""
        opts = self.options
        trusted = opts.regularization == "none" or state.mu_raised
        record, recent = state.history[-1], state.recent
        if (record.step_size == 1.0 and (trusted or record.regularization < 1.0)
                and recent[-1] < opts.rel_cost_tolerance):
            return True
        window = opts.stall_iterations
        if len(recent) < window or sum(recent[-window:]) >= opts.rel_cost_tolerance:
            return False
        steps = [r for r in reversed(state.history) if r.accepted][:window]
        return trusted or all(r.regularization < 1.0 for r in steps)

    def __call__(self, state: SolverState) -> SolveStatus | None:
        opts = self.options
        adaptive = opts.regularization != "none"
        outcome = state.outcome
        if outcome is StepOutcome.NO_DIRECTION:
            return (
                SolveStatus.REGULARIZATION_LIMIT if adaptive else SolveStatus.BACKWARD_PASS_FAILED
            )
        if outcome is StepOutcome.MODEL_CONVERGED:
            return SolveStatus.CONVERGED_EXPECTED
        if outcome is StepOutcome.REJECTED:
            if not adaptive:
                return SolveStatus.LINE_SEARCH_FAILED
            if state.mu > opts.mu_max:
                return SolveStatus.REGULARIZATION_LIMIT
        elif outcome is StepOutcome.ACCEPTED:
            if state.history[-1].actual_reduction < opts.abs_cost_tolerance or (
                self._negligible_progress(state)
            ):
                return SolveStatus.CONVERGED
        if state.iteration >= state.max_iterations:
            return SolveStatus.MAX_ITERATIONS
        return None


def callback_status(answer) -> SolveStatus | None:
    """The status a callback's answer asks for: a :class:`SolveStatus` as it is, ``True`` as
    :attr:`SolveStatus.STOPPED_BY_CALLBACK`, anything else None (go on)."""
    if isinstance(answer, SolveStatus):
        return answer
    return SolveStatus.STOPPED_BY_CALLBACK if answer is True else None
