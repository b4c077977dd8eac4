"""How :meth:`ILQR.solve` runs: one configuration alone, or a portfolio of them side by side.

``SolverOptions.strategy`` decides: ``portfolio`` (the default) runs the solver's options next to
the paper's algorithm and keeps the cheaper result (:mod:`hydroilqr.ilqr.portfolio`); ``single``
runs the solver's options alone, and so does a warm-started solve (``mu0`` given).
:func:`choose_strategy` is the one place that decides. It is handed the solver and imports no
solver module, so the solver, the portfolio and this module import each other in one direction
only: solver -> strategy -> portfolio.
"""

from __future__ import annotations

from collections.abc import Callable

from hydroilqr.core.result import IterationRecord, SolveResult
from hydroilqr.ilqr.portfolio import Portfolio
from hydroilqr.problem import Problem


class Single:
    """One solver's options alone: ``start``, ``iterate`` until the stop rule (or the callback)
    stops, then ``finish``.

    Args:
        solver: The :class:`~hydroilqr.ilqr.solver.ILQR` to run.
        mu0: Start regularization instead of ``options.mu_init`` (a warm start), or None.
    """

    def __init__(self, solver, mu0: float | None = None) -> None:
        self.solver = solver
        self.mu0 = mu0

    def solve(
        self,
        problem: Problem,
        us0=None,
        callback: Callable[[IterationRecord], object] | None = None,
        *,
        max_iterations: int | None = None,
        final_policy: bool | None = None,
        time_limit: float | None = None,
    ) -> SolveResult:
        """Solves ``problem`` from ``us0``; the arguments are those of :meth:`ILQR.solve`."""
        solver = self.solver
        state = solver.start(problem, us0, mu0=self.mu0, max_iterations=max_iterations,
                             time_limit=time_limit)
        while solver.iterate(state, callback) is None:
            pass
        return solver.finish(state, final_policy)


def choose_strategy(solver, mu0: float | None = None) -> Single | Portfolio:
    """What carries out ``solver.solve``: a :class:`Portfolio` of configurations on the solver's
    pool when ``solver.options.strategy`` is ``portfolio`` and no ``mu0`` is given, otherwise
    the solver alone (:class:`Single`)."""
    if solver.options.strategy == "portfolio" and mu0 is None:
        return Portfolio(solver)
    return Single(solver, mu0)
