"""Costs of a trajectory: named terms that sum, over knots 0..N-1 (running) and at knot N.

A cost is a sum of named *terms* (in the spirit of Crocoddyl's cost models and their sum): each
term gives its value at every knot and its second-order expansion in the tangent coordinates
(dx, du), and :class:`CostSum` / :class:`TerminalCostSum` add them up. A term sees the absolute
knot index ``k`` of every state, so a target may move with time and a receding-horizon window
(``Problem(knot_offset=k0)``) prices its knots as the whole problem would. Terms that need the
plant (frame positions and orientations, :mod:`hydroilqr.frame_costs`) are bound to the dynamics.

The solver sees a cost only through its values and expansion, so any :class:`RunningCost` /
:class:`TerminalCost` works without touching the solver. The built-in quadratic costs are

    l(x, u) = e' Q e + (u - u_nom)' R (u - u_nom),   e = diff(x, x_nom)
    l_f(x)  = e' Qf e

(no 1/2, as in the paper), with ``x_nom`` constant or given per knot: :class:`StateTerm` plus
:class:`InputTerm`, summed.
"""

from __future__ import annotations

import copy
from abc import ABC, abstractmethod
from dataclasses import dataclass

import numpy as np

from hydroilqr.core.errors import InputError, as_array, as_vector, as_weight, brief, normalized
from hydroilqr.core.state import StateSpace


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


# -- terms ---------------------------------------------------------------------------------------
@dataclass(frozen=True)
class TermExpansion:
    """One term's values and derivatives; None stands for zero (a term without inputs, say).

    Shapes follow the states it was given: (n,) values, lx (n, ndx), lxx (n, ndx, ndx), lu (n, nu),
    luu (n, nu, nu), lux (n, nu, ndx) for a batch; l scalar, lx (ndx,), lxx (ndx, ndx) and no
    input parts for the single terminal state.
    """

    l: np.ndarray | float
    lx: np.ndarray | None = None
    lxx: np.ndarray | None = None
    lu: np.ndarray | None = None
    luu: np.ndarray | None = None
    lux: np.ndarray | None = None


class CostTerm(ABC):
    """A named cost term l(x_k, u_k, k), evaluated on many knots at once.

    A term is called with a batch (``xs`` (n, nx), ``us`` (n, nu), absolute ``knots`` (n,)) when
    it is part of a running cost, and with one state (``xs`` (nx,), ``us`` None, ``knots`` an int)
    at the terminal knot. Terms must be picklable: line-search trials price trajectories in worker
    processes.

    Attributes:
        name: Label, unique within a sum (results and summaries report terms by it).
        knots: Absolute knots 0..knots-1 that per-knot data (targets) cover; None = any knot.
        ndx, nu: Sizes of dx and u, or None where the term does not know them.
    """

    name: str = ""
    knots: int | None = None
    ndx: int | None = None
    nu: int | None = None

    @abstractmethod
    def values(self, xs: np.ndarray, us: np.ndarray | None, knots) -> np.ndarray:
        """Costs (n,) of a batch, or the cost (scalar) of one terminal state."""

    @abstractmethod
    def expand(self, xs: np.ndarray, us: np.ndarray | None, knots) -> TermExpansion:
        """Values and first/second derivatives in (dx, du)."""

    def describe(self) -> dict:
        """JSON-serializable summary for result metadata."""
        return {"type": type(self).__name__, "name": self.name}

    def _check_knots(self, knots) -> None:
        if self.knots is None:
            return
        if knots is None:
            raise InputError(f"cost term {self.name!r} has per-knot data but no knot was given "
                             "(bind the cost through a Problem)")
        top = int(np.max(knots))
        if top >= self.knots:
            raise InputError(f"cost term {self.name!r} is defined for knots 0..{self.knots - 1}, "
                             f"not knot {top}")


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


# -- sums ----------------------------------------------------------------------------------------
def _flatten(terms) -> tuple[CostTerm, ...]:
    out = []
    for term in terms:
        if isinstance(term, CostSum | TerminalCostSum):
            out.extend(term.terms)
        elif isinstance(term, CostTerm):
            out.append(term)
        else:
            raise InputError(f"a cost sum takes cost terms or sums, got {type(term).__name__}")
    names = [t.name for t in out]
    for name in names:
        if names.count(name) > 1:
            raise InputError(f"two cost terms are named {name!r}; give each a unique name")
    return tuple(out)


def _size(terms: tuple[CostTerm, ...], attr: str) -> int | None:
    sizes = {getattr(t, attr) for t in terms} - {None}
    if len(sizes) > 1:
        raise InputError(f"cost terms disagree on {attr}: {sorted(sizes)}")
    return sizes.pop() if sizes else None


