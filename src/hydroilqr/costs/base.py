"""Costs of a trajectory: named terms that sum, over knots 0..N-1 (running) and at knot N.

A cost is a sum of named *terms* (in the spirit of Crocoddyl's cost models and their sum): each
term gives its value at every knot and its second-order expansion in the tangent coordinates
(dx, du), and :class:`CostSum` / :class:`TerminalCostSum` add them up. A term sees the absolute
knot index ``k`` of every state, so a target may move with time and a receding-horizon window
(``Problem(knot_offset=k0)``) prices its knots as the whole problem would. Terms that need the
plant (frame positions and orientations, :mod:`hydroilqr.costs.frame`) are bound to the dynamics.

The solver sees a cost only through its values and expansion, so any :class:`RunningCost` /
:class:`TerminalCost` works without touching the solver. The built-in quadratic costs are in
:mod:`hydroilqr.costs.quadratic`.
"""

from __future__ import annotations

import copy
from abc import ABC, abstractmethod
from dataclasses import dataclass

import numpy as np

from hydroilqr.core.errors import InputError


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
