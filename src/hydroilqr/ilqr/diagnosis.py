"""Why a solve went nowhere: no contact, hence no gradient, and a contact-seeking first stage.

Hydroelastic contact exerts no force, and so gives the cost no gradient, until two geometries
overlap. A trajectory on which no geometry pair ever touches, started from a guess whose cost the
model cannot lower, is stuck on that plateau: the solver ends with the cost unchanged under some
generic status. :func:`diagnose` recognizes that ending and gives the result the status
``NO_CONTACT_GRADIENT`` and a one-line hint naming the closest pairs that never touch and their
distance.

The way off the plateau is a first stage whose cost does see the gap:
:func:`contact_seeking_problem` adds to the user's cost, per named body pair,
``w * max(0, phi + margin)^2`` on the signed distance phi (running terms times dt, and at the
final knot: :mod:`hydroilqr.costs.seeking`), so the stage closes the gap until the pair overlaps
by ``margin``; its inputs then warm-start the user's problem.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import replace

import numpy as np

from hydroilqr.core.result import SolveResult, SolveStatus
from hydroilqr.costs.seeking import contact_seeking_costs
from hydroilqr.model.dynamics import DrakeDynamics
from hydroilqr.problem import Problem

#: Relative cost decrease, and relative decrease the model predicted, below which a solve is
#: taken to have found no gradient at all.
NO_GRADIENT_TOLERANCE = 1e-6
HINT_PAIRS = 3  # closest pairs named in the hint


def closest_approach(dynamics: DrakeDynamics, xs: np.ndarray) -> list[tuple[str, str, float, int]]:
    """Per body pair: (body_a, body_b, smallest signed distance over ``xs`` in m, its knot),
    closest first. Geometry pairs Drake has no distance for are left out."""
    best: dict[tuple[str, str], tuple[float, int]] = {}
    for k, x in enumerate(xs):
        for pair in dynamics.signed_distances(x):
            key = (pair.body_a, pair.body_b)
            if key not in best or pair.distance < best[key][0]:
                best[key] = (pair.distance, k)
    return sorted(((a, b, d, k) for (a, b), (d, k) in best.items()), key=lambda t: t[2])


def no_contact_hint(problem: Problem, result: SolveResult) -> str | None:
    """The hint for a solve stuck before contact, or None if it is not one.

    A solve is stuck when its cost fell by less than ``NO_GRADIENT_TOLERANCE`` of the initial
    cost and the model never predicted more, while some geometry pair never touches (other
    pairs may, e.g. an object resting on the ground the arm has yet to reach); the hint names
    the closest of the pairs that never touch.
    """
    if result.status in (SolveStatus.INTERRUPTED, SolveStatus.TIME_LIMIT):
        return None  # stopped from outside, not on a plateau
    scale = max(abs(result.initial_cost), 1e-12)
    if not np.isfinite(result.initial_cost) or not hasattr(problem.dynamics, "signed_distances"):
        return None  # (a system without geometry queries, e.g. a test double)
    if result.initial_cost - result.cost > NO_GRADIENT_TOLERANCE * scale:
        return None
    expected = max((max(r.expected_reduction, 0.0) for r in result.history), default=0.0)
    if expected > NO_GRADIENT_TOLERANCE * scale:
        return None
    pairs = [p for p in closest_approach(problem.dynamics, result.xs) if p[2] > 0.0]
    if not pairs:
        return None  # every pair that could touch did: not this plateau
    named = ", ".join(f"{a}-{b} {_length(d)} (knot {k})" for a, b, d, k in pairs[:HINT_PAIRS])
    more = f" and {len(pairs) - HINT_PAIRS} more" if len(pairs) > HINT_PAIRS else ""
    first = f"{pairs[0][0]},{pairs[0][1]}"
    return (f"the cost has no gradient: hydroelastic contact gives none before contact, and "
            f"these pairs never touch: {named}{more}; start them in contact or solve a "
            f"contact-seeking stage first (solve --seek-contact {first})")


def _length(metres: float) -> str:
    return f"{1e3 * metres:.3g} mm" if metres < 0.1 else f"{metres:.3g} m"


def diagnose(problem: Problem, result: SolveResult) -> SolveResult:
    """``result`` with status ``NO_CONTACT_GRADIENT`` and its hint when it is stuck before
    contact (see :func:`no_contact_hint`); otherwise ``result`` itself."""
    hint = no_contact_hint(problem, result)
    if hint is None:
        return result
    return replace(result, status=SolveStatus.NO_CONTACT_GRADIENT, hint=hint)


def contact_seeking_problem(problem: Problem, pairs: Sequence[tuple[str, str]],
                            weight: float = 1e6, margin: float = 1e-3) -> Problem:
    """``problem`` with a cost on the gap of each body pair, as a warm-start stage.

    Args:
        problem: The user's problem.
        pairs: (body_a, body_b) names that should touch; ``world`` stands for geometry welded
            to the world (or name it ``world/<geometry>``).
        weight: w in 1/m^2 (the default makes a 1 mm gap cost about 1 per knot).
        margin: Overlap (m) at which the added cost vanishes, so the stage ends in contact.

    Raises:
        InputError: A pair has no collision geometry, or a bad weight or margin.
    """
    running, terminal = contact_seeking_costs(problem.running_cost, problem.terminal_cost,
                                              problem.dynamics, pairs, weight, margin)
    return replace(problem, running_cost=running, terminal_cost=terminal,
                   name=f"{problem.name}+seek-contact" if problem.name else "seek-contact",
                   metadata={**problem.metadata, "contact_seeking": {
                       "pairs": [list(p) for p in running.gap.pairs], "weight": weight,
                       "margin": margin}})
