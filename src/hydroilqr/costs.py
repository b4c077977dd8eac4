"""Costs of a trajectory: a running cost over knots 0..N-1 and a terminal cost at knot N.

The solver sees a cost only through its values and its second-order expansion in the tangent
coordinates (dx, du), so any cost implementing :class:`RunningCost` / :class:`TerminalCost` works
without touching the solver. The built-in quadratic costs are

    l(x, u) = e' Q e + (u - u_nom)' R (u - u_nom),   e = diff(x, x_nom)
    l_f(x)  = e' Qf e

(no 1/2, as in the paper), with ``x_nom`` constant or given per knot.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass

import numpy as np

from .errors import InputError, as_array, as_vector, as_weight, brief, normalized
from .state import StateSpace


@dataclass(frozen=True)
class RunningExpansion:
    """Running-cost values and derivatives along a trajectory of N knots.

    Attributes:
        l: (N,) values. lx: (N, ndx). lu: (N, nu). lxx: (N, ndx, ndx). luu: (N, nu, nu).
        lux: (N, nu, ndx).
    """

    l: np.ndarray
    lx: np.ndarray
    lu: np.ndarray
    lxx: np.ndarray
    luu: np.ndarray
    lux: np.ndarray


@dataclass(frozen=True)
class TerminalExpansion:
    """Terminal-cost value and derivatives: l (float), lx (ndx,), lxx (ndx, ndx)."""

    l: float
    lx: np.ndarray
    lxx: np.ndarray


class RunningCost(ABC):
    """A cost summed over knots k = 0..N-1."""

    horizon: int | None = None  # number of knots the cost is defined for; None = any

    @abstractmethod
    def values(self, xs: np.ndarray, us: np.ndarray) -> np.ndarray:
        """(N,) costs of states ``xs`` (N, nx) and inputs ``us`` (N, nu)."""

    @abstractmethod
    def expand(self, xs: np.ndarray, us: np.ndarray) -> RunningExpansion:
        """Values and first/second derivatives in (dx, du) at every knot."""

    def describe(self) -> dict:
        """JSON-serializable summary for result metadata."""
        return {"type": type(self).__name__}


class TerminalCost(ABC):
    """A cost on the final state x_N."""

    @abstractmethod
    def value(self, x: np.ndarray) -> float:
        """Cost of the final state ``x`` (nx,)."""

    @abstractmethod
    def expand(self, x: np.ndarray) -> TerminalExpansion:
        """Value and first/second derivatives in dx."""

    def describe(self) -> dict:
        """JSON-serializable summary for result metadata."""
        return {"type": type(self).__name__}


def _nominal(space: StateSpace, x_nom, name: str) -> np.ndarray:
    try:
        arr = np.asarray(x_nom, dtype=float)
    except (TypeError, ValueError) as exc:
        raise InputError(f"{name} must be numeric, got {brief(x_nom)}") from exc
    if arr.ndim == 1:
        return normalized(space, name, as_vector(name, arr, space.nx))
    if arr.ndim == 2 and arr.shape[1] == space.nx:
        return normalized(space, name, as_array(name, arr, arr.shape))
    raise InputError(f"{name} must have shape ({space.nx},) or (N, {space.nx}), got {arr.shape}")


class _TrackingError:
    """e = diff(x, x_nom) and its Jacobian, shared by the running and terminal costs."""

    def __init__(self, space: StateSpace, x_nom: np.ndarray) -> None:
        self.space = space
        self.x_nom = x_nom

    def error(self, xs: np.ndarray) -> np.ndarray:
        return self.space.diff(xs, self.x_nom)

    def expand(self, xs: np.ndarray, W: np.ndarray
               ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """e, e' W, and d/d dx and d^2/d dx^2 of e' W e (Gauss-Newton: e's curvature dropped).

        J = d e / d dx is the identity but for a 3 x 3 block per quaternion, so 2 J' W e and
        2 J' W J are 2 W e and 2 W with those rows and columns transformed; a dense product
        would cost ndx^3 per knot for nothing.
        """
        e = self.error(xs)
        We = e @ W
        grad = 2.0 * We
        hess = np.broadcast_to(2.0 * W, (*xs.shape[:-1], *W.shape)).copy()
        for r, J in self.space.diff_jacobian_blocks(xs, np.broadcast_to(self.x_nom, xs.shape)):
            block = slice(r, r + 3)
            grad[..., block] = np.einsum("...ab,...a->...b", J, grad[..., block])
            hess[..., block, :] = np.einsum("...ab,...aj->...bj", J, hess[..., block, :])
            hess[..., :, block] = hess[..., :, block] @ J
        return e, We, grad, hess


class QuadraticRunningCost(RunningCost):
    """l_k = e_k' Q e_k + (u_k - u_nom)' R (u_k - u_nom) with e_k = diff(x_k, x_nom[k]).

    Args:
        space: The state space (from ``dynamics.state_space``).
        nu: Number of inputs.
        Q: (ndx, ndx) symmetric PSD state weight (a vector is a diagonal).
        R: (nu, nu) symmetric PSD input weight (a vector is a diagonal, a scalar a multiple of I).
        x_nom: (nx,) nominal state, or (N, nx) one per knot.
        u_nom: (nu,) nominal input (default 0).
    """

    def __init__(self, space: StateSpace, nu: int, Q, R, x_nom, u_nom=None) -> None:
        # The cap keeps a typo from allocating an (nu, nu) weight of gigabytes.
        if isinstance(nu, bool) or not isinstance(nu, int | np.integer) or not 0 <= nu <= 10_000:
            raise InputError(f"nu must be an integer in [0, 10000], got {brief(nu)}")
        self.space = space
        self.nu = int(nu)
        self.Q = as_weight("Q", Q, space.ndx)
        self.R = as_weight("R", R, self.nu)
        self.x_nom = _nominal(space, x_nom, "x_nom")
        self.horizon = self.x_nom.shape[0] if self.x_nom.ndim == 2 else None
        self.u_nom = np.zeros(nu) if u_nom is None else as_vector("u_nom", u_nom, nu)
        self._err = _TrackingError(space, self.x_nom)

    def values(self, xs, us):
        e = self._err.error(xs)
        du = us - self.u_nom
        return np.einsum("ki,ij,kj->k", e, self.Q, e) + np.einsum("ki,ij,kj->k", du, self.R, du)

    def expand(self, xs, us):
        n = xs.shape[0]
        e, Qe, lx, lxx = self._err.expand(xs, self.Q)
        du = us - self.u_nom
        l = np.einsum("ki,ki->k", Qe, e) + np.einsum("ki,ij,kj->k", du, self.R, du)
        lu = 2.0 * du @ self.R
        luu = np.broadcast_to(2.0 * self.R, (n, *self.R.shape)).copy()
        lux = np.zeros((n, self.nu, self.space.ndx))
        return RunningExpansion(l, lx, lu, lxx, luu, lux)

    def describe(self):
        return {
            "type": type(self).__name__,
            "Q_diagonal": np.diag(self.Q).tolist(),
            "R_diagonal": np.diag(self.R).tolist(),
            "x_nom": self.x_nom.tolist() if self.x_nom.ndim == 1 else "per-knot",
        }


class QuadraticTerminalCost(TerminalCost):
    """l_f = e' Qf e with e = diff(x_N, x_nom).

    Args:
        space: The state space.
        Qf: (ndx, ndx) symmetric PSD weight (a vector is a diagonal).
        x_nom: (nx,) nominal final state.
    """

    def __init__(self, space: StateSpace, Qf, x_nom) -> None:
        self.space = space
        self.Qf = as_weight("Qf", Qf, space.ndx)
        self.x_nom = normalized(space, "terminal x_nom",
                                as_vector("terminal x_nom", x_nom, space.nx))
        self._err = _TrackingError(space, self.x_nom)

    def value(self, x):
        e = self._err.error(x)
        return float(e @ self.Qf @ e)

    def expand(self, x):
        e, Qe, lx, lxx = self._err.expand(x, self.Qf)
        return TerminalExpansion(float(Qe @ e), lx, lxx)

    def describe(self):
        return {
            "type": type(self).__name__,
            "Qf_diagonal": np.diag(self.Qf).tolist(),
            "x_nom": self.x_nom.tolist(),
        }
