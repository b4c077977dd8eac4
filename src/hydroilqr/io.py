"""Saving and loading results: npz arrays plus JSON metadata, replaced whole or not at all.

A result directory holds ``result.npz`` (xs, us, gains, feedforward, u bounds, the per-iteration
history as one array per field) and ``result.json`` (status, cost, timings including the final
policy's, a portfolio's chosen member and per-member outcomes, the problem and solver options,
library versions, task metrics, and the size and SHA-256 of ``result.npz``).

Every batch of files is written by :func:`write_files_atomically`: each file goes to a temporary
sibling first; once all are complete a commit journal naming them is written (one atomic
rename: the commit point), then the files are renamed into place and the journal is removed.
A process killed before the commit point leaves the old files untouched (its temporary files
are removed by the next writer or reader of that directory); one killed after it leaves a
journal that the next reader or writer rolls forward, so nobody ever sees old and new files
mixed. Readers also check the npz against the size and hash its JSON records, which catches
files mixed or damaged by other means (copied from another run, truncated, corrupted).
"""

from __future__ import annotations

import contextlib
import hashlib
import io
import json
import os
import platform
import re
import secrets
import tempfile
import zipfile
import zlib
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass
from datetime import UTC, datetime
from importlib import metadata
from pathlib import Path

import numpy as np

from .errors import InputError, one_line
from .result import HISTORY_FIELDS, IterationRecord, Policy, SolveResult, SolveStatus
from .state import StateSpace

RESULT_NPZ = "result.npz"
RESULT_JSON = "result.json"
MPC_NPZ = "mpc.npz"
MPC_JSON = "mpc.json"
FORMAT = "hydroilqr-result/1"
MPC_FORMAT = "hydroilqr-mpc/1"
JOURNAL_PREFIX = ".hydroilqr-commit."
# Temporary files are named .NAME.PID.RANDOM.tmp: a temp whose writer is dead is stale.
_TEMP = re.compile(r"^\.(?P<name>.+?)\.(?:(?P<pid>\d+)\.)?[A-Za-z0-9_]{8}\.tmp$")

_LEGACY_NAMES = frozenset({"result.npz", "result.json", "convergence.png", "mpc.npz", "mpc.json",
                           "checkpoint.npz", "checkpoint.json"})

# Test hook: called as _fault_hook(stage, index) at "written" (all temps complete), "committed"
# (journal in place) and "renamed" (after the index-th rename); tests kill the process there.
_fault_hook: Callable[[str, int], None] | None = None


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
    """Writes a batch of files so that readers see all of them replaced or none.

    See the module docstring: temporary siblings, a commit journal, renames. An error while
    writing leaves the previous files (if any) untouched and no temporary file behind.

    Args:
        files: Path -> contents. Parent directories are created as needed.
    """
    files = {Path(path): data for path, data in files.items()}
    if not files:
        return
    for directory in dict.fromkeys(path.parent for path in files):
        if directory.is_dir():
            recover(directory)  # finish or discard an earlier interrupted batch first
    temps: list[tuple[Path, Path]] = []
    mode = 0o666 & ~_umask()
    committed = False
    root = next(iter(files)).parent
    journal = root / f"{JOURNAL_PREFIX}{os.getpid()}.{secrets.token_hex(4)}.json"
    try:
        for path, data in files.items():
            path.parent.mkdir(parents=True, exist_ok=True)
            temps.append((_write_temp(path, data, mode), path))
        _fire("written", 0)
        entries = [[os.path.relpath(tmp, root), os.path.relpath(path, root)]
                   for tmp, path in temps]
        os.replace(_write_temp(journal, json.dumps(entries).encode(), mode), journal)
        _fsync_directory(root)
        committed = True
        _fire("committed", 0)
        for i, (tmp, path) in enumerate(temps):
            # A concurrent reader may have rolled this batch forward already (see recover).
            with contextlib.suppress(FileNotFoundError):
                os.replace(tmp, path)
            _fire("renamed", i)
        for directory in dict.fromkeys(path.parent for path in files):
            _fsync_directory(directory)
        with contextlib.suppress(FileNotFoundError):
            journal.unlink()
    finally:
        if not committed:
            for tmp, _ in temps:
                with contextlib.suppress(FileNotFoundError):
                    tmp.unlink()


