"""Solve results on disk: ``result.npz`` plus ``result.json``, and receding-horizon runs.

A result directory holds ``result.npz`` (xs, us, gains, feedforward, u bounds, the per-iteration
history as one array per field) and ``result.json`` (status, cost, timings including the final
policy's, a portfolio's chosen member and per-member outcomes, the problem and solver options,
library versions, task metrics, and the size and SHA-256 of ``result.npz``). Both are written in
one atomic batch (:mod:`hydroilqr.storage.atomic`) and read back checked against each other
(:mod:`hydroilqr.storage.bundles`).
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from datetime import UTC, datetime
from pathlib import Path

import numpy as np

from hydroilqr.core.errors import InputError, one_line
from hydroilqr.core.result import HISTORY_FIELDS, IterationRecord, Policy, SolveResult, SolveStatus
from hydroilqr.core.state import StateSpace
from hydroilqr.storage.atomic import check_output_dir, write_files_atomically
from hydroilqr.storage.bundles import bundle_files, read_bundle, versions

RESULT_NPZ = "result.npz"
RESULT_JSON = "result.json"
MPC_NPZ = "mpc.npz"
MPC_JSON = "mpc.json"
FORMAT = "hydroilqr-result/1"
MPC_FORMAT = "hydroilqr-mpc/1"


def result_arrays(result: SolveResult) -> dict[str, np.ndarray]:
    """The arrays stored in ``result.npz``."""
    arrays = {
        "xs": result.xs,
        "us": result.us,
        "gains": result.gains,
        "feedforward": result.feedforward,
        "u_lower": result.u_lower,
        "u_upper": result.u_upper,
        "time_step": np.array(result.time_step),
    }
    arrays.update({f"history_{k}": v for k, v in result.history_arrays().items()})
    return arrays


def result_metadata(
    result: SolveResult, problem=None, options=None, summary=None, extra: dict | None = None
) -> dict:
    """The JSON metadata stored in ``result.json``."""
    meta = {
        "format": FORMAT,
        "created": datetime.now(UTC).isoformat(timespec="seconds"),
        "status": result.status.value,
        **({"hint": result.hint} if result.hint else {}),
        "converged": result.converged,
        "cost": result.cost,
        "initial_cost": result.initial_cost,
        "iterations": result.iterations,
        "accepted_iterations": result.accepted_iterations,
        "solve_time": result.solve_time,
        "derivative_method": result.derivative_method,
        "final_regularization": result.final_regularization,
        "policy_time": result.policy_time,
        # A portfolio's winner and per-member outcomes (absent for other strategies).
        **({"member": result.member} if result.member else {}),
        **({"members": list(result.members)} if result.members else {}),
        "phase_times": result.phase_times(),
        "state_space": result.state_space.to_dict(),
        "versions": versions(),
    }
    if problem is not None:
        meta["problem"] = problem.describe()
    if options is not None:
        meta["options"] = options.to_dict()
    if summary:
        meta["summary"] = summary
    if extra:
        meta.update(extra)
    return meta


def save_result(
    directory: str | Path,
    result: SolveResult,
    problem=None,
    options=None,
    summary: dict | None = None,
    extra: dict | None = None,
    attachments: dict[str, bytes] | None = None,
) -> Path:
    """Writes ``result.npz`` and ``result.json`` (and any ``attachments``) into ``directory``.

    The files replace an earlier result whole or not at all (see the module docstring);
    :func:`load_result` reads them back, and ``solve --init``, ``playback``, ``view`` and
    ``figure`` accept the directory like one the CLI wrote.

    Args:
        directory: Output folder (created if needed).
        result: The solve result.
        problem, options: Described in the metadata when given (the problem's ``metadata``,
            e.g. an example's parameters, is how the CLI rebuilds it).
        summary: Task metrics (e.g. final ball error).
        extra: More top-level metadata entries (any JSON-able values of your own).
        attachments: Extra files (name -> bytes), e.g. PNG figures, written in the same
            atomic batch.

    Returns:
        The directory.
    """
    if not isinstance(result, SolveResult):
        raise InputError(f"save_result(directory, result, ...) needs a SolveResult as result, "
                         f"got {type(result).__name__}")
    for name, value, method in (("problem", problem, "describe"), ("options", options, "to_dict")):
        if value is not None and not callable(getattr(value, method, None)):
            raise InputError(f"save_result {name} must be a hydroilqr "
                             f"{'Problem' if name == 'problem' else 'SolverOptions'} (or None), "
                             f"got {type(value).__name__}")
    _check_extra(extra, summary)
    attachments = _checked_attachments(attachments)
    directory = Path(directory)
    check_output_dir(directory, "result directory")
    files = bundle_files(directory, RESULT_NPZ, result_arrays(result), RESULT_JSON,
                         result_metadata(result, problem, options, summary, extra), attachments)
    write_files_atomically(files)
    return directory


#: Top-level ``result.json`` entries the library writes and :func:`load_result` reads.
RESERVED_KEYS = frozenset({
    "format", "created", "status", "hint", "converged", "cost", "initial_cost", "iterations",
    "accepted_iterations", "solve_time", "derivative_method", "final_regularization",
    "policy_time", "member", "members", "phase_times", "state_space", "versions", "problem",
    "options", "summary", "files"})


def _check_extra(extra, summary) -> None:
    if extra is not None and not isinstance(extra, dict):
        raise InputError(f"save_result extra must be a dict, got {type(extra).__name__}")
    if summary is not None and not isinstance(summary, dict):
        raise InputError(f"save_result summary must be a dict, got {type(summary).__name__}")
    taken = sorted(str(k) for k in (extra or {}) if str(k) in RESERVED_KEYS)
    if taken:
        raise InputError(f"save_result extra key {taken[0]!r} would replace what "
                         f"result.json records itself; choose another name")


def _checked_attachments(attachments) -> dict[str, bytes]:
    """Attachments as plain file names in the result directory, none of them the bundle's."""
    if attachments is None:
        return {}
    if not isinstance(attachments, dict):
        raise InputError(f"attachments must map file names to bytes, got "
                         f"{type(attachments).__name__}")
    for name, data in attachments.items():
        if (not isinstance(name, str) or not name or Path(name).name != name
                or name in (".", "..") or "\\" in name):
            raise InputError(f"attachment name {name!r} must be a plain file name (no "
                             "directories): attachments go into the result directory")
        if name in (RESULT_NPZ, RESULT_JSON) or name.startswith("."):
            raise InputError(f"attachment name {name!r} is taken by the result's own files")
        if not isinstance(data, bytes | bytearray | memoryview):
            raise InputError(f"attachment {name!r} must be bytes, got {type(data).__name__}")
    return {name: bytes(data) for name, data in attachments.items()}


@dataclass(frozen=True)
class LoadedResult:
    """A result read back from disk: the :class:`SolveResult` and its metadata.

    Attributes:
        result: The arrays and scalars of the solve (``result.policy()`` is its feedback law).
        metadata: Everything ``result.json`` holds (status, cost, problem, options, summary,
            versions, ``extra`` entries).
        directory: Where it was read from.
    """

    result: SolveResult
    metadata: dict
    directory: Path

    def policy(self) -> Policy:
        """The saved feedback policy u_k = clip(u_bar_k - K_k diff(x, x_bar_k))."""
        return self.result.policy()


_RESULT_ARRAYS = ("xs", "us", "gains", "feedforward", "u_lower", "u_upper", "time_step",
                  *(f"history_{name}" for name in HISTORY_FIELDS))


def load_result(directory: str | Path) -> LoadedResult:
    """Reads a directory written by :func:`save_result` (or ``hydroilqr solve``).

    Raises:
        InputError: No result there, or a damaged or inconsistent one (one line naming the file).
    """
    directory = Path(directory)
    npz_path, json_path = directory / RESULT_NPZ, directory / RESULT_JSON
    if not npz_path.is_file() and not json_path.is_file():
        raise InputError(
            f"no hydroilqr result in {directory} (need {RESULT_NPZ} and {RESULT_JSON})"
        )
    remedy = f"solve again to rewrite {directory}"
    arrays, meta = read_bundle(directory, RESULT_NPZ, RESULT_JSON, fmt=FORMAT,
                               required=_RESULT_ARRAYS, remedy=remedy)
    try:
        history = _history_from_arrays(arrays)
        result = SolveResult(
            xs=arrays["xs"],
            us=arrays["us"],
            gains=arrays["gains"],
            feedforward=arrays["feedforward"],
            cost=float(meta["cost"]) if meta.get("cost") is not None else np.nan,
            status=SolveStatus(meta["status"]),
            history=history,
            solve_time=float(meta["solve_time"]),
            state_space=StateSpace.from_dict(meta["state_space"]),
            u_lower=arrays["u_lower"],
            u_upper=arrays["u_upper"],
            time_step=float(arrays["time_step"]),
            initial_cost=float(meta["initial_cost"])
            if meta.get("initial_cost") is not None
            else np.nan,
            derivative_method=meta.get("derivative_method", ""),
            # Files written before it was saved: the field's default.
            final_regularization=float(meta.get("final_regularization") or 0.0),
            policy_time=float(meta.get("policy_time") or 0.0),
            member=str(meta.get("member", "")),
            members=_members_from_json(meta.get("members", [])),
            hint=meta.get("hint", ""),
        )
        _check_trajectory(result, meta.get("problem", {}).get("horizon"))
    except InputError as exc:
        raise InputError(f"{directory}: {exc}; {remedy}") from exc
    except (KeyError, TypeError, ValueError, AttributeError) as exc:
        raise InputError(f"{json_path} and {npz_path} are inconsistent or incomplete "
                         f"({type(exc).__name__}: {one_line(exc, 80)}); {remedy}") from exc
    return LoadedResult(result, meta, directory)


def _check_trajectory(plan: SolveResult, horizon: int | None = None) -> None:
    """Shapes of a loaded trajectory agree with each other (and with ``horizon``)."""
    xs, us, gains = plan.xs, plan.us, plan.gains
    if xs.ndim != 2 or us.ndim != 2 or gains.ndim != 3:
        raise InputError("xs, us or gains have the wrong number of dimensions")
    n, nu = us.shape
    if xs.shape != (n + 1, plan.state_space.nx) or gains.shape[:2] != (n, nu):
        raise InputError(f"xs {xs.shape}, us {us.shape} and gains {gains.shape} do not agree")
    if horizon is not None and horizon != n:
        raise InputError(f"the arrays have {n} steps but the metadata says {horizon}")
    if not (np.isfinite(plan.time_step) and plan.time_step > 0):
        raise InputError(f"time step {plan.time_step} is not positive")


def _members_from_json(members) -> tuple[dict, ...]:
    """A portfolio's per-member records as saved (a non-finite cost was saved as null)."""
    if not isinstance(members, list) or not all(isinstance(m, dict) for m in members):
        raise TypeError(f"members must be a list of objects, got {type(members).__name__}")
    return tuple({**m, "cost": float("nan")} if "cost" in m and m["cost"] is None else dict(m)
                 for m in members)


def _history_from_arrays(arrays: dict[str, np.ndarray]) -> tuple[IterationRecord, ...]:
    columns = [arrays[f"history_{name}"] for name in HISTORY_FIELDS]
    rows: Iterable = zip(*columns, strict=True) if columns and len(columns[0]) else []
    out = []
    for row in rows:
        values = dict(zip(HISTORY_FIELDS, row, strict=True))
        values["iteration"] = int(values["iteration"])
        values["line_search_trials"] = int(values["line_search_trials"])
        values["accepted"] = bool(values["accepted"])
        out.append(
            IterationRecord(
                **{k: (float(v) if isinstance(v, np.floating) else v) for k, v in values.items()}
            )
        )
    return tuple(out)


def load_mpc(directory: str | Path) -> tuple[dict[str, np.ndarray], dict]:
    """The arrays and metadata of a receding-horizon run (``mpc.npz`` + ``mpc.json``)."""
    return read_bundle(directory, MPC_NPZ, MPC_JSON, fmt=MPC_FORMAT,
                       required=("xs", "us", "gains", "time_step", "iteration_times"),
                       remedy=f"run mpc again to rewrite {directory}")


def iteration_samples(directories: Sequence[str | Path]) -> dict[str, np.ndarray]:
    """Seconds of every iteration per result (solve or mpc), labelled by task."""
    samples = {}
    for directory in map(Path, directories):
        if (directory / MPC_JSON).is_file() or (directory / MPC_NPZ).is_file():
            arrays, meta = load_mpc(directory)
            times = arrays["iteration_times"]
            v_des = meta.get("params", {}).get("v_des", "")
            label = f"{meta.get('example', directory.name)} v{v_des}"
        else:
            loaded = load_result(directory)
            times = loaded.result.iteration_times()
            summary = loaded.metadata.get("summary", {})
            label = loaded.metadata.get("example", directory.name)
            if "scenario" in summary:
                label = f"{label} {summary['scenario']}"
        if label in samples:  # two variants of one task: tell them apart by directory
            label = f"{label} ({directory.name})"
        samples[label] = times
    return samples
