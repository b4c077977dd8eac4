"""Contact-seeking costs: the user's cost plus a penalty on the gap of named body pairs.

Hydroelastic contact gives the cost no gradient before two geometries touch. These costs add, per
body pair, ``w * max(0, phi + margin)^2`` on the signed distance phi (running terms times dt, and
at the final knot), so a solve of them closes the gap until the pair overlaps by ``margin``:
the first stage that :func:`hydroilqr.ilqr.diagnosis.contact_seeking_problem` builds.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from hydroilqr.core.errors import MAX_WEIGHT, InputError
from hydroilqr.costs.base import (
    CostSum,
    RunningCost,
    RunningExpansion,
    TerminalCost,
    TerminalExpansion,
)
from hydroilqr.model.dynamics import DrakeDynamics


class _GapTerm:
    """sum over pairs of w * max(0, phi + margin)^2 and its Gauss-Newton expansion in dx."""

    def __init__(self, dynamics: DrakeDynamics, pairs: Sequence[tuple[str, str]], weight: float,
                 margin: float) -> None:
        if not pairs:
            raise InputError("contact seeking needs at least one body pair")
        if not (np.isfinite(weight) and 0 < weight <= MAX_WEIGHT):
            raise InputError(f"contact-seeking weight must be > 0 and at most {MAX_WEIGHT:.0e}, "
                             f"got {weight!r}")
        if not (np.isfinite(margin) and margin >= 0):
            raise InputError(f"contact-seeking margin must be >= 0 m, got {margin!r}")
        self.dynamics = dynamics
        self.pairs = tuple((str(a), str(b)) for a, b in pairs)
        self.weight = float(weight)
        self.margin = float(margin)
        found = {frozenset(_names(p)) for p in dynamics.signed_distances(dynamics.default_state())}
        for a, b in self.pairs:
            if not any(_matches(a, b, names) for names in found):
                raise InputError(_no_pair_message(a, b, found, _candidates(dynamics)))

    def gaps(self, x: np.ndarray, gradients: bool) -> list[tuple[float, np.ndarray | None]]:
        """Per named pair: its smallest signed distance (over geometry pairs) and gradient."""
        distances = self.dynamics.signed_distances(x, gradients)
        out = []
        for a, b in self.pairs:
            matching = [p for p in distances if _matches(a, b, frozenset(_names(p)))]
            closest = min(matching, key=lambda p: p.distance)
            out.append((closest.distance, closest.gradient))
        return out

    def values(self, xs: np.ndarray) -> np.ndarray:
        return np.array([sum(self.weight * max(0.0, d + self.margin) ** 2
                             for d, _ in self.gaps(x, False)) for x in xs])

    def expand(self, xs: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        n, ndx = len(xs), self.dynamics.ndx
        l, lx, lxx = np.zeros(n), np.zeros((n, ndx)), np.zeros((n, ndx, ndx))
        for k, x in enumerate(xs):
            for d, g in self.gaps(x, True):
                r = max(0.0, d + self.margin)
                if r > 0.0:
                    l[k] += self.weight * r**2
                    lx[k] += 2.0 * self.weight * r * g
                    lxx[k] += 2.0 * self.weight * np.outer(g, g)
        return l, lx, lxx


def _names(pair) -> tuple[str, str]:
    return pair.body_a, pair.body_b


def _candidates(dynamics: DrakeDynamics) -> set[frozenset]:
    """Body names (``world/<geometry>`` on the world) of every pair that may collide, with or
    without a signed distance."""
    plant, inspector = dynamics.plant, dynamics.scene_graph.model_inspector()

    def name(geometry) -> str:
        body = plant.GetBodyFromFrameId(inspector.GetFrameId(geometry))
        if body.index() == plant.world_body().index():
            return f"world/{inspector.GetName(geometry)}"
        return body.name()

    return {frozenset((name(a), name(b))) for a, b in inspector.GetCollisionCandidates()}


def _no_pair_message(a: str, b: str, found: set[frozenset], candidates: set[frozenset]) -> str:
    """Why (a, b) cannot be priced, and the pairs that can: the body names alone would list a
    geometry (a half space's box twin, say) that pairs with other bodies only."""
    def text(names) -> str:
        return "-".join(sorted(names))

    lost = sorted(text(n) for n in candidates - found if _matches(a, b, n))
    why = (f"; Drake computes no signed distance for {', '.join(lost)} (e.g. a half space "
           "against a box)" if lost else "")
    return (f"no collision geometry pair between bodies {a!r} and {b!r} has a signed "
            f"distance{why}; pairs that have one: {', '.join(sorted(map(text, found)))}")


def _matches(a: str, b: str, names: frozenset) -> bool:
    """Whether the geometry pair of bodies ``names`` is the body pair (a, b); ``world`` matches
    any geometry on the world body (``world/<name>``)."""
    def hit(wanted: str, name: str) -> bool:
        return name == wanted or (wanted == "world" and name.startswith("world/"))

    first, second = (tuple(names) * 2)[:2]
    return (hit(a, first) and hit(b, second)) or (hit(b, first) and hit(a, second))


class ContactSeekingRunningCost(RunningCost):
    """The user's running cost plus dt * w * max(0, phi + margin)^2 per named pair."""

    def __init__(self, base: RunningCost, gap: _GapTerm, time_step: float) -> None:
        self.base = base
        self.gap = gap
        self.time_step = float(time_step)
        # A sum's horizon is the knots its per-knot terms cover, which may exceed N (a target
        # per knot 0..N); the problem ``base`` came from has checked it against N already.
        self.horizon = None if isinstance(base, CostSum) else base.horizon

    def values(self, xs, us):
        return self.base.values(xs, us) + self.time_step * self.gap.values(xs)

    def expand(self, xs, us):
        e = self.base.expand(xs, us)
        l, lx, lxx = self.gap.expand(xs)
        dt = self.time_step
        return RunningExpansion(e.l + dt * l, e.lx + dt * lx, e.lu, e.lxx + dt * lxx, e.luu,
                                e.lux)

    def describe(self):
        return {"type": type(self).__name__, "base": self.base.describe(),
                "pairs": [list(p) for p in self.gap.pairs], "weight": self.gap.weight,
                "margin": self.gap.margin}


class ContactSeekingTerminalCost(TerminalCost):
    """The user's terminal cost plus w * max(0, phi + margin)^2 per named pair."""

    def __init__(self, base: TerminalCost, gap: _GapTerm) -> None:
        self.base = base
        self.gap = gap

    def value(self, x):
        return self.base.value(x) + float(self.gap.values(x[None])[0])

    def expand(self, x):
        e = self.base.expand(x)
        l, lx, lxx = self.gap.expand(x[None])
        return TerminalExpansion(e.l + float(l[0]), e.lx + lx[0], e.lxx + lxx[0])

    def describe(self):
        return {"type": type(self).__name__, "base": self.base.describe()}


def contact_seeking_costs(
    running: RunningCost,
    terminal: TerminalCost,
    dynamics: DrakeDynamics,
    pairs: Sequence[tuple[str, str]],
    weight: float,
    margin: float,
) -> tuple[ContactSeekingRunningCost, ContactSeekingTerminalCost]:
    """``running`` and ``terminal`` plus the gap cost of each body pair (one gap term shared).

    Args:
        running, terminal: The user's costs.
        dynamics: The plant, for the signed distances.
        pairs: (body_a, body_b) names that should touch; ``world`` stands for geometry welded
            to the world (or name it ``world/<geometry>``).
        weight: w in 1/m^2. margin: Overlap (m) at which the added cost vanishes.

    Raises:
        InputError: A pair has no collision geometry, or a bad weight or margin.
    """
    gap = _GapTerm(dynamics, pairs, weight, margin)
    return (ContactSeekingRunningCost(running, gap, dynamics.time_step),
            ContactSeekingTerminalCost(terminal, gap))
