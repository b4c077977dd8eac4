"""The quadratic costs, as sums of terms: a state term and an input term.

    l(x, u) = e' Q e + (u - u_nom)' R (u - u_nom),   e = diff(x, x_nom)
    l_f(x)  = e' Qf e

(no 1/2, as in the paper), with ``x_nom`` constant or given per knot: :class:`StateTerm` plus
:class:`InputTerm`, summed (:class:`QuadraticRunningCost`, :class:`QuadraticTerminalCost`).
"""

from __future__ import annotations

import numpy as np

from hydroilqr.core.errors import (
    InputError,
    as_array,
    as_vector,
    as_weight,
    brief,
    normalized,
    real_array,
)
from hydroilqr.core.state import StateSpace
from hydroilqr.costs.base import CostSum, CostTerm, TermExpansion, TerminalCostSum


def _nominal(space: StateSpace, x_nom, name: str) -> np.ndarray:
    arr = real_array(name, x_nom)
    if arr.ndim == 1:
        return normalized(space, name, as_vector(name, arr, space.nx))
    if arr.ndim == 2 and arr.shape[1] == space.nx:
        return normalized(space, name, as_array(name, arr, arr.shape))
    raise InputError(f"{name} must have shape ({space.nx},) or (N, {space.nx}), got {arr.shape}")


class StateTerm(CostTerm):
    """l_k = e_k' W e_k with e_k = diff(x_k, x_nom[k]) (no 1/2, as the paper's costs).

    Args:
        space: The state space (from ``dynamics.state_space``).
        W: (ndx, ndx) symmetric PSD weight (a vector is a diagonal, a scalar a multiple of I).
        x_nom: (nx,) nominal state, or (M, nx) one per absolute knot 0..M-1.
        name: Label of the term.
        weight_name: How errors name the weight (e.g. ``Q``, ``Qf``).
    """

    def __init__(self, space: StateSpace, W, x_nom, name: str = "state",
                 weight_name: str = "W") -> None:
        self.space = space
        self.name = name
        self.W = as_weight(weight_name, W, space.ndx)
        self.x_nom = _nominal(space, x_nom, "x_nom")
        self.knots = self.x_nom.shape[0] if self.x_nom.ndim == 2 else None
        self.ndx = space.ndx

    def reference(self, knots) -> np.ndarray:
        """x_nom at the given absolute knots (the constant x_nom if it is not per knot)."""
        if self.x_nom.ndim == 1:
            return self.x_nom
        self._check_knots(knots)
        return self.x_nom[knots]

    def error(self, xs: np.ndarray, knots=None) -> np.ndarray:
        """e = diff(x, x_nom) at every knot, (..., ndx)."""
        return self.space.diff(xs, self.reference(knots))

    def values(self, xs, us, knots):
        e = self.error(xs, knots)
        if e.ndim == 1:  # the terminal knot, computed as the quadratic terminal cost always was
            return e @ self.W @ e
        return np.einsum("ki,ij,kj->k", e, self.W, e)

    def expand(self, xs, us, knots):
        """d/d dx and d^2/d dx^2 of e' W e (Gauss-Newton: e's curvature dropped).

        J = d e / d dx is the identity but for a 3 x 3 block per quaternion, so 2 J' W e and
        2 J' W J are 2 W e and 2 W with those rows and columns transformed; a dense product
        would cost ndx^3 per knot for nothing.
        """
        x_ref = self.reference(knots)
        e = self.space.diff(xs, x_ref)
        We = e @ self.W
        grad = 2.0 * We
        hess = np.broadcast_to(2.0 * self.W, (*xs.shape[:-1], *self.W.shape)).copy()
        for r, J in self.space.diff_jacobian_blocks(xs, np.broadcast_to(x_ref, xs.shape)):
            block = slice(r, r + 3)
            grad[..., block] = np.einsum("...ab,...a->...b", J, grad[..., block])
            hess[..., block, :] = np.einsum("...ab,...aj->...bj", J, hess[..., block, :])
            hess[..., :, block] = hess[..., :, block] @ J
        l = We @ e if e.ndim == 1 else np.einsum("ki,ki->k", We, e)
        return TermExpansion(l, grad, hess)

    def describe(self):
        return {"type": type(self).__name__, "name": self.name,
                "W_diagonal": np.diag(self.W).tolist(),
                "x_nom": self.x_nom.tolist() if self.x_nom.ndim == 1 else "per-knot"}


