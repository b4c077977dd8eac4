"""How a Drake plant is discretized: :class:`DynamicsConfig`, its contact solvers and models."""

from __future__ import annotations

import numbers
from dataclasses import dataclass
from typing import Literal, get_args

import numpy as np

from hydroilqr.core.errors import InputError, brief, check_choice

ContactApproximation = Literal["lagged", "sap", "similar"]
ContactModel = Literal["hydroelastic", "hydroelastic_with_fallback", "point"]
CONTACT_APPROXIMATIONS: tuple[str, ...] = get_args(ContactApproximation)
CONTACT_MODELS: tuple[str, ...] = get_args(ContactModel)
#: Longest discrete step, s: contact needs many steps per second (the examples take 5-10 ms).
MAX_TIME_STEP = 1.0



@dataclass(frozen=True)
class DynamicsConfig:
    """How the plant is discretized.

    Attributes:
        time_step: Discrete step dt in seconds (> 0, at most 1).
        contact_approximation: Drake's discrete contact solver: ``lagged`` (default; convex,
            smooth in the state), ``sap`` or ``similar``.
        contact_model: ``hydroelastic`` (strict: an unsupported geometry pair is an error, not a
            silent fallback to point contact), ``hydroelastic_with_fallback`` or ``point``.
        effort_limits: Whether the plant enforces its actuators' effort limits. Drake clamps
            the actuation to them inside the step, so a problem without input bounds must use
            False (the limits are lifted on the plant; ``u_lower``/``u_upper`` still report
            the model's limits).
    """

    time_step: float
    contact_approximation: ContactApproximation = "lagged"
    contact_model: ContactModel = "hydroelastic"
    effort_limits: bool = True

    def __post_init__(self) -> None:
        if not isinstance(self.effort_limits, bool | np.bool_):
            raise InputError(
                f"effort_limits must be true or false, got {brief(self.effort_limits)}")
        if isinstance(self.time_step, bool) or not isinstance(self.time_step, numbers.Real):
            raise InputError(
                f"time_step must be a positive number of seconds, got {brief(self.time_step)}")
        if not (np.isfinite(self.time_step) and self.time_step > 0.0):
            raise InputError(
                f"time_step must be a positive number of seconds, got {self.time_step}"
            )
        if self.time_step > MAX_TIME_STEP:  # else its errors surface as a Q times dt too large
            raise InputError(f"time_step must be at most {MAX_TIME_STEP:g} s, got "
                             f"{self.time_step:g}")
        check_choice("contact approximation", self.contact_approximation, CONTACT_APPROXIMATIONS)
        check_choice("contact model", self.contact_model, CONTACT_MODELS)
