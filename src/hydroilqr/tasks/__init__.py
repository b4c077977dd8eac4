"""The paper's experiments, one module each, and ``model`` (a user's own problem file),
registered by CLI name."""

from __future__ import annotations

from hydroilqr.core.errors import check_choice
from hydroilqr.tasks.base import Example
from hydroilqr.tasks.cart_pole_wall import EXAMPLE as CART_POLE_WALL
from hydroilqr.tasks.kinova_ball import EXAMPLE as KINOVA_BALL
from hydroilqr.tasks.mini_cheetah import EXAMPLE as MINI_CHEETAH
from hydroilqr.tasks.spec import EXAMPLE as MODEL_FILE

EXAMPLES: dict[str, Example] = {
    e.name: e for e in (CART_POLE_WALL, KINOVA_BALL, MINI_CHEETAH, MODEL_FILE)
}


def get_example(name: str) -> Example:
    """The registered example called ``name`` (one-line error if unknown)."""
    check_choice("example", name, EXAMPLES)
    return EXAMPLES[name]
