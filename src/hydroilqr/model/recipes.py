"""Systems rebuilt from their recipes, one copy per process.

pydrake objects do not pickle, so a :class:`~hydroilqr.model.dynamics.DrakeDynamics` pickles as
its *recipe* (its class, builder and config). Every process keeps the systems it has rebuilt
here, keyed by recipe, so a worker builds each system once and reuses it for every later task
(iterations, line-search trials, receding-horizon resolves).
"""

from __future__ import annotations

import pickle

#: Systems rebuilt in this process, by recipe (the pickled (class, builder, config)).
_SYSTEMS: dict[bytes, object] = {}


def register_system(recipe: bytes, dynamics: object) -> None:
    """Makes ``dynamics`` the system this process uses for ``recipe`` (if it has none yet)."""
    _SYSTEMS.setdefault(recipe, dynamics)


def system_from_recipe(recipe: bytes):
    """This process's copy of the system described by ``recipe`` (``cls(builder, config)``),
    built on first use."""
    dynamics = _SYSTEMS.get(recipe)
    if dynamics is None:
        cls, builder, config = pickle.loads(recipe)
        dynamics = cls(builder, config)
        _SYSTEMS[recipe] = dynamics
    return dynamics
