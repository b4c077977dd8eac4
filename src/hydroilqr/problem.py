"""The optimal control problem handed to the solver; small and immutable.

minimize_u   sum_{k=0}^{N-1} l(x_k, u_k) + l_f(x_N)
subject to   x_0 fixed,  x_{k+1} = f(x_k, u_k),  u_lower <= u_k <= u_upper
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field

import numpy as np

from hydroilqr.core.errors import InputError, as_vector, normalized, positive_int, real_array
from hydroilqr.costs.base import CostSum, RunningCost, TerminalCost, TerminalCostSum
from hydroilqr.model.dynamics import DrakeDynamics


@dataclass(frozen=True)
class Problem:
    """A trajectory optimization problem.

    Args:
        dynamics: The discrete-time system.
        x0: (nx,) initial state (quaternions are normalized).
        horizon: Number of steps N (inputs u_0..u_{N-1}, states x_0..x_N).
        running_cost: Cost of knots 0..N-1.
        terminal_cost: Cost of x_N.
        u_lower, u_upper: (nu,) input bounds; a scalar broadcasts; None takes the model's
            actuator effort limits (which may be infinite). Pass ``-np.inf``/``np.inf`` for none.
        name: Label stored with results.
        metadata: JSON-serializable data stored with results.
        knot_offset: Absolute knot index of x0 (>= 0), for receding-horizon windows: cost terms
            see knots knot_offset..knot_offset + horizon. A :class:`CostSum` /
            :class:`TerminalCostSum` is bound to it (``running_cost`` and ``terminal_cost``
            then hold bound copies); other costs index their knots from 0.
    """

    dynamics: DrakeDynamics
    x0: np.ndarray
    horizon: int
    running_cost: RunningCost
    terminal_cost: TerminalCost
    u_lower: np.ndarray | float | None = None
    u_upper: np.ndarray | float | None = None
    name: str = ""
    metadata: dict = field(default_factory=dict)
    knot_offset: int = 0

    def __post_init__(self) -> None:
        dyn = self.dynamics
        object.__setattr__(self, "horizon", positive_int("horizon", self.horizon))
        check_horizon_fits(self.horizon, dyn.state_space.nx, dyn.ndx, dyn.nu)
        x0 = normalized(dyn.state_space, "x0", as_vector("x0", self.x0, dyn.nx))
        object.__setattr__(self, "x0", x0)
        if not isinstance(self.running_cost, RunningCost):
            raise InputError("running_cost must be a hydroilqr RunningCost")
        if not isinstance(self.terminal_cost, TerminalCost):
            raise InputError("terminal_cost must be a hydroilqr TerminalCost")
        cost_nu = getattr(self.running_cost, "nu", dyn.nu)
        if cost_nu != dyn.nu:
            raise InputError(f"running cost is for {cost_nu} inputs but the system has {dyn.nu}")
        if not isinstance(self.knot_offset, int | np.integer) or self.knot_offset < 0:
            raise InputError(
                f"knot_offset must be a non-negative integer, got {self.knot_offset!r}"
            )
        object.__setattr__(self, "knot_offset", int(self.knot_offset))
        self._bind_costs()
        h = self.running_cost.horizon
        if isinstance(self.running_cost, CostSum):
            if h is not None and h < self.horizon:
                raise InputError(f"running cost is defined for {h} knots from knot "
                                 f"{self.knot_offset} but the horizon is {self.horizon}")
        elif h is not None and h != self.horizon:
            raise InputError(
                f"running cost is defined for {h} knots but the horizon is {self.horizon}"
            )
        lower = _bound("u_lower", self.u_lower, dyn.u_lower, dyn.nu)
        upper = _bound("u_upper", self.u_upper, dyn.u_upper, dyn.nu)
        if np.any(lower > upper):
            raise InputError("u_lower must not exceed u_upper")
        object.__setattr__(self, "u_lower", lower)
        object.__setattr__(self, "u_upper", upper)

    def _bind_costs(self) -> None:
        """Gives cost sums the absolute knots of this problem; checks per-knot terminal data."""
        if isinstance(self.running_cost, CostSum):
            object.__setattr__(self, "running_cost", self.running_cost.at_offset(self.knot_offset))
        if isinstance(self.terminal_cost, TerminalCostSum):
            final = self.knot_offset + self.horizon
            object.__setattr__(self, "terminal_cost", self.terminal_cost.at_knot(final))
            for term in self.terminal_cost.terms:
                if term.knots is not None and term.knots <= final:
                    raise InputError(f"terminal cost term {term.name!r} is defined for knots "
                                     f"0..{term.knots - 1}, not the final knot {final}")

    @property
    def nu(self) -> int:
        """Number of inputs."""
        return self.dynamics.nu

    @property
    def has_bounds(self) -> bool:
        """True when some input bound is finite."""
        return bool(np.any(np.isfinite(self.u_lower)) or np.any(np.isfinite(self.u_upper)))

    def cost(self, xs: np.ndarray, us: np.ndarray) -> float:
        """Total cost of a trajectory (xs (N+1, nx), us (N, nu)); +inf where it overflows."""
        # An overflow is +inf, which the solver rejects (a trial) or reports (the initial guess);
        # numpy's warning would add nothing but a multi-line message.
        with np.errstate(over="ignore", invalid="ignore"):
            return float(np.sum(self.running_cost.values(xs[:-1], us))
                         + self.terminal_cost.value(xs[-1]))

    def check_inputs(self, us) -> np.ndarray:
        """Validates an input trajectory (N, nu) and clips it to the bounds."""
        arr = real_array("initial inputs", us)
        if arr.shape != (self.horizon, self.nu):
            raise InputError(
                f"initial inputs must have shape ({self.horizon}, {self.nu}), got {arr.shape}"
            )
        if not np.all(np.isfinite(arr)):
            raise InputError("initial inputs contain NaN or inf")
        return np.clip(arr, self.u_lower, self.u_upper)

    def inputs_from(self, us: np.ndarray, time_step: float) -> np.ndarray:
        """Inputs (N', nu) given at another ``time_step``, held onto this problem's steps.

        Raises InputError if they do not last this problem's horizon. The same step passes
        them through unchanged (shape checked by :meth:`check_inputs` when solving).
        """
        us = np.asarray(us, dtype=float)
        dt = self.dynamics.time_step
        if np.isclose(time_step, dt, rtol=1e-9, atol=0.0):
            return us
        index = np.floor(np.arange(self.horizon) * dt / time_step + 1e-9).astype(int)
        if us.ndim != 2 or index[-1] >= len(us):
            raise InputError(f"{len(us) * time_step:g} s of inputs do not cover this problem's "
                             f"{self.horizon * dt:g} s")
        return us[index]

    def describe(self) -> dict:
        """JSON-serializable summary for result metadata."""
        return {
            "name": self.name,
            "horizon": self.horizon,
            "x0": self.x0.tolist(),
            "u_lower": [None if not np.isfinite(v) else float(v) for v in self.u_lower],
            "u_upper": [None if not np.isfinite(v) else float(v) for v in self.u_upper],
            "dynamics": self.dynamics.describe(),
            "running_cost": self.running_cost.describe(),
            "terminal_cost": self.terminal_cost.describe(),
            **({"metadata": self.metadata} if self.metadata else {}),
            **({"knot_offset": self.knot_offset} if self.knot_offset else {}),
        }


def solver_bytes(horizon: int, nx: int, ndx: int, nu: int) -> int:
    """About how many bytes a solve's per-knot arrays take: Jacobians, gains, cost expansions
    and value-function blocks (ndx^2 and ndx nu each, three of them), trajectories."""
    per_knot = 3 * ndx * ndx + 3 * ndx * nu + nu * nu + 2 * nx + 2 * nu
    return 8 * int(horizon) * per_knot


def _memory_bytes() -> int | None:
    try:
        return os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES")
    except (AttributeError, OSError, ValueError):  # not a POSIX system
        return None


def check_horizon_fits(horizon: int, nx: int, ndx: int, nu: int, name: str = "horizon") -> None:
    """Refuses a horizon whose arrays cannot fit in this machine's memory (before numpy fails
    with a MemoryError somewhere inside the solve).

    Raises:
        InputError: Naming the horizon, the size it needs and the memory there is.
    """
    need, have = solver_bytes(horizon, nx, ndx, nu), _memory_bytes()
    if have is not None and need > have:
        raise InputError(f"{name} {horizon} needs about {_size(need)} for the solver's "
                         f"per-knot arrays, more than this machine's {_size(have)} of memory")


def _size(count: float) -> str:
    for unit in ("bytes", "KB", "MB", "GB", "TB"):
        if count < 1000:
            return f"{count:.3g} {unit}"
        count /= 1000
    return f"{count:.3g} PB"


def _bound(name: str, value, default: np.ndarray, nu: int) -> np.ndarray:
    if value is None:
        return default.copy()
    arr = real_array(name, value)
    if arr.ndim == 0:
        arr = np.full(nu, float(arr))
    if arr.shape != (nu,):
        raise InputError(f"{name} must have shape ({nu},), got {arr.shape}")
    if np.any(np.isnan(arr)):
        raise InputError(f"{name} contains NaN")
    return arr
