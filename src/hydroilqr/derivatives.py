"""Jacobians of the discrete dynamics in tangent coordinates, by a pluggable method.

For a knot (x_k, u_k) with x_{k+1} = f(x_k, u_k):

    A_k = d diff(f(x_k (+) dx, u_k), x_{k+1}) / d dx      (ndx, ndx)
    B_k = d diff(f(x_k, u_k + du), x_{k+1}) / d du         (ndx, nu)

Methods, chosen by name (:data:`DERIVATIVE_METHODS`):

- ``autodiff``: Drake's AutoDiffXd, exact; one autodiff step per knot (ndx + nu partials).
- ``forward``: one-sided differences, ndx + nu double steps per knot; reuses x_{k+1} from the
  rollout. O(h) truncation error, poor in stiff contact.
- ``central``: two-sided differences, 2 (ndx + nu) double steps per knot; O(h^2) error.
- ``auto``: ``forward`` for systems with fewer than :data:`AUTODIFF_FROM_PARTIALS` partials
  (ndx + nu), ``autodiff`` from there on: a fixed rule, so a run repeats bit for bit whatever the
  machine's load (``benchmarks/bench_auto_rule.py`` measures both on the suite's systems).
"""

from __future__ import annotations

import copy
import itertools
from abc import ABC, abstractmethod
from typing import TYPE_CHECKING, Literal, get_args

import numpy as np

from .errors import InputError, check_choice, positive_int

if TYPE_CHECKING:
    from .dynamics import DrakeDynamics

DerivativeMethod = Literal["auto", "autodiff", "forward", "central"]
DERIVATIVE_METHODS: tuple[str, ...] = get_args(DerivativeMethod)


