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

from abc import ABC, abstractmethod
from typing import TYPE_CHECKING, Literal, get_args

import numpy as np

from hydroilqr.core.errors import check_choice, positive_int

if TYPE_CHECKING:
    from hydroilqr.model.dynamics import DrakeDynamics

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
    run where the two cost about the same. The rule is applied to each system it is handed, so
    one solver reused on another system chooses for that system (issue 24, bug 9); the same
    size always gets the same method object, which is what workers are shipped.

    Attributes:
        chosen: The differentiator chosen for the latest system (None before the first call).
            Setting it pins that method for every later system (a resumed receding-horizon
            run keeps the method its checkpoint names).
    """

    name = "auto"

    def __init__(self, autodiff_from: int = AUTODIFF_FROM_PARTIALS) -> None:
        self.autodiff_from = positive_int("autodiff_from", autodiff_from)
        self._latest: Differentiator | None = None
        self._pinned: Differentiator | None = None
        self._methods: dict[bool, Differentiator] = {}

    @property
    def chosen(self) -> Differentiator | None:
        return self._latest

    @chosen.setter
    def chosen(self, method: Differentiator | None) -> None:
        self._pinned = self._latest = method

    def choose(self, dynamics, xs=None, us=None) -> Differentiator:
        """The method for ``dynamics``, by its size (the trajectory is unused)."""
        del xs, us
        if self._pinned is not None:
            return self._pinned
        autodiff = dynamics.state_space.ndx + dynamics.nu >= self.autodiff_from
        if autodiff not in self._methods:
            self._methods[autodiff] = AutodiffJacobian() if autodiff else ForwardDifference()
        self._latest = self._methods[autodiff]
        return self._latest

    def knot(self, dynamics, x, u, x_next):
        return self.choose(dynamics).knot(dynamics, x, u, x_next)

    def jacobians(self, dynamics, xs, us, knots=None):
        return self.choose(dynamics).jacobians(dynamics, xs, us, knots)

    def __repr__(self) -> str:
        return f"AutoSelect(chosen={self.chosen!r})"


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
