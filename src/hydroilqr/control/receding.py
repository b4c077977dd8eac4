"""Receding-horizon optimization: solve a window, execute its first steps, shift, warm start.

For resolve r = 0..R-1 the window starts at knot k0 = r * shift from the state reached so far:

    1. problem = make_problem(k0, x_start)            (the target may move with k0)
    2. solve it from the warm start (the previous window's inputs shifted by ``shift``, the last
       input repeated), at most ``max_iterations`` iterations
    3. execute the first ``shift`` steps of the solution: they join the stitched trajectory and
       x_start becomes the state after them

Every resolve starts its regularization at ``regularization`` (0 by default: a warm start is
close to optimal, so it takes undamped Newton steps as in the paper; the solver still raises mu
after a rejected step). ``None`` carries the previous resolve's final mu instead.

With the planning model as the executed model, step 3 is exactly the plan's first ``shift``
states. Given a separate ``plant`` (e.g. the same scene at 1 ms), step 3 instead runs the plan's
policy u = clip(u_bar_k - K_k diff(x(t), x_bar_k)) as a controller at the plant's rate (the
state read at every plant step between knots k and k + 1; ``feedback="knot"`` reads it at the
knots only and holds u_k in between), and the next window starts from the state the plant
reached: model predictive control in the loop against a different simulator.
With ``shrinking`` the windows share one final knot instead (resolve r plans the remaining
window - r * shift steps, warm-started from the rest of the previous plan): shrinking-horizon
MPC for a task with a fixed end time, such as replanning a Kinova plan while it is executed.
A :class:`Push` adds a velocity change to the executed state at one knot (a shove the planner
does not know about; the next window starts from its effect), on ``plant`` or, without one, on
the planning model running the plan's policy.

After every resolve the driver can write a checkpoint; a run resumed from it computes
exactly the same trajectory as an uninterrupted one (the checkpoint stores the warm start and the
state bit for bit, and the derivative method ``auto`` chose). A checkpoint is replaced whole or
not at all (:func:`~hydroilqr.io.write_files_atomically`): a run killed while writing one
resumes from the last complete checkpoint. A checkpoint written before the config or the run's
identity (e.g. the solver options) gained a field resumes with that field's default (a
:class:`~hydroilqr.errors.HydroIlqrWarning` names the fields); one whose stored values differ
from this run's is refused.
"""

from __future__ import annotations

import json
import warnings
from collections.abc import Callable
from dataclasses import asdict, dataclass, fields, replace
from pathlib import Path

import numpy as np

from hydroilqr.core.errors import HydroIlqrWarning, InputError, check_choice, positive_int
from hydroilqr.core.result import SolveResult
from hydroilqr.derivatives.methods import AutoSelect, innermost, make_differentiator, method_name
from hydroilqr.ilqr.solver import ILQR
from hydroilqr.model.dynamics import DrakeDynamics
from hydroilqr.problem import Problem
from hydroilqr.storage.atomic import recover, write_files_atomically
from hydroilqr.storage.bundles import bundle_files, json_bytes, read_bundle

CHECKPOINT_NPZ = "checkpoint.npz"
CHECKPOINT_JSON = "checkpoint.json"
#: How often an executed plant's controller reads its state (see :class:`RecedingHorizon`).
FEEDBACK_RATES = ("knot", "step")