class InputTerm(CostTerm):
    """l_k = (u_k - u_nom)' R (u_k - u_nom) (no 1/2); running only.

    Args:
        nu: Number of inputs.
        R: (nu, nu) symmetric PSD weight (a vector is a diagonal, a scalar a multiple of I).
        u_nom: (nu,) nominal input (default 0).
        name: Label of the term.
    """

    def __init__(self, nu: int, R, u_nom=None, name: str = "input") -> None:
        self.nu = int(nu)
        self.name = name
        self.R = as_weight("R", R, self.nu)
        self.u_nom = np.zeros(self.nu) if u_nom is None else as_vector("u_nom", u_nom, self.nu)

    def _inputs(self, us):
        if us is None:
            raise InputError(f"input cost term {self.name!r} cannot be part of a terminal cost")
        return us - self.u_nom

    def values(self, xs, us, knots):
        du = self._inputs(us)
        return np.einsum("ki,ij,kj->k", du, self.R, du)

    def expand(self, xs, us, knots):
        du = self._inputs(us)
        l = np.einsum("ki,ij,kj->k", du, self.R, du)
        luu = np.broadcast_to(2.0 * self.R, (du.shape[0], *self.R.shape)).copy()
        return TermExpansion(l, lu=2.0 * du @ self.R, luu=luu)

    def describe(self):
        return {"type": type(self).__name__, "name": self.name,
                "R_diagonal": np.diag(self.R).tolist()}


# -- the quadratic costs, as sums of terms -------------------------------------------------------
class QuadraticRunningCost(CostSum):
    """l_k = e_k' Q e_k + (u_k - u_nom)' R (u_k - u_nom) with e_k = diff(x_k, x_nom[k]).

    The sum of a :class:`StateTerm` ``"state"`` and an :class:`InputTerm` ``"input"``.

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
        state = StateTerm(space, Q, x_nom, "state", "Q")
        inputs = InputTerm(nu, R, u_nom, "input")
        super().__init__(state, inputs)
        self.space = space
        self.Q, self.x_nom = state.W, state.x_nom
        self.R, self.u_nom = inputs.R, inputs.u_nom

    def describe(self):
        return {
            "type": type(self).__name__,
            "Q_diagonal": np.diag(self.Q).tolist(),
            "R_diagonal": np.diag(self.R).tolist(),
            "x_nom": self.x_nom.tolist() if self.x_nom.ndim == 1 else "per-knot",
        }


class QuadraticTerminalCost(TerminalCostSum):
    """l_f = e' Qf e with e = diff(x_N, x_nom): one :class:`StateTerm` ``"terminal_state"``.

    Args:
        space: The state space.
        Qf: (ndx, ndx) symmetric PSD weight (a vector is a diagonal).
        x_nom: (nx,) nominal final state.
    """

    def __init__(self, space: StateSpace, Qf, x_nom) -> None:
        as_vector("terminal x_nom", x_nom, space.nx)  # its own message; normalized by the term
        state = StateTerm(space, Qf, x_nom, "terminal_state", "Qf")
        super().__init__(state)
        self.space = space
        self.Qf, self.x_nom = state.W, state.x_nom

    def describe(self):
        return {
            "type": type(self).__name__,
            "Qf_diagonal": np.diag(self.Qf).tolist(),
            "x_nom": self.x_nom.tolist(),
        }