class Differentiator(ABC):
    """Computes the per-knot Jacobians (A_k, B_k) of a :class:`DrakeDynamics`."""

    name: str = ""

    @abstractmethod
    def knot(
        self, dynamics: DrakeDynamics, x: np.ndarray, u: np.ndarray, x_next: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """(A, B) at one knot; ``x_next`` is f(x, u) as the rollout computed it."""

    def jacobians(
        self,
        dynamics: DrakeDynamics,
        xs: np.ndarray,
        us: np.ndarray,
        knots: np.ndarray | None = None,
    ) -> tuple[np.ndarray, np.ndarray]:
        """Jacobians along a trajectory.

        Args:
            dynamics: The system.
            xs: (N+1, nx) states of a rollout of ``us`` (xs[k+1] = f(xs[k], us[k])).
            us: (N, nu) inputs.
            knots: Indices in [0, N) to compute; all knots when None.

        Returns:
            A: (len(knots), ndx, ndx) and B: (len(knots), ndx, nu).
        """
        knots = np.arange(us.shape[0]) if knots is None else np.asarray(knots, dtype=int)
        A = np.empty((len(knots), dynamics.ndx, dynamics.ndx))
        B = np.empty((len(knots), dynamics.ndx, dynamics.nu))
        for i, k in enumerate(knots):
            A[i], B[i] = self.knot(dynamics, xs[k], us[k], xs[k + 1])
        return A, B

    def __repr__(self) -> str:
        return f"{type(self).__name__}()"


class AutodiffJacobian(Differentiator):
    """Exact Jacobians from Drake's AutoDiffXd plant."""

    name = "autodiff"

    def knot(self, dynamics, x, u, x_next):
        del x_next  # autodiff recomputes the value alongside the gradient
        raw, gradient = dynamics.step_autodiff(x, u)
        ndx = dynamics.ndx
        if not dynamics.state_space.is_euclidean:
            gradient = dynamics.state_space.tangent_projection(raw) @ gradient
        return gradient[:, :ndx], gradient[:, ndx:]


class _FiniteDifference(Differentiator):
    """Shared perturbation logic; ``relative_step`` scales with the size of each coordinate."""

    def __init__(self, relative_step: float) -> None:
        if not relative_step > 0.0:
            raise ValueError("relative_step must be positive")
        self.relative_step = relative_step

    def _steps(self, dynamics, x, u) -> tuple[np.ndarray, np.ndarray]:
        space = dynamics.state_space
        # Rotation-vector coordinates of quaternions sit at 0: unit scale for them.
        scale_x = np.ones(space.ndx)
        x_idx, dx_idx = space.euclidean_indices()
        scale_x[dx_idx] = np.maximum(1.0, np.abs(x[x_idx]))
        scale_u = np.maximum(1.0, np.abs(u))
        return self.relative_step * scale_x, self.relative_step * scale_u

    central: bool = False

    def knot(self, dynamics, x, u, x_next):
        space = dynamics.state_space
        hx, hu = self._steps(dynamics, x, u)
        ndx = space.ndx
        h = np.concatenate([hx, hu])
        euclidean = space.is_euclidean
        jac = np.empty((ndx, ndx + dynamics.nu))

        def shifted(col: int, step: float) -> np.ndarray:
            """diff(f(x (+) step e_col or u + step e_col), x_next)."""
            if col < ndx:
                if euclidean:
                    xp = x.copy()
                    xp[col] += step
                else:
                    dx = np.zeros(ndx)
                    dx[col] = step
                    xp = space.integrate(x, dx)
                up = u
            else:
                xp, up = x, u.copy()
                up[col - ndx] += step
            nxt = dynamics.step(xp, up)
            return nxt - x_next if euclidean else space.diff(nxt, x_next)

        for col in range(ndx + dynamics.nu):
            plus = shifted(col, h[col])
            if self.central:
                jac[:, col] = (plus - shifted(col, -h[col])) / (2.0 * h[col])
            else:
                jac[:, col] = plus / h[col]
        return jac[:, :ndx], jac[:, ndx:]

    def __repr__(self) -> str:
        return f"{type(self).__name__}(relative_step={self.relative_step:g})"


class ForwardDifference(_FiniteDifference):
    """One-sided differences around the rollout's own next state."""

    name = "forward"
    central = False

    def __init__(self, relative_step: float = 1e-7) -> None:
        super().__init__(relative_step)


class CentralDifference(_FiniteDifference):
    """Two-sided differences: second-order accurate, twice the steps of forward differences."""

    name = "central"
    central = True

    def __init__(self, relative_step: float = 1e-6) -> None:
        super().__init__(relative_step)


#: ``auto`` uses autodiff from this many partials (ndx + nu) on. Measured in contact
#: (``benchmarks/bench_auto_rule.py``, Drake 1.51 / 1.58, quiet machine): forward differences
#: 1.5x / 1.9x faster on the cart-pole (5), autodiff 1.2x / 1.2x on the pusher (12), 3.8x /
#: 3.4x on the arm + ball (33), 4.2x / 4.6x on the quadruped (48).
AUTODIFF_FROM_PARTIALS = 10


class AutoSelect(Differentiator):
    """``forward`` below ``autodiff_from`` partials (ndx + nu), ``autodiff`` from there on.

    A rule on the system's size rather than a timing: an earlier version timed both methods on
    the first trajectory and, on a loaded machine, chose (and so ended) differently from run to
    run where the two cost about the same. The choice is made once, by the first call, and
    kept, so every later call (and every worker it is shipped to) uses the same method.

    Attributes:
        chosen: The chosen differentiator (None until the first call).
    """

    name = "auto"

    def __init__(self, autodiff_from: int = AUTODIFF_FROM_PARTIALS) -> None:
        self.autodiff_from = positive_int("autodiff_from", autodiff_from)
        self.chosen: Differentiator | None = None

    def choose(self, dynamics, xs=None, us=None) -> Differentiator:
        """The method for ``dynamics`` (decided on the first call; the trajectory is unused)."""
        del xs, us
        if self.chosen is None:
            partials = dynamics.state_space.ndx + dynamics.nu
            self.chosen = (AutodiffJacobian() if partials >= self.autodiff_from
                           else ForwardDifference())
        return self.chosen

    def knot(self, dynamics, x, u, x_next):
        return self.choose(dynamics).knot(dynamics, x, u, x_next)

    def jacobians(self, dynamics, xs, us, knots=None):
        return self.choose(dynamics).jacobians(dynamics, xs, us, knots)

    def __repr__(self) -> str:
        return f"AutoSelect(chosen={self.chosen!r})"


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


def make_differentiator(method: str) -> Differentiator:
    """The :class:`Differentiator` for a method name in :data:`DERIVATIVE_METHODS`."""
    check_choice("derivative method", method, DERIVATIVE_METHODS)
    return {
        "auto": AutoSelect,
        "autodiff": AutodiffJacobian,
        "forward": ForwardDifference,
        "central": CentralDifference,
    }[method]()


def innermost(differentiator: Differentiator) -> Differentiator:
    """The method at the bottom of a chain of wrappers (parallel, keypoints)."""
    while hasattr(differentiator, "inner"):
        differentiator = differentiator.inner
    return differentiator


def method_name(differentiator: Differentiator) -> str:
    """Name of the Jacobian method in use; for ``auto``, what it chose (``"forward (auto)"``)."""
    base = innermost(differentiator)
    chosen = getattr(base, "chosen", None)
    return f"{chosen.name} (auto)" if chosen is not None else base.name