def recover(directory: str | Path) -> None:
    """Completes interrupted batches in ``directory`` and removes stale temporary files.

    Rolls every commit journal forward (renames whatever of its files is still temporary,
    in commit order), then deletes temporary files whose writing process is gone.

    Raises:
        InputError: The directory holds an interrupted batch that cannot be completed here
            (e.g. it is read-only).
    """
    directory = Path(directory)
    try:
        journals = sorted(directory.glob(f"{JOURNAL_PREFIX}*.json"),
                          key=lambda p: p.stat().st_mtime_ns)
        for journal in journals:
            try:
                entries = json.loads(journal.read_bytes())
            except FileNotFoundError:
                continue  # its writer (still running) finished meanwhile
            except (ValueError, UnicodeDecodeError):
                entries = []  # cannot happen with a completed rename; nothing to roll forward
            for tmp, final in entries:
                with contextlib.suppress(FileNotFoundError):  # already renamed (or by its writer)
                    os.replace(directory / tmp, directory / final)
            with contextlib.suppress(FileNotFoundError):
                journal.unlink()
        for path in directory.iterdir():
            match = _TEMP.match(path.name)
            if match and not _alive(match["pid"], match["name"]):
                with contextlib.suppress(FileNotFoundError):
                    path.unlink()
    except PermissionError as exc:
        raise InputError(f"{directory} holds an interrupted write that cannot be completed "
                         f"here ({one_line(exc)}); rerun with write access to it") from exc


def _write_temp(path: Path, data: bytes, mode: int) -> Path:
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.{os.getpid()}.",
                               suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as handle:
            handle.write(data)
            handle.flush()
            os.fsync(handle.fileno())
        os.chmod(tmp, mode)  # mkstemp creates 0600; results should be readable like any file
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)
        raise
    return Path(tmp)


def _fire(stage: str, index: int) -> None:
    if _fault_hook is not None:
        _fault_hook(stage, index)


