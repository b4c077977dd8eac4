"""Jacobians reused where a later call linearizes at exactly the same knots.

A receding-horizon resolve starts from the state the previous plan reached after ``shift``
steps and from that plan's inputs shifted by ``shift``: on the planning model its rollout
repeats the previous plan's knots bit for bit, so all but the last ``shift`` knots of its first
linearization are knots the previous resolve's final policy pass has just linearized.
:class:`ReuseJacobians` remembers the Jacobians of recent calls, keyed by the exact bytes of
(x_k, u_k, x_{k+1}) and the system, and hands only the other knots to its inner method. A
reused Jacobian is the one the inner method computed at the same knot, so results are identical
bit for bit to computing every knot (for any deterministic inner method: all of this package's).

The same holds for the steps themselves: :class:`KnownSteps` remembers a plan's steps
x_{k+1} = f(x_k, u_k), keyed by the exact bytes of (x_k, u_k), and a rollout through it
simulates only the steps it has not seen (a resolve's first rollout: its last ``shift`` steps).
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


class KnownSteps:
    """The steps of one trajectory on one system, for a later rollout that repeats some of them.

    Drake's discrete step is a function of the state and input alone, so a step from the same
    bits of (x_k, u_k) on the same system gives the same bits of x_{k+1}: :meth:`rollout` takes
    such steps from here and simulates the others, with the same result as
    :meth:`DrakeDynamics.rollout <hydroilqr.model.dynamics.DrakeDynamics.rollout>`.

    Args:
        dynamics: The system ``xs`` was simulated on.
        xs: (N+1, nx) states with xs[k+1] = dynamics.step(xs[k], us[k]) (a rollout or a solve's
            trajectory). us: (N, nu) inputs.

    Attributes:
        reused: Steps taken from here so far. simulated: Steps simulated by :meth:`rollout`.
    """

    def __init__(self, dynamics, xs: np.ndarray, us: np.ndarray) -> None:
        self.recipe = dynamics.recipe
        self._next = {(xs[k].tobytes(), us[k].tobytes()): xs[k + 1].copy()
                      for k in range(us.shape[0])}
        self.reused = 0
        self.simulated = 0

    def rollout(self, dynamics, x0, us: np.ndarray) -> np.ndarray:
        """``dynamics.rollout(x0, us)``, (N+1, nx), taking the steps remembered here."""
        if dynamics.recipe != self.recipe:
            return dynamics.rollout(x0, us)

        def step(x, u):
            found = self._next.get((x.tobytes(), u.tobytes()))
            if found is None:
                self.simulated += 1
                return dynamics.step(x, u)
            self.reused += 1
            return found

        return dynamics.rollout(x0, us, step=step)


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
