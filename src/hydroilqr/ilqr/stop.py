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
      ``rel_cost_tolerance`` of it, or the last ``stall_iterations`` accepted steps together did;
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
            record, recent = state.history[-1], state.recent
            # Relative progress counts after a full step (the model's own answer) or when
            # several accepted steps in a row all make negligible progress.
            stalled = len(recent) >= opts.stall_iterations and sum(
                recent[-opts.stall_iterations :]
            ) < opts.rel_cost_tolerance
            if record.actual_reduction < opts.abs_cost_tolerance or (
                (record.step_size == 1.0 and recent[-1] < opts.rel_cost_tolerance) or stalled
            ):
                return SolveStatus.CONVERGED
        if state.iteration >= state.max_iterations:
            return SolveStatus.MAX_ITERATIONS
        return None