@dataclass(frozen=True)
class RecedingHorizonConfig:
    """Window settings.

    Attributes:
        window: Steps N per window (>= 1).
        shift: Steps executed per resolve, 1 <= shift <= window.
        resolves: Number of windows solved (>= 1).
        max_iterations: Iteration cap of each resolve (>= 1). The paper's runs took 5-6; more
            iterations per window measured a *higher* cost of the executed trajectory
            (0.33 with 8 vs 0.17 with 5 over ten Mini Cheetah windows).
        regularization: mu at the start of every resolve (>= 0), or None to carry the previous
            resolve's final mu.
        shrinking: Every window ends at knot ``window`` (see the module docstring); needs
            ``(resolves - 1) * shift < window``.
        first_max_iterations: Iteration cap of resolve 0, which starts from the initial guess
            rather than a warm start (None: ``max_iterations``).
    """

    window: int = 40
    shift: int = 4
    resolves: int = 100
    max_iterations: int = 5
    regularization: float | None = 0.0
    shrinking: bool = False
    first_max_iterations: int | None = None

    def __post_init__(self) -> None:
        for name in ("window", "shift", "resolves", "max_iterations", "first_max_iterations"):
            value = getattr(self, name)
            if name == "first_max_iterations" and value is None:
                continue
            object.__setattr__(self, name, positive_int(name, value))
        if self.regularization is not None and not (
            np.isfinite(self.regularization) and self.regularization >= 0
        ):
            raise InputError(f"regularization must be >= 0, got {self.regularization!r}")
        if self.shift > self.window:
            raise InputError(f"shift ({self.shift}) must not exceed the window ({self.window})")
        if self.shrinking and (self.resolves - 1) * self.shift >= self.window:
            raise InputError(f"{self.resolves} shrinking windows shifted by {self.shift} do not "
                             f"fit in {self.window} steps")

    def iterations(self, resolve: int) -> int:
        """Iteration cap of ``resolve``."""
        if resolve == 0 and self.first_max_iterations is not None:
            return self.first_max_iterations
        return self.max_iterations

    def horizon(self, resolve: int) -> int:
        """Steps planned by ``resolve``."""
        return self.window - resolve * self.shift if self.shrinking else self.window

    def executed(self, resolve: int) -> int:
        """Steps executed after ``resolve`` (the last shrinking window executes all it has)."""
        last = self.shrinking and resolve == self.resolves - 1
        return self.horizon(resolve) if last else min(self.shift, self.horizon(resolve))


@dataclass(frozen=True)
class ResolveStats:
    """One resolve: its iterations, final cost, status and timings."""

    resolve: int
    iterations: int
    cost: float
    initial_cost: float
    status: str
    solve_time: float
    time_derivatives: float
    time_backward: float
    time_forward: float


STATS_FIELDS = tuple(f.name for f in fields(ResolveStats))


@dataclass(frozen=True)
class Push:
    """A disturbance of the executed system: ``delta_v`` added to v at time ``time``.

    Attributes:
        time: Seconds from the start (>= 0); it acts at the nearest planning knot, before that
            knot's input is computed.
        delta_v: (nv,) change of the generalized velocities (e.g. a floating base's world-frame
            linear velocity).
    """

    time: float
    delta_v: tuple[float, ...]

    def __post_init__(self) -> None:
        if not (np.isfinite(self.time) and self.time >= 0):
            raise InputError(f"the push time must be finite and >= 0 s, got {self.time!r}")
        if not np.all(np.isfinite(self.delta_v)):
            raise InputError(f"the push velocity must be finite, got {self.delta_v!r}")

    def knot(self, time_step: float) -> int:
        """The planning knot the push acts at."""
        return round(self.time / time_step)


@dataclass(frozen=True)
class RecedingHorizonResult:
    """The stitched trajectory.

    Attributes:
        xs: (R * shift + 1, nx) executed states (window + 1 if shrinking). us: (len(xs) - 1, nu)
            executed inputs.
        gains: (len(us), nu, ndx) feedback gains of the executed steps (paper sign).
        stats: One :class:`ResolveStats` per resolve.
        iteration_times: Seconds of every iteration of every resolve (for box plots).
        derivative_method: The Jacobian method used.
        time_step: dt in s.
    """

    xs: np.ndarray
    us: np.ndarray
    gains: np.ndarray
    stats: tuple[ResolveStats, ...]
    iteration_times: np.ndarray
    derivative_method: str
    time_step: float

    @property
    def wall_time(self) -> float:
        """Total solver seconds over all resolves."""
        return float(sum(s.solve_time for s in self.stats))


