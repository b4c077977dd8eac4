"""Jacobians at selected knots (keypoints), linearly interpolated in between."""

from __future__ import annotations

import copy
import itertools

import numpy as np

from hydroilqr.core.errors import InputError, positive_int
from hydroilqr.derivatives.methods import Differentiator


class KeypointDifferentiator(Differentiator):
    """Jacobians at selected knots only, linearly interpolated in between.

    ``interval``: keypoints every ``interval`` knots (and the last knot). ``adaptive``: start
    from those keypoints and check every segment at its midpoint: when the midpoint's Jacobian
    differs from the linear interpolation of the segment's ends by more than ``tolerance``
    (relative to the largest of the three, in the max norm), bisect the segment and check both
    halves the same way, down to adjacent knots, so knots where contact changes the dynamics
    quickly are computed exactly. A check costs the midpoint's Jacobian, which is kept as a
    keypoint either way. Comparing the ends alone would miss a contact that starts and ends
    inside a segment and would bisect a smooth but steep change that interpolation gets right.
    Every round of new keypoints goes to ``inner`` in one call (so a parallel inner computes it
    in parallel). Keypoints are exact; the saving is the knots in between.

    Args:
        inner: Computes the keypoint Jacobians.
        interval: Spacing of the initial keypoints (>= 1).
        adaptive: Refine by bisection (see above).
        tolerance: Relative interpolation error that triggers a bisection (> 0).

    Attributes:
        last_keypoints: Knots computed in the latest call (for reporting).
    """

    def __init__(self, inner: Differentiator, interval: int = 5, adaptive: bool = False,
                 tolerance: float = 0.1) -> None:
        interval = positive_int("keypoint interval", interval)
        if not tolerance > 0.0:
            raise InputError(f"keypoint tolerance must be > 0, got {tolerance!r}")
        self.inner = inner
        self.interval = interval
        self.adaptive = adaptive
        self.tolerance = tolerance
        self.name = inner.name
        self.last_keypoints: np.ndarray = np.empty(0, dtype=int)

    def knot(self, dynamics, x, u, x_next):
        return self.inner.knot(dynamics, x, u, x_next)

    def with_inner(self, inner: Differentiator) -> KeypointDifferentiator:
        """A copy with the same keypoint settings that computes its keypoints by ``inner``."""
        out = copy.copy(self)
        out.inner = inner
        out.last_keypoints = np.empty(0, dtype=int)
        return out

    def jacobians(self, dynamics, xs, us, knots=None):
        if knots is not None:  # explicit knots are computed exactly
            return self.inner.jacobians(dynamics, xs, us, knots)
        n = us.shape[0]
        keys = sorted(set(range(0, n, self.interval)) | {n - 1})
        A = np.empty((n, dynamics.ndx, dynamics.ndx))
        B = np.empty((n, dynamics.ndx, dynamics.nu))
        known = np.zeros(n, dtype=bool)
        # Segments to check at their midpoints (adaptive); the midpoints of the first ones are
        # computed with the initial keypoints, in the same call.
        segments = ([(a, b) for a, b in itertools.pairwise(keys) if b - a > 1] if self.adaptive
                    else [])
        new = sorted(set(keys) | {(a + b) // 2 for a, b in segments})
        while new:
            An, Bn = self.inner.jacobians(dynamics, xs, us, np.array(new))
            A[new], B[new] = An, Bn
            known[new] = True
            segments = self._split(segments, A, B)
            new = sorted({(a + b) // 2 for a, b in segments})
        keys = np.flatnonzero(known)
        self.last_keypoints = keys
        for a, b in itertools.pairwise(keys):
            if b - a > 1:
                w = ((np.arange(a + 1, b) - a) / (b - a))[:, None, None]
                A[a + 1 : b] = (1 - w) * A[a] + w * A[b]
                B[a + 1 : b] = (1 - w) * B[a] + w * B[b]
        return A, B

    def _split(self, segments, A, B) -> list[tuple[int, int]]:
        """The halves (longer than one step) of the segments that fail the midpoint check."""
        out = []
        for a, b in segments:
            mid = (a + b) // 2
            w = (mid - a) / (b - a)
            error = max(_relative_error(J[mid], (1 - w) * J[a] + w * J[b], J[a], J[b])
                        for J in (A, B))
            if error > self.tolerance:
                out += [(s, e) for s, e in ((a, mid), (mid, b)) if e - s > 1]
        return out

    def __repr__(self) -> str:
        mode = f"adaptive, tolerance={self.tolerance:g}" if self.adaptive else "interval"
        return f"KeypointDifferentiator({self.inner!r}, {self.interval}, {mode})"


def _relative_error(exact: np.ndarray, interpolated: np.ndarray, *ends: np.ndarray) -> float:
    """max |exact - interpolated| relative to the largest entry of exact and the ends."""
    scale = max(np.abs(exact).max(), *(np.abs(e).max() for e in ends), 1e-12)
    return float(np.abs(exact - interpolated).max() / scale)
