"""Footfall metrics of a legged gait from its per-step foot contacts: duty factors, pair
correlations, stride frequencies, flights and the trot criterion (the Mini Cheetah's and any
quadruped's of a spec; feet in the order front-left, front-right, hind-left, hind-right)."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from hydroilqr.core.errors import InputError

#: Default names of the four feet (the Mini Cheetah's legs).
LEGS = ("fl", "fr", "hl", "hr")

#: The ``trot_like`` criterion (stated in mpc.json): diagonal pairs in phase and clearly more
#: so than lateral and front/back pairs, every foot both in stance and in swing.
TROT_MIN_DIAGONAL = 0.3
TROT_MARGIN = 0.2
TROT_DUTY_RANGE = (0.2, 0.8)
TROT_CRITERION = (
    f"correlation_diagonal > {TROT_MIN_DIAGONAL} and correlation_diagonal exceeds both "
    f"correlation_lateral and correlation_front_back by more than {TROT_MARGIN}, and every "
    f"duty factor in [{TROT_DUTY_RANGE[0]}, {TROT_DUTY_RANGE[1]}]"
)


def foot_forces(dynamics, xs: np.ndarray, us: np.ndarray, bodies: Sequence[str]) -> np.ndarray:
    """(len(us), len(bodies)) vertical contact force (N) on each foot body at each step of a
    :class:`~hydroilqr.model.dynamics.DrakeDynamics` trajectory."""
    out = np.zeros((len(us), len(bodies)))
    for k in range(len(us)):
        for a, b, _, force in dynamics.contact_forces(xs[k], us[k]):
            for j, body in enumerate(bodies):
                if body in (a, b):
                    out[k, j] += abs(force[2])
    return out


def pair_correlations(contacts: np.ndarray) -> dict[str, float]:
    """Pearson correlations of the feet's contact signals, averaged over the pairs of a kind.

    Args:
        contacts: (n, 4) booleans, feet in the order fl, fr, hl, hr.

    Returns:
        ``diagonal`` (fl-hr, fr-hl), ``lateral`` (fl-fr, hl-hr) and ``front_back`` (fl-hl,
        fr-hr), each in [-1, 1]; a pair with a foot that never changes is left out (NaN if
        both are). A trot has diagonal near +1 and the others near -1; a pace has front/back
        near +1, a bound lateral near +1, a pronk all near +1.
    """
    c = _contact_array(contacts).astype(float)

    def corr(i: int, j: int) -> float:
        a, b = c[:, i], c[:, j]
        if a.std() == 0 or b.std() == 0:
            return float("nan")
        return float(np.corrcoef(a, b)[0, 1])

    def mean(values: list[float]) -> float:
        finite = [v for v in values if np.isfinite(v)]
        return float(np.mean(finite)) if finite else float("nan")

    fl, fr, hl, hr = range(4)
    return {"diagonal": mean([corr(fl, hr), corr(fr, hl)]),
            "lateral": mean([corr(fl, fr), corr(hl, hr)]),
            "front_back": mean([corr(fl, hl), corr(fr, hr)])}


def stride_frequency(contacts: np.ndarray, dt: float, legs: Sequence[str] = LEGS
                     ) -> dict[str, float]:
    """Touchdowns per second of each foot (Hz; 0 with fewer than two touchdowns).

    A touchdown is a step whose foot is loaded after one where it was not; the frequency is
    (touchdowns - 1) / (time from the first to the last), i.e. one over the mean stride period.

    Args:
        contacts: (n, feet) booleans. dt: Time step, s. legs: The feet's names.
    """
    c = _contact_array(contacts, len(legs))
    out = {}
    for j, leg in enumerate(legs):
        downs = np.flatnonzero(c[1:, j] & ~c[:-1, j]) + 1
        span = (downs[-1] - downs[0]) * dt if len(downs) >= 2 else 0.0
        out[leg] = float((len(downs) - 1) / span) if span > 0 else 0.0
    return out


def longest_flight(contacts: np.ndarray, dt: float) -> float:
    """Longest run of consecutive steps with all feet unloaded, in s.

    Args:
        contacts: (n, feet) booleans. dt: Time step, s.
    """
    flying = ~_contact_array(contacts, None).any(axis=1)
    longest = run = 0
    for f in flying:
        run = run + 1 if f else 0
        longest = max(longest, run)
    return float(longest * dt)


def trot_like(correlations: dict[str, float], duty_factor: dict[str, float]) -> bool:
    """Whether a gait meets :data:`TROT_CRITERION`."""
    diagonal = correlations["diagonal"]
    others = [correlations["lateral"], correlations["front_back"]]
    lo, hi = TROT_DUTY_RANGE
    return bool(np.isfinite(diagonal) and diagonal > TROT_MIN_DIAGONAL
                and all(not np.isfinite(v) or diagonal > v + TROT_MARGIN for v in others)
                and all(lo <= d <= hi for d in duty_factor.values()))


def gait_metrics(contacts: np.ndarray, dt: float = 0.005, legs: Sequence[str] = LEGS) -> dict:
    """Footfall metrics of a gait from its (n, 4) contact booleans (fl, fr, hl, hr).

    Returns duty factors (fraction of steps loaded), pair correlations
    (:func:`pair_correlations`), stride frequencies (:func:`stride_frequency`, Hz), the longest
    flight with all feet off (s) and ``trot_like`` per :data:`TROT_CRITERION`. ``legs`` names
    the feet in the keys (front-left, front-right, hind-left, hind-right).
    """
    c = _contact_array(contacts)
    duty = {leg: float(c[:, i].mean()) for i, leg in enumerate(legs)}
    correlations = pair_correlations(c)
    strides = stride_frequency(c, dt, legs)
    return {
        "duty_factor": duty,
        "correlation_diagonal": correlations["diagonal"],
        "correlation_lateral": correlations["lateral"],
        "correlation_front_back": correlations["front_back"],
        "stride_frequency_hz": strides,
        "stride_frequency_mean_hz": float(np.mean(list(strides.values()))),
        "longest_flight_s": longest_flight(c, dt),
        "trot_like": trot_like(correlations, duty),
        "trot_criterion": TROT_CRITERION,
    }


def _contact_array(contacts: np.ndarray, feet: int | None = len(LEGS)) -> np.ndarray:
    """``contacts`` as (n >= 1, feet) booleans (any number of feet if ``feet`` is None)."""
    c = np.asarray(contacts)
    if c.ndim != 2 or (feet is not None and c.shape[1] != feet) or len(c) == 0:
        shape = "4) booleans (fl, fr, hl, hr)" if feet == len(LEGS) else f"{feet}) booleans"
        raise InputError(f"contacts must be (n >= 1, {shape}, got shape {c.shape}")
    return c.astype(bool)