class RecedingHorizon:
    """Drives :class:`~hydroilqr.solver.ILQR` in receding horizon (see module docstring).

    Args:
        solver: The solver (its worker pool, if any, is reused by every resolve).
        make_problem: ``make_problem(k0, x_start)`` -> the window's :class:`Problem` with horizon
            ``config.horizon(r)`` starting at absolute knot ``k0`` from ``x_start``.
        config: Window settings.
        plant: The executed system, if not the planning model: same state layout, a time step
            that divides the planning step (see module docstring).
        push: A disturbance of the executed system, if any.
        feedback: How often the executed plant's controller reads its state: ``step`` (at
            every plant step, against the knot's reference: a controller running at the
            plant's rate, as ``playback --controller ilqr`` does) or ``knot`` (at the planning
            knots, the command held over the plant steps in between; what runs before this
            option existed did).
    """

    def __init__(self, solver: ILQR, make_problem: Callable[[int, np.ndarray], Problem],
                 config: RecedingHorizonConfig, plant: DrakeDynamics | None = None,
                 push: Push | None = None, feedback: str = "step") -> None:
        check_choice("feedback", feedback, FEEDBACK_RATES)
        if solver.options.strategy != "single":
            # Each resolve is warm-started from the last: one solver, not a portfolio.
            solver = solver.with_options(replace(solver.options, strategy="single"))
        self.solver = solver
        self.make_problem = make_problem
        self.config = config
        self.plant = plant
        self.push = push
        self.feedback = feedback

    def run(
        self,
        x0: np.ndarray,
        us0: np.ndarray,
        checkpoint_dir: str | Path | None = None,
        resume: bool = False,
        on_resolve: Callable[[ResolveStats], None] | None = None,
        identity: dict | None = None,
        identity_defaults: dict | None = None,
    ) -> RecedingHorizonResult:
        """Runs all resolves (or the remaining ones when resuming).

        Args:
            x0: (nx,) start state. us0: (window, nu) initial guess of the first window.
            checkpoint_dir: Where to write a checkpoint after every resolve (None: no
                checkpoints).
            resume: Continue from the checkpoint in ``checkpoint_dir``.
            on_resolve: Called after each resolve (e.g. to advance a progress bar).
            identity: JSON-able description of the run (problem parameters); a resume refuses
                a checkpoint written by a run with a different identity or config.
            identity_defaults: What each (nested) key of ``identity`` meant in runs whose
                checkpoints predate it; a resume fills a key the checkpoint lacks from here
                (warning once), and refuses the checkpoint if a lacking key has no entry.
        """
        cfg = self.config
        meta = _meta(cfg, identity, identity_defaults, self.push)
        state = _State.start(np.asarray(x0, dtype=float), np.asarray(us0, dtype=float))
        if resume:
            if checkpoint_dir is None:
                raise InputError("--resume needs the output directory of the interrupted run")
            state = _State.load(Path(checkpoint_dir), meta)
            self._restore_method(state.method)
        for r in range(state.next_resolve, cfg.resolves):
            k0 = r * cfg.shift
            problem = self.make_problem(k0, state.x)
            if problem.horizon != cfg.horizon(r):
                raise InputError(f"make_problem gave horizon {problem.horizon}, not "
                                 f"{cfg.horizon(r)}")
            if self.plant is not None:
                _substeps(self.plant, problem.dynamics.time_step)  # fail before solving
            mu0 = state.mu if cfg.regularization is None else cfg.regularization
            result = self.solver.solve(problem, state.guess, mu0=mu0,
                                       max_iterations=cfg.iterations(r))
            steps = cfg.executed(r)
            kick = self._kick(k0, steps, result.time_step)
            plant = self.plant if self.plant is not None or kick is None else problem.dynamics
            executed = None if plant is None else execute(plant, result, steps, kick,
                                                          self.feedback)
            state.advance(r, result, cfg, self.solver.differentiator, executed)
            if checkpoint_dir is not None:
                state.save(Path(checkpoint_dir), meta)
            if on_resolve is not None:
                on_resolve(state.stats[-1])
        return state.result()

    def _kick(self, k0: int, steps: int, time_step: float) -> tuple[int, np.ndarray] | None:
        """(knot within this resolve's executed steps, delta_v) of the push, if it falls there."""
        if self.push is None:
            return None
        local = self.push.knot(time_step) - k0
        return (local, np.asarray(self.push.delta_v, float)) if 0 <= local < steps else None

    def _restore_method(self, method: str) -> None:
        """Makes an ``auto`` differentiator keep the method the interrupted run had chosen."""
        base = innermost(self.solver.differentiator)
        if isinstance(base, AutoSelect) and method:
            base.chosen = make_differentiator(method)


def resolves_done(checkpoint_dir: str | Path, config: RecedingHorizonConfig,
                  identity: dict | None = None, identity_defaults: dict | None = None,
                  push: Push | None = None) -> int:
    """Checks the checkpoint a resume would read and returns how many resolves it holds.

    For a caller that wants every refusal before it starts work (e.g. a progress bar); the
    arguments are those of :meth:`RecedingHorizon.run`.

    Raises:
        InputError: No checkpoint, a damaged one, or one from another run.
    """
    meta = _meta(config, identity, identity_defaults, push)
    return _State.load(Path(checkpoint_dir), meta).next_resolve


def _meta(config: RecedingHorizonConfig, identity: dict | None,
          identity_defaults: dict | None, push: Push | None = None) -> dict:
    """What a checkpoint records of its run (a run without a push stores None), and the
    defaults of keys older ones lack."""
    return {"config": asdict(config), "identity": identity or {},
            "push": None if push is None else asdict(push),
            "defaults": {"config": asdict(RecedingHorizonConfig()),
                         "identity": identity_defaults or {}}}


