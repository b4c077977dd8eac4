"""Jacobians reused where a later call linearizes at exactly the same knots.

A receding-horizon resolve starts from the state the previous plan reached after ``shift``
steps and from that plan's inputs shifted by ``shift``: on the planning model its rollout
repeats the previous plan's knots bit for bit, so all but the last ``shift`` knots of its first
linearization are knots the previous resolve's final policy pass has just linearized.
:class:`ReuseJacobians` remembers the Jacobians of recent calls, keyed by the exact bytes of
(x_k, u_k, x_{k+1}) and the system, and hands only the other knots to its inner method. A
reused Jacobian is the one the inner method computed at the same knot, so results are identical
bit for bit to computing every knot (for any deterministic inner method: all of this package's).
"""

from __future__ import annotations

from collections import OrderedDict

import numpy as np

from hydroilqr.core.errors import positive_int
from hydroilqr.derivatives.keypoints import KeypointDifferentiator
from hydroilqr.derivatives.methods import Differentiator


class ReuseJacobians(Differentiator):
    """Remembers the Jacobians of recent knots and computes only the knots it has not seen.

    Args:
        inner: Computes the knots not remembered (e.g. a parallel differentiator).
        windows: How many trajectories' worth of knots to remember: the cache holds up to
            ``windows`` times the longest horizon seen (least recently used dropped first).

    Attributes:
        reused: Knots served from the cache so far. computed: Knots handed to ``inner``.
    """

    def __init__(self, inner: Differentiator, windows: int = 2) -> None:
        self.inner = inner
        self.name = inner.name
        self.windows = positive_int("windows", windows)
        self.reused = 0
        self.computed = 0
        self._capacity = 0
        self._entries: OrderedDict[tuple, tuple[np.ndarray, np.ndarray]] = OrderedDict()

    def knot(self, dynamics, x, u, x_next):
        return self.inner.knot(dynamics, x, u, x_next)

    def jacobians(self, dynamics, xs, us, knots=None):
        knots = np.arange(us.shape[0]) if knots is None else np.asarray(knots, dtype=int)
        self._capacity = max(self._capacity, self.windows * us.shape[0])
        system = dynamics.recipe
        keys = [(system, xs[k].tobytes(), us[k].tobytes(), xs[k + 1].tobytes()) for k in knots]
        A = np.empty((len(knots), dynamics.ndx, dynamics.ndx))
        B = np.empty((len(knots), dynamics.ndx, dynamics.nu))
        missing = []
        for i, key in enumerate(keys):
            found = self._entries.get(key)
            if found is None:
                missing.append(i)
            else:
                A[i], B[i] = found
                self._entries.move_to_end(key)
        if missing:
            A[missing], B[missing] = self.inner.jacobians(dynamics, xs, us, knots[missing])
            for i in missing:
                self._entries[keys[i]] = (A[i].copy(), B[i].copy())
        self.reused += len(knots) - len(missing)
        self.computed += len(missing)
        while len(self._entries) > self._capacity:
            self._entries.popitem(last=False)
        return A, B

    def clear(self) -> None:
        """Forgets every remembered knot (the counters stay)."""
        self._entries.clear()

    def __repr__(self) -> str:
        return f"ReuseJacobians({self.inner!r}, windows={self.windows})"


def with_reuse(differentiator: Differentiator, windows: int = 2) -> Differentiator:
    """``differentiator`` remembering exact Jacobians (:class:`ReuseJacobians`).

    Keypoints stay outermost: interpolated Jacobians are not those of their knots, so the cache
    goes around the keypoints' inner method, which computes exact ones (a copy of the keypoint
    differentiator is returned). A differentiator that already reuses is returned as it is.
    """
    if isinstance(differentiator, ReuseJacobians):
        return differentiator
    if isinstance(differentiator, KeypointDifferentiator):
        if isinstance(differentiator.inner, ReuseJacobians):
            return differentiator
        return differentiator.with_inner(ReuseJacobians(differentiator.inner, windows))
    return ReuseJacobians(differentiator, windows)


def reuse_of(differentiator: Differentiator) -> ReuseJacobians | None:
    """The :class:`ReuseJacobians` in a chain of wrappers, if any."""
    while differentiator is not None:
        if isinstance(differentiator, ReuseJacobians):
            return differentiator
        differentiator = getattr(differentiator, "inner", None)
    return None