def _fsync_directory(directory: Path) -> None:
    """Makes renames in ``directory`` durable (a no-op where directories cannot be opened)."""
    try:
        fd = os.open(directory, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


def _alive(pid: str | None, name: str) -> bool:
    """Whether the process that wrote a temporary file may still be writing it."""
    if pid is None:
        # Written before temporary names carried the writer's pid: only ours are removed.
        return name not in _LEGACY_NAMES
    if int(pid) == os.getpid():
        return True
    try:
        os.kill(int(pid), 0)
    except ProcessLookupError:
        return False
    except (PermissionError, OverflowError):
        return True
    return True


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
    """Pretty JSON as bytes; non-finite floats become null.

    Raises:
        InputError: ``data`` holds a value JSON cannot represent (e.g. an object in ``extra``).
    """
    try:
        return (json.dumps(clean_json(data), indent=2, sort_keys=False) + "\n").encode()
    except (TypeError, ValueError) as exc:
        raise InputError(f"metadata cannot be saved as JSON: {one_line(exc)}") from exc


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


def bundle_files(directory: str | Path, npz_name: str, arrays: dict[str, np.ndarray],
                 json_name: str, meta: dict) -> dict[Path, bytes]:
    """An npz + JSON pair for :func:`write_files_atomically`, the JSON recording the npz's
    size and SHA-256 under ``"files"`` (checked by :func:`read_bundle`)."""
    directory = Path(directory)
    data = npz_bytes(arrays)
    meta = {**meta, "files": {npz_name: {"bytes": len(data),
                                         "sha256": hashlib.sha256(data).hexdigest()}}}
    return {directory / npz_name: data, directory / json_name: json_bytes(meta)}


def read_json(path: str | Path) -> dict:
    """A JSON object from ``path``; a one-line :class:`InputError` if it is not one."""
    path = Path(path)
    if not path.is_file():
        raise InputError(f"{path} not found")
    try:
        data = json.loads(path.read_bytes().decode("utf-8"))
    except (UnicodeDecodeError, ValueError) as exc:
        raise InputError(f"{path} is not valid JSON ({one_line(exc, 120)})") from exc
    if not isinstance(data, dict):
        raise InputError(f"{path} is not a JSON object")
    return data


def read_npz(path: str | Path, required: Sequence[str] = ()) -> dict[str, np.ndarray]:
    """Every array of the npz archive at ``path`` (no pickled objects).

    Raises:
        InputError: Missing, truncated or corrupt archive, or one without a ``required`` array.
    """
    path = Path(path)
    if not path.is_file():
        raise InputError(f"{path} not found")
    try:
        with np.load(path, allow_pickle=False) as data:
            arrays = {k: data[k] for k in data.files}  # decompresses all: damage shows here
    except (ValueError, OSError, EOFError, KeyError, zipfile.BadZipFile, zlib.error) as exc:
        reason = ("it holds pickled objects, which are never loaded" if "pickle" in str(exc)
                  else one_line(exc, 120))
        raise InputError(f"{path} is not a readable npz archive ({reason})") from exc
    missing = [k for k in required if k not in arrays]
    if missing:
        raise InputError(f"{path} lacks the array(s) {', '.join(missing)}")
    return arrays


def read_bundle(directory: str | Path, npz_name: str, json_name: str, *, fmt: str | None = None,
                required: Sequence[str] = (), remedy: str = "write it again"
                ) -> tuple[dict[str, np.ndarray], dict]:
    """Reads an npz + JSON pair written with :func:`bundle_files`, checked whole.

    Completes an interrupted write first (:func:`recover`), then checks the npz against the
    size and hash the JSON records (files written before these were recorded are read as is).

    Args:
        directory: The folder holding both files.
        npz_name, json_name: Their names.
        fmt: Required value of the JSON's ``"format"``, if any.
        required: Arrays the npz must hold.
        remedy: What the user should do about a damaged pair (ends the error message).

    Returns:
        (arrays, metadata).

    Raises:
        InputError: A file is missing, damaged, or the two come from different writes.
    """
    directory = Path(directory)
    if directory.is_dir():
        recover(directory)
    npz_path, json_path = directory / npz_name, directory / json_name
    missing = [p.name for p in (json_path, npz_path) if not p.is_file()]
    if missing:
        raise InputError(f"{' and '.join(missing)} not found in {directory}; {remedy}")
    try:
        meta = read_json(json_path)
        if fmt is not None and meta.get("format") != fmt:
            raise InputError(f"{json_path} is not a {fmt} file")
        entry = meta.get("files", {}).get(npz_name)
        if entry is not None:
            data = npz_path.read_bytes()
            if (len(data) != entry.get("bytes")
                    or hashlib.sha256(data).hexdigest() != entry.get("sha256")):
                raise InputError(f"{npz_path} does not match {json_path} (size or SHA-256 "
                                 f"differ: corrupted, or the two come from different writes)")
        arrays = read_npz(npz_path, required)
    except InputError as exc:
        raise InputError(f"{exc}; {remedy}") from exc
    return arrays, meta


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
    directory = Path(directory)
    check_output_dir(directory, "result directory")
    files = bundle_files(directory, RESULT_NPZ, result_arrays(result), RESULT_JSON,
                         result_metadata(result, problem, options, summary, extra))
    for name, data in (attachments or {}).items():
        files[directory / name] = data
    write_files_atomically(files)
    return directory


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

    def example(self):
        """The :class:`~hydroilqr.examples.base.Example` that wrote this result."""
        from .examples import get_example

        name = self.metadata.get("example")
        if not name:
            raise InputError(f"{self.directory} was not written by an example (solve it again "
                             "in Python to get its problem)")
        return get_example(name)

    def rebuild_problem(self):
        """The :class:`~hydroilqr.problem.Problem` again, from the parameters an example stored."""
        example = self.example()
        params = self.metadata.get("problem", {}).get("metadata", {}).get("params")
        if params is None:
            raise InputError(f"{self.directory} does not record its problem parameters")
        return example.rebuild(params)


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


@dataclass(frozen=True)
class SavedPlan:
    """A saved trajectory ready to replay, view or plot.

    Attributes:
        example: The example that wrote it.
        problem: Its problem, rebuilt from the stored parameters.
        plan: A solve's result, or a receding-horizon run's executed trajectory with each
            step's first-knot gains (the policy the controller applied).
        metadata: The run's JSON metadata.
        kind: ``"solve"`` or ``"mpc"``.
    """

    example: object
    problem: object
    plan: SolveResult
    metadata: dict
    kind: str


def load_plan(directory: str | Path) -> SavedPlan:
    """Reads a ``solve`` or ``mpc`` result directory as a :class:`SavedPlan`."""
    from .examples import get_example

    directory = Path(directory)
    if not (directory / MPC_JSON).is_file() and not (directory / MPC_NPZ).is_file():
        loaded = load_result(directory)
        return SavedPlan(loaded.example(), loaded.rebuild_problem(), loaded.result,
                         loaded.metadata, "solve")
    arrays, meta = load_mpc(directory)
    try:
        example = get_example(meta["example"])
        problem = example.rebuild(meta["params"])
    except (KeyError, TypeError) as exc:
        raise InputError(f"{directory / MPC_JSON} lacks the run's example or parameters") from exc
    us = arrays["us"]
    plan = SolveResult(arrays["xs"], us, arrays["gains"], np.zeros_like(us), float("nan"),
                       SolveStatus.CONVERGED, (), 0.0, problem.dynamics.state_space,
                       problem.u_lower.copy(), problem.u_upper.copy(),
                       float(arrays["time_step"]), float("nan"))
    try:
        _check_trajectory(plan)
    except InputError as exc:
        raise InputError(f"{directory / MPC_NPZ}: {exc}; run mpc again") from exc
    return SavedPlan(example, problem, plan, meta, "mpc")


def initial_inputs(directory: str | Path, problem) -> np.ndarray:
    """The inputs of a saved result, checked against ``problem`` (for ``solve --init``).

    A result with another time step is resampled onto this problem's (each input held over its
    own step), e.g. to refine a 10 ms plan at 5 ms.

    Returns:
        (problem.horizon, problem.nu) inputs.
    """
    saved = load_result(directory).result
    try:
        us = problem.inputs_from(saved.us, saved.time_step)
    except InputError as exc:
        raise InputError(f"--init {directory}: {exc}") from exc
    expected = (problem.horizon, problem.nu)
    if us.shape != expected:
        raise InputError(f"--init {directory}: inputs have shape {us.shape}, this problem needs "
                         f"{expected}")
    return us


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


def check_output_dir(path: str | Path, option: str = "--output") -> Path:
    """Checks, before any work, that ``path`` can become (or is) a writable directory.

    Nothing is created: the nearest existing ancestor is probed with a temporary file.

    Raises:
        InputError: ``path`` (or an ancestor) is a file, or the location is not writable.
    """
    path = Path(path)
    if path.exists() and not path.is_dir():
        raise InputError(f"{option} {path} exists and is not a directory")
    existing = path
    while not existing.exists() and existing != existing.parent:
        existing = existing.parent
    if not existing.is_dir():
        raise InputError(f"{option} {path}: {existing} is not a directory")
    try:
        fd, probe = tempfile.mkstemp(dir=existing, prefix=f".hydroilqr-probe.{os.getpid()}.",
                                     suffix=".tmp")
        os.close(fd)
        os.unlink(probe)
    except OSError as exc:
        raise InputError(f"{option} {path}: cannot write in {existing} "
                         f"({exc.strerror or one_line(exc)})") from exc
    return path


def check_output_file(path: str | Path, option: str = "--output") -> Path:
    """Checks, before any work, that a file can be written at ``path``."""
    path = Path(path)
    if path.is_dir():
        raise InputError(f"{option} {path} is a directory, not a file")
    check_output_dir(path.parent, option)
    return path