def _fill_missing(stored, current, defaults, prefix: str = "") -> tuple[object, list[str]]:
    """``stored`` with the keys of ``current`` it lacks taken from ``defaults`` (recursively).

    Returns the filled copy and the dotted names of the keys filled. A lacking key without a
    default stays lacking, so the comparison with ``current`` fails as before.
    """
    if not (isinstance(stored, dict) and isinstance(current, dict)):
        return stored, []
    defaults = defaults if isinstance(defaults, dict) else {}
    filled, names = dict(stored), []
    for key, value in current.items():
        if key in stored:
            filled[key], inner = _fill_missing(stored[key], value, defaults.get(key),
                                               f"{prefix}{key}.")
            names += inner
        elif key in defaults:
            filled[key] = defaults[key]
            names.append(prefix + key)
    return filled, names


def execute(plant: DrakeDynamics, plan: SolveResult, steps: int,
            kick: tuple[int, np.ndarray] | None = None,
            feedback: str = "step") -> tuple[np.ndarray, np.ndarray]:
    """Runs the first ``steps`` knots of ``plan``'s policy on ``plant`` from ``plan.xs[0]``.

    ``kick = (j, delta_v)`` adds delta_v to the plant's velocities at knot j, before the
    policy reads the state there. ``feedback``: ``step`` recomputes the command from the state
    at every plant step (u_bar_k - K_k diff(x, x_bar_k) between knots k and k + 1); ``knot``
    holds each knot's command over the plant steps to the next knot. Returns the plant's states at
    the knot times (steps, nx) and the commands at the knots (steps, nu).
    """
    check_choice("feedback", feedback, FEEDBACK_RATES)
    if plant.nx != plan.xs.shape[1] or plant.nu != plan.us.shape[1]:
        raise InputError("the executed plant's state/input sizes differ from the plan's")
    nq = plant.state_space.nq
    if kick is not None and len(kick[1]) != plant.nx - nq:
        raise InputError(f"the push has {len(kick[1])} velocities, the plant {plant.nx - nq}")
    sub = _substeps(plant, plan.time_step)
    # The plant's actuators saturate, whatever bounds the plan was solved with.
    policy = replace(plan.policy(), u_lower=plant.u_lower, u_upper=plant.u_upper)
    x = plan.xs[0]
    xs, us = np.empty((steps, plant.nx)), np.empty((steps, plant.nu))
    for k in range(steps):
        if kick is not None and k == kick[0]:
            x = x.copy()
            x[nq:] += kick[1]
        us[k] = u = policy(k, x)
        for i in range(sub):
            if i and feedback == "step":
                u = policy(k, x)
            x = plant.step(x, u)
        xs[k] = x
    return xs, us


def _substeps(plant: DrakeDynamics, time_step: float) -> int:
    """Plant steps per planning step; an error unless the plant's step divides ``time_step``."""
    sub = round(time_step / plant.time_step)
    if sub < 1 or abs(sub * plant.time_step - time_step) > 1e-9 * time_step:
        raise InputError(f"the plant's step {plant.time_step} s must divide the planning step "
                         f"{time_step} s")
    return sub


def _method_of(differentiator) -> str:
    return method_name(differentiator).removesuffix(" (auto)")


