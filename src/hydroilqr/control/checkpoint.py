"""Checkpoints of a receding-horizon run: the run's state so far, written after every resolve
and read back by a resume.

A run resumed from a checkpoint computes exactly the same trajectory as an uninterrupted one (the
checkpoint stores the warm start and the state bit for bit, and the derivative method ``auto``
chose). A checkpoint is replaced whole or not at all
(:func:`~hydroilqr.storage.atomic.write_files_atomically`): a run killed while writing one
resumes from the last complete checkpoint. Besides the window settings and the caller's
identity (e.g. the problem's parameters), a checkpoint records what the driver itself executes
(:func:`run_record`: the feedback rate, the executed plant, the solver options): a resume that
differs in any of them is refused. A checkpoint written before the config, the identity or the
run record gained a field resumes with that field's default where the caller gives one (a
:class:`~hydroilqr.core.errors.HydroIlqrWarning` names the fields), and is refused otherwise.
"""

from __future__ import annotations

import json
import warnings
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from hydroilqr.control.windows import (
    INT_STATS,
    STATS_FIELDS,
    Push,
    RecedingHorizonConfig,
    RecedingHorizonResult,
    ResolveStats,
)
from hydroilqr.core.errors import HydroIlqrWarning, InputError
from hydroilqr.storage.atomic import recover, write_files_atomically
from hydroilqr.storage.bundles import bundle_files, json_bytes, read_bundle

if TYPE_CHECKING:
    from hydroilqr.ilqr.options import SolverOptions
    from hydroilqr.model.dynamics import DrakeDynamics

CHECKPOINT_NPZ = "checkpoint.npz"
CHECKPOINT_JSON = "checkpoint.json"
#: Numeric stats per resolve in the oldest checkpoints (before time_policy and the rest).
OLDEST_STATS = 8


def resolves_done(checkpoint_dir: str | Path, config: RecedingHorizonConfig,
                  identity: dict | None = None, identity_defaults: dict | None = None,
                  push: Push | None = None, run: dict | None = None,
                  run_defaults: dict | None = None) -> int:
    """Checks the checkpoint a resume would read and returns how many resolves it holds.

    For a caller that wants every refusal before it starts work (e.g. a progress bar); the
    arguments are those of :meth:`~hydroilqr.control.receding.RecedingHorizon.run`, and ``run``
    is the driver's :attr:`~hydroilqr.control.receding.RecedingHorizon.run_record`
    (:meth:`~hydroilqr.control.receding.RecedingHorizon.resolves_done` passes it).

    Raises:
        InputError: No checkpoint, a damaged one, or one from another run.
    """
    meta = checkpoint_meta(config, identity, identity_defaults, push, run, run_defaults)
    return RunState.load(Path(checkpoint_dir), meta).next_resolve


def checkpoint_meta(config: RecedingHorizonConfig, identity: dict | None,
                    identity_defaults: dict | None, push: Push | None = None,
                    run: dict | None = None, run_defaults: dict | None = None) -> dict:
    """What a checkpoint records of its run (a run without a push stores None), and the
    defaults of keys older ones lack.

    ``run`` is the driver's own record of what it executes (see :func:`run_record`), compared
    like the caller's ``identity``; ``run_defaults`` fills the entries of a checkpoint written
    before they were recorded (None: such a checkpoint is refused).
    """
    return {"config": asdict(config), "identity": identity or {},
            "push": None if push is None else asdict(push), "run": run or {},
            "defaults": {"config": asdict(RecedingHorizonConfig()),
                         "identity": identity_defaults or {}, "run": run_defaults or {}}}


#: Solver options a receding-horizon run overrides or that do not change its results: the
#: driver runs one configuration (``single``) capped by the config's iterations, and results
#: are the same for every worker count.
_NOT_RECORDED = ("workers", "strategy", "max_iterations")


def run_record(options: SolverOptions, feedback: str, plant: DrakeDynamics | None,
               differentiator: str) -> dict:
    """What a receding-horizon driver executes, JSON-able: the feedback rate, the executed
    plant (None: the planning model), the solver options that change its results and the
    Jacobian method's class (a custom differentiator is not named by the options)."""
    return {"feedback": feedback, "plant": None if plant is None else describe_plant(plant),
            "options": {k: v for k, v in options.to_dict().items() if k not in _NOT_RECORDED},
            "differentiator": differentiator}


def describe_plant(plant: DrakeDynamics) -> dict:
    """The executed system as JSON: its class, its builder's repr (a dataclass's lists every
    field; an object without its own repr is named by its class, since its address changes
    from run to run) and its discretization."""
    text = repr(plant.builder)
    if " object at 0x" in text:
        text = type(plant.builder).__qualname__
    return {"class": type(plant).__qualname__, "builder": text, "config": asdict(plant.config)}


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


@dataclass
class RunState:
    """Everything a resumed run needs, bit for bit (the driver advances it after each resolve)."""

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
    def start(cls, x0: np.ndarray, us0: np.ndarray) -> RunState:
        return cls(0, x0, us0, [x0], [], [], [], [], "", 0.0)

    def save(self, directory: Path, meta: dict) -> None:
        meta = {key: meta[key] for key in ("config", "identity", "push", "run")}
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
    def load(cls, directory: Path, meta: dict) -> RunState:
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
        for key in ("config", "identity", "run"):
            current = json.loads(json_bytes(meta.get(key, {})))
            defaults = json.loads(json_bytes(meta.get("defaults", {}).get(key, {})))
            # Named as the user knows them: config.window, options.final_policy, params.v_des.
            # (A checkpoint from before the run record has none: every entry needs a default.)
            stored, names = _fill_missing(info.get(key, {} if key == "run" else None), current,
                                          defaults, "" if key == "identity" else f"{key}.")
            if stored != current:
                raise InputError(f"the checkpoint in {directory} "
                                 f"{_differs(key, stored, current)}; remove it or use another "
                                 "output directory")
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
                # Older checkpoints lack the trailing fields (their defaults apply).
                if not OLDEST_STATS <= len(row) <= len(numeric):
                    raise ValueError(f"{len(row)} stats per resolve")
                values = dict(zip(numeric, row.tolist(), strict=False))
                for name in INT_STATS:
                    if name in values:
                        values[name] = int(values[name])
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


def _differs(key: str, stored, current) -> str:
    """Why a checkpoint is refused: from a run with a different ``config`` or ``identity``,
    or, for the run record, which of its entries differ (``feedback``, ``plant``, ``solver
    options``, ...) or that it predates them."""
    if key != "run" or not isinstance(stored, dict):
        return f"is from a run with a different {key}"
    names = [name.replace("options", "solver options") for name in current
             if stored.get(name) != current[name]]
    missing = [name for name in current if name not in stored]
    if missing:
        return f"predates the record of its run ({', '.join(missing)})"
    return f"is from a run with a different {' and '.join(names)}"


def clear_checkpoint(directory: str | Path) -> None:
    """Removes a finished run's checkpoint files."""
    for name in (CHECKPOINT_NPZ, CHECKPOINT_JSON):
        path = Path(directory) / name
        if path.exists():
            path.unlink()
