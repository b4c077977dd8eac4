"""A gait-clock prior: foot heights on a clock, a contact-timing and swing-clearance cost.

Each foot j runs through cycles of period T with its own phase offset phi_j; with
s = (t / T - phi_j) mod 1 the foot is in swing while s < sigma (the swing fraction) and in stance
after. Its reference height is

    z_ref,j(t) = z_stance,j + h sin(pi s / sigma)   in swing,   z_stance,j   in stance,

and the prior adds, per foot and knot, ``0.5 w (z_foot - z_ref)^2`` on the foot frame's height
(a :class:`~hydroilqr.costs.frame.FramePositionTerm` weighting z only; w is multiplied by dt as
running weights are). Contact-implicit MPC for quadrupeds adds such a term to favour a chosen
footfall pattern without prescribing contact forces; the Mini Cheetah's ``--trot-prior`` is one.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from hydroilqr.core.errors import InputError
from hydroilqr.costs.frame import FramePositionTerm
from hydroilqr.model.dynamics import DrakeDynamics

#: Phase offsets of the named patterns, feet in the order front-left, front-right, hind-left,
#: hind-right: a trot moves diagonal pairs together, a pace lateral pairs, a bound front and
#: hind pairs; a walk lifts one foot at a time (left hind, left front, right hind, right front).
GAIT_PATTERNS: dict[str, tuple[float, ...]] = {
    "trot": (0.0, 0.5, 0.5, 0.0),
    "pace": (0.0, 0.5, 0.0, 0.5),
    "bound": (0.0, 0.0, 0.5, 0.5),
    "walk": (0.25, 0.75, 0.0, 0.5),
}
#: Fraction of each cycle a foot swings in the named patterns (a walk keeps three feet down).
SWING_FRACTIONS: dict[str, float] = {"trot": 0.5, "pace": 0.5, "bound": 0.5, "walk": 0.25}


@dataclass(frozen=True)
class GaitClock:
    """The clock of a gait prior.

    Attributes:
        period: Stride period T, s (> 0).
        phases: Phase offset of each foot, in cycles ([0, 1)).
        swing_height: Peak clearance h of a swinging foot, m (>= 0).
        swing_fraction: Fraction sigma of a cycle in swing, in (0, 1).
    """

    period: float
    phases: tuple[float, ...]
    swing_height: float
    swing_fraction: float = 0.5

    def __post_init__(self) -> None:
        for name, value, ok in (("period", self.period, lambda v: v > 0),
                                ("swing_height", self.swing_height, lambda v: v >= 0),
                                ("swing_fraction", self.swing_fraction, lambda v: 0 < v < 1)):
            if isinstance(value, bool) or not isinstance(value, int | float) or not (
                    np.isfinite(value) and ok(value)):
                raise InputError(f"gait {name} out of range, got {value!r}")
        phases = np.asarray(self.phases, dtype=float)
        if phases.ndim != 1 or len(phases) == 0 or not np.all(np.isfinite(phases)):
            raise InputError(f"gait phases must be finite numbers, one per foot, got "
                             f"{self.phases!r}")
        object.__setattr__(self, "phases", tuple(float(p) for p in phases))

    @classmethod
    def pattern(cls, name: str | Sequence[float], period: float, swing_height: float
                ) -> GaitClock:
        """The clock of a named pattern (:data:`GAIT_PATTERNS`) or of explicit phase offsets
        (a swing fraction of one half)."""
        if isinstance(name, str):
            if name not in GAIT_PATTERNS:
                raise InputError(f"unknown gait pattern {name!r}; known: "
                                 f"{', '.join(GAIT_PATTERNS)} (or phase offsets)")
            return cls(period, GAIT_PATTERNS[name], swing_height, SWING_FRACTIONS[name])
        return cls(period, tuple(name), swing_height)

    def lift(self, times: np.ndarray) -> np.ndarray:
        """(len(times), feet) height above stance of each foot's reference at ``times`` (s)."""
        t = np.asarray(times, dtype=float)[:, None]
        cycle = (t / self.period - np.array(self.phases)[None, :]) % 1.0
        swing = cycle < self.swing_fraction
        return self.swing_height * np.sin(np.pi * np.where(swing, cycle / self.swing_fraction,
                                                           0.0))

    def in_swing(self, times: np.ndarray) -> np.ndarray:
        """(len(times), feet) booleans: the clock has the foot in swing."""
        t = np.asarray(times, dtype=float)[:, None]
        return (t / self.period - np.array(self.phases)[None, :]) % 1.0 < self.swing_fraction


def foot_height_terms(dynamics: DrakeDynamics, frames: Sequence[str], stance: Sequence[float],
                      clock: GaitClock, weight: float, knots: np.ndarray,
                      labels: Sequence[str] | None = None) -> list[FramePositionTerm]:
    """The prior's running terms, one per foot, over a window's ``knots``.

    Args:
        dynamics: The system; its time step turns knots into clock times and scales ``weight``.
        frames: Foot frame names (their origins are the points whose height is priced).
        stance: Each foot frame's height in stance, m (e.g. a sphere foot's radius).
        clock: The gait clock (one phase per frame).
        weight: w per m^2 s (>= 0).
        knots: (n,) absolute knots of the window's running steps (the terms index them 0..n-1).
        labels: Term names (default ``<frame>_gait_prior``).
    """
    if len(frames) != len(clock.phases) or len(stance) != len(frames):
        raise InputError(f"the gait clock has {len(clock.phases)} phases for {len(frames)} feet "
                         f"and {len(stance)} stance heights")
    dt = dynamics.time_step
    heights = np.asarray(stance, dtype=float)[None, :] + clock.lift(np.asarray(knots) * dt)
    w = dt * weight * np.array([0.0, 0.0, 1.0])
    zeros = np.zeros(len(knots))
    labels = labels or [f"{frame}_gait_prior" for frame in frames]
    return [FramePositionTerm(dynamics, frame, np.column_stack([zeros, zeros, heights[:, j]]), w,
                              name=label)
            for j, (frame, label) in enumerate(zip(frames, labels, strict=True))]