@dataclass
class _State:
    """Everything a resumed run needs, bit for bit."""

    next_resolve: int
    x: np.ndarray
    guess: np.ndarray
    xs: list
    us: list
    gains: list
    stats: list
    iteration_times: list
    method: str
    time_step: float
    mu: float | None = None  # regularization carried from one resolve to the next

    @classmethod
    def start(cls, x0: np.ndarray, us0: np.ndarray) -> _State:
        return cls(0, x0, us0, [x0], [], [], [], [], "", 0.0)

    def advance(self, r: int, result: SolveResult, cfg: RecedingHorizonConfig,
                differentiator, executed: tuple[np.ndarray, np.ndarray] | None = None) -> None:
        s = cfg.executed(r)
        xs, us = (result.xs[1 : s + 1], result.us[:s]) if executed is None else executed
        self.xs.extend(xs)
        self.us.extend(us)
        self.gains.extend(result.gains[:s])
        self.x = xs[-1].copy()
        self.guess = (result.us[s:] if cfg.shrinking else
                      np.concatenate([result.us[s:], np.repeat(result.us[-1:], s, axis=0)]))
        phases = result.phase_times()
        self.stats.append(ResolveStats(r, result.iterations, result.cost, result.initial_cost,
                                       result.status.value, result.solve_time,
                                       phases["derivatives"], phases["backward"],
                                       phases["forward"]))
        self.iteration_times.extend(result.iteration_times().tolist())
        self.method = _method_of(differentiator)
        self.time_step = result.time_step
        self.mu = result.final_regularization
        self.next_resolve = r + 1

    def save(self, directory: Path, meta: dict) -> None:
        meta = {key: meta[key] for key in ("config", "identity", "push")}
        arrays = {
            "x": self.x, "guess": self.guess, "xs": np.array(self.xs), "us": np.array(self.us),
            "gains": np.array(self.gains), "iteration_times": np.array(self.iteration_times),
            "stats": np.array([[getattr(s, f) for f in STATS_FIELDS if f != "status"]
                               for s in self.stats]),
        }
        info = {**meta, "next_resolve": self.next_resolve, "method": self.method,
                "time_step": self.time_step, "status": [s.status for s in self.stats],
                "mu": self.mu}
        write_files_atomically(bundle_files(directory, CHECKPOINT_NPZ, arrays, CHECKPOINT_JSON,
                                            info))

    @classmethod
    def load(cls, directory: Path, meta: dict) -> _State:
        if directory.is_dir():
            recover(directory)  # completes a checkpoint whose write was interrupted
        npz, js = directory / CHECKPOINT_NPZ, directory / CHECKPOINT_JSON
        if not (npz.is_file() or js.is_file()):
            raise InputError(f"no checkpoint to resume in {directory}")
        remedy = (f"remove {CHECKPOINT_NPZ} and {CHECKPOINT_JSON} from {directory} to start "
                  "the run over")
        a, info = read_bundle(directory, CHECKPOINT_NPZ, CHECKPOINT_JSON, remedy=remedy,
                              required=("x", "guess", "xs", "us", "gains", "iteration_times",
                                        "stats"))
        filled = []
        for key in ("config", "identity"):
            current = json.loads(json_bytes(meta[key]))
            defaults = json.loads(json_bytes(meta.get("defaults", {}).get(key, {})))
            # Named as the user knows them: config.window, options.final_policy, params.v_des.
            stored, names = _fill_missing(info.get(key), current, defaults,
                                          "config." if key == "config" else "")
            if stored != current:
                raise InputError(f"the checkpoint in {directory} is from a run with a different "
                                 f"{key}; remove it or use another output directory")
            filled += names
        # A checkpoint from before pushes existed had none.
        if info.get("push") != json.loads(json_bytes(meta.get("push"))):
            raise InputError(f"the checkpoint in {directory} is from a run with a different "
                             "push; remove it or use another output directory")
        if filled:
            warnings.warn(f"the checkpoint in {directory} predates {', '.join(filled)}; resuming "
                          f"with the default{'s' if len(filled) > 1 else ''}",
                          HydroIlqrWarning, stacklevel=1)  # one location: shown once
        numeric = [f for f in STATS_FIELDS if f != "status"]
        try:
            stats = []
            for row, status in zip(a["stats"], info["status"], strict=True):
                values = dict(zip(numeric, row.tolist(), strict=True))
                values["resolve"] = int(values["resolve"])
                values["iterations"] = int(values["iterations"])
                stats.append(ResolveStats(status=status, **values))
            state = cls(int(info["next_resolve"]), a["x"], a["guess"], list(a["xs"]),
                        list(a["us"]), list(a["gains"]), stats, a["iteration_times"].tolist(),
                        info["method"], float(info["time_step"]), info.get("mu"))
        except (KeyError, TypeError, ValueError) as exc:
            raise InputError(f"the checkpoint in {directory} is inconsistent "
                             f"({type(exc).__name__}: {exc}); {remedy}") from exc
        if len(state.stats) != state.next_resolve or len(state.xs) != len(state.us) + 1:
            raise InputError(f"the checkpoint in {directory} is inconsistent; {remedy}")
        return state

    def result(self) -> RecedingHorizonResult:
        return RecedingHorizonResult(
            xs=np.array(self.xs), us=np.array(self.us), gains=np.array(self.gains),
            stats=tuple(self.stats), iteration_times=np.array(self.iteration_times),
            derivative_method=self.method, time_step=self.time_step)


def clear_checkpoint(directory: str | Path) -> None:
    """Removes a finished run's checkpoint files."""
    for name in (CHECKPOINT_NPZ, CHECKPOINT_JSON):
        path = Path(directory) / name
        if path.exists():
            path.unlink()