def _accumulate(parts: list, field: str):
    """Sum of one field over term expansions (None where no term contributes)."""
    total = None
    for part in parts:
        value = getattr(part, field)
        if value is not None:
            total = value if total is None else total + value
    return total


class _Sum:
    """What running and terminal sums share: their terms, looked up by name."""

    terms: tuple[CostTerm, ...]

    def __getitem__(self, name: str) -> CostTerm:
        for term in self.terms:
            if term.name == name:
                return term
        raise KeyError(name)

    @property
    def names(self) -> tuple[str, ...]:
        """The terms' names, in order."""
        return tuple(t.name for t in self.terms)

    def describe(self) -> dict:
        return {"type": type(self).__name__, "terms": [t.describe() for t in self.terms]}


class CostSum(_Sum, RunningCost):
    """A running cost l_k = sum_i l_i(x_k, u_k, k0 + k) over named terms.

    Args:
        *terms: :class:`CostTerm` objects, or sums whose terms are taken over (so
            ``CostSum(QuadraticRunningCost(...), reach)`` adds a term to a quadratic cost).

    The knot offset ``k0`` is the absolute knot of x_0: 0 unless a :class:`~hydroilqr.Problem`
    with ``knot_offset`` binds the sum (:meth:`at_offset`).
    """

    offset: int = 0

    def __init__(self, *terms) -> None:
        self.terms = _flatten(terms)
        if not self.terms:
            raise InputError("a cost sum needs at least one term")
        self.ndx, self.nu = _size(self.terms, "ndx"), _size(self.terms, "nu")

    @property
    def horizon(self) -> int | None:
        """Knots from the offset on that every per-knot term covers (None: any number)."""
        covered = [t.knots for t in self.terms if t.knots is not None]
        return min(covered) - self.offset if covered else None

    def at_offset(self, offset: int) -> CostSum:
        """This sum with x_0 at absolute knot ``offset`` (itself if it already is)."""
        if offset == self.offset:
            return self
        bound = copy.copy(self)
        bound.offset = int(offset)
        return bound

    def _knots(self, n: int) -> np.ndarray:
        return self.offset + np.arange(n)

    def values(self, xs, us):
        knots = self._knots(xs.shape[0])
        total = self.terms[0].values(xs, us, knots)
        for term in self.terms[1:]:
            total = total + term.values(xs, us, knots)
        return total

    def expand(self, xs, us):
        n = xs.shape[0]
        knots = self._knots(n)
        parts = [term.expand(xs, us, knots) for term in self.terms]
        fields = {f: _accumulate(parts, f) for f in ("l", "lx", "lu", "lxx", "luu", "lux")}
        shapes = {"lx": (n, self.ndx), "lu": (n, self.nu), "lxx": (n, self.ndx, self.ndx),
                  "luu": (n, self.nu, self.nu), "lux": (n, self.nu, self.ndx)}
        for f, shape in shapes.items():
            if fields[f] is None:
                if None in shape:
                    raise InputError("no cost term knows the sizes of x and u; add one that does")
                fields[f] = np.zeros(shape)
        return RunningExpansion(**fields)


class TerminalCostSum(_Sum, TerminalCost):
    """A terminal cost l_f = sum_i l_i(x_N, N) over named terms (state terms only).

    Args:
        *terms: :class:`CostTerm` objects, or sums whose terms are taken over.

    The terminal knot N (for per-knot targets) is set by the :class:`~hydroilqr.Problem` that
    holds the sum (:meth:`at_knot`); None until then.
    """

    knot: int | None = None

    def __init__(self, *terms) -> None:
        self.terms = _flatten(terms)
        if not self.terms:
            raise InputError("a cost sum needs at least one term")
        self.ndx = _size(self.terms, "ndx")

    def at_knot(self, knot: int) -> TerminalCostSum:
        """This sum evaluated at absolute knot ``knot`` (itself if it already is)."""
        if knot == self.knot:
            return self
        bound = copy.copy(self)
        bound.knot = int(knot)
        return bound

    def value(self, x):
        total = self.terms[0].values(x, None, self.knot)
        for term in self.terms[1:]:
            total = total + term.values(x, None, self.knot)
        return float(total)

    def expand(self, x):
        parts = [term.expand(x, None, self.knot) for term in self.terms]
        lx, lxx = _accumulate(parts, "lx"), _accumulate(parts, "lxx")
        if lx is None:
            if self.ndx is None:
                raise InputError("no terminal cost term knows the size of dx; add one that does")
            lx, lxx = np.zeros(self.ndx), np.zeros((self.ndx, self.ndx))
        return TerminalExpansion(float(_accumulate(parts, "l")), lx, lxx)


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
