"""The solver: iLQR and its parts, one configuration or a portfolio of them, and the diagnosis of
a solve stuck before contact.

- ``options``: :class:`SolverOptions`, the settings, checked.
- ``solver``: :class:`ILQR` (start / step / iterate / finish / solve) and its mu schedule.
- ``backward``, ``boxqp``: the backward pass and its box QP for the input limits.
- ``line_search``: the forward pass, rollouts of the new policy.
- ``state``, ``stop``: a solve in progress (:class:`SolverState`) and the :class:`StopRule`.
- ``strategy``, ``portfolio``: one configuration alone, or a :class:`Portfolio` side by side.
- ``diagnosis``: a plateau before contact, and the contact-seeking first stage.
"""

from hydroilqr.ilqr.backward import BackwardPassResult, backward_pass
from hydroilqr.ilqr.boxqp import BoxQPResult, solve_box_qp
from hydroilqr.ilqr.diagnosis import closest_approach, contact_seeking_problem, diagnose
from hydroilqr.ilqr.line_search import rollout_policy
from hydroilqr.ilqr.options import KEYPOINT_MODES, REGULARIZATIONS, STRATEGIES, SolverOptions
from hydroilqr.ilqr.portfolio import DEFAULT_MEMBERS, PAPER_CHANGES, Member, Portfolio
from hydroilqr.ilqr.solver import ILQR, solve
from hydroilqr.ilqr.state import SolverState, StepOutcome
from hydroilqr.ilqr.stop import StopRule
from hydroilqr.ilqr.strategy import Single, choose_strategy

__all__ = [
    "DEFAULT_MEMBERS",
    "ILQR",
    "KEYPOINT_MODES",
    "PAPER_CHANGES",
    "REGULARIZATIONS",
    "STRATEGIES",
    "BackwardPassResult",
    "BoxQPResult",
    "Member",
    "Portfolio",
    "Single",
    "SolverOptions",
    "SolverState",
    "StepOutcome",
    "StopRule",
    "backward_pass",
    "choose_strategy",
    "closest_approach",
    "contact_seeking_problem",
    "diagnose",
    "rollout_policy",
    "solve",
    "solve_box_qp",
]
