"""Saving and loading results: npz arrays plus JSON metadata, every file written atomically.

A result directory holds ``result.npz`` (xs, us, gains, feedforward, u bounds, the per-iteration
history as one array per field) and ``result.json`` (status, cost, timings, the problem and
solver options, library versions, task metrics). Files are written to a temporary name in the
same directory and renamed into place, so a crash never leaves a partial file behind.
"""

from __future__ import annotations

import contextlib
import io
import json
import os
import platform
import tempfile
from collections.abc import Iterable
from dataclasses import dataclass
from datetime import UTC, datetime
from importlib import metadata
from pathlib import Path

import numpy as np

from .errors import InputError
from .result import HISTORY_FIELDS, IterationRecord, SolveResult, SolveStatus
from .state import StateSpace

RESULT_NPZ = "result.npz"
RESULT_JSON = "result.json"
FORMAT = "hydroilqr-result/1"


def versions() -> dict[str, str]:
    """Versions of Python and the libraries a result depends on."""
    out = {"python": platform.python_version(), "platform": platform.platform()}
    for pkg in ("hydroilqr", "drake", "numpy", "scipy"):
        try:
            out[pkg] = metadata.version(pkg)
        except metadata.PackageNotFoundError:
            out[pkg] = "unknown"
    return out


def write_files_atomically(files: dict[Path, bytes]) -> None:
    """Writes every file to a temporary sibling, then renames all into place.

    Nothing is renamed until every temporary file is complete, so an error while writing leaves
    the previous files (if any) untouched and no partial file.
    """
    temps: list[tuple[str, Path]] = []
    mode = 0o666 & ~_umask()
    try:
        for path, data in files.items():
            path.parent.mkdir(parents=True, exist_ok=True)
            fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
            temps.append((tmp, path))
            with os.fdopen(fd, "wb") as handle:
                handle.write(data)
                handle.flush()
                os.fsync(handle.fileno())
            os.chmod(tmp, mode)  # mkstemp creates 0600; results should be readable like any file
        for tmp, path in temps:
            os.replace(tmp, path)
        temps = []
    finally:
        for tmp, _ in temps:
            with contextlib.suppress(FileNotFoundError):
                os.unlink(tmp)


def _umask() -> int:
    current = os.umask(0)
    os.umask(current)
    return current


def npz_bytes(arrays: dict[str, np.ndarray]) -> bytes:
    """A compressed npz archive of ``arrays`` as bytes."""
    buffer = io.BytesIO()
    np.savez_compressed(buffer, **arrays)
    return buffer.getvalue()


def json_bytes(data: dict) -> bytes:
    """Pretty JSON as bytes; non-finite floats become null."""
    return (json.dumps(clean_json(data), indent=2, sort_keys=False) + "\n").encode()


def clean_json(value):
    """``value`` with arrays as lists, numpy scalars as Python, non-finite floats as None."""
    if isinstance(value, dict):
        return {str(k): clean_json(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [clean_json(v) for v in value]
    if isinstance(value, np.ndarray):
        return clean_json(value.tolist())
    if isinstance(value, np.generic):
        return clean_json(value.item())
    if isinstance(value, float) and not np.isfinite(value):
        return None
    if isinstance(value, SolveStatus):
        return value.value
    return value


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

    Args:
        directory: Output folder (created if needed).
        result: The solve result.
        problem, options: Described in the metadata when given.
        summary: Task metrics (e.g. final ball error).
        extra: More top-level metadata entries.
        attachments: Extra files (name -> bytes), e.g. PNG figures, written in the same
            atomic batch.
    """
    directory = Path(directory)
    files = {
        directory / RESULT_NPZ: npz_bytes(result_arrays(result)),
        directory / RESULT_JSON: json_bytes(
            result_metadata(result, problem, options, summary, extra)
        ),
    }
    for name, data in (attachments or {}).items():
        files[directory / name] = data
    write_files_atomically(files)
    return directory


@dataclass(frozen=True)
class LoadedResult:
    """A result read back from disk: the :class:`SolveResult` and its metadata."""

    result: SolveResult
    metadata: dict
    directory: Path


def load_result(directory: str | Path) -> LoadedResult:
    """Reads a directory written by :func:`save_result`."""
    directory = Path(directory)
    npz_path, json_path = directory / RESULT_NPZ, directory / RESULT_JSON
    if not npz_path.is_file() or not json_path.is_file():
        raise InputError(
            f"no hydroilqr result in {directory} (need {RESULT_NPZ} and {RESULT_JSON})"
        )
    try:
        meta = json.loads(json_path.read_text())
    except json.JSONDecodeError as exc:
        raise InputError(f"corrupt {json_path}: {exc}") from exc
    if meta.get("format") != FORMAT:
        raise InputError(f"{json_path} is not a {FORMAT} file")
    with np.load(npz_path) as data:
        arrays = {k: data[k] for k in data.files}
    history = _history_from_arrays(arrays)
    result = SolveResult(
        xs=arrays["xs"],
        us=arrays["us"],
        gains=arrays["gains"],
        feedforward=arrays["feedforward"],
        cost=float(meta["cost"]),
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
        hint=meta.get("hint", ""),
    )
    return LoadedResult(result, meta, directory)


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
