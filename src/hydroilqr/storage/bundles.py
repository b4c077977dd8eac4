"""An npz archive of arrays and its JSON metadata as one checked pair (with attachments).

The JSON records the size and SHA-256 of the npz and of every attachment (a figure written in
the same batch), so a reader catches files mixed or damaged by any means (copied from another
run, truncated, corrupted); arrays never hold pickled objects.
"""

from __future__ import annotations

import hashlib
import io
import json
import platform
import zipfile
import zlib
from collections.abc import Sequence
from importlib import metadata
from pathlib import Path

import numpy as np

from hydroilqr.core.errors import InputError, one_line
from hydroilqr.core.result import SolveStatus
from hydroilqr.storage.atomic import directory_lock, recover


def versions() -> dict[str, str]:
    """Versions of Python and the libraries a result depends on."""
    out = {"python": platform.python_version(), "platform": platform.platform()}
    for pkg in ("hydroilqr", "drake", "numpy", "scipy"):
        try:
            out[pkg] = metadata.version(pkg)
        except metadata.PackageNotFoundError:
            out[pkg] = "unknown"
    return out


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
                 json_name: str, meta: dict, attachments: dict[str, bytes] | None = None
                 ) -> dict[Path, bytes]:
    """An npz + JSON pair (and ``attachments``, name -> bytes, in the same directory) for
    :func:`write_files_atomically`, the JSON recording each file's size and SHA-256 under
    ``"files"`` (checked by :func:`read_bundle`)."""
    directory = Path(directory)
    data = npz_bytes(arrays)
    files = {npz_name: data, **(attachments or {})}
    meta = {**meta, "files": {name: {"bytes": len(content),
                                     "sha256": hashlib.sha256(content).hexdigest()}
                              for name, content in files.items()}}
    return {**{directory / name: content for name, content in files.items()},
            directory / json_name: json_bytes(meta)}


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


def _check_manifest(directory: Path, json_path: Path, manifest) -> None:
    """Every file the JSON lists (the npz, attachments) is there with its size and SHA-256
    (files written before this was recorded list nothing: read as they are)."""
    if manifest is None:
        return
    if not isinstance(manifest, dict) or not all(
            isinstance(e, dict) and isinstance(n, str) and Path(n).name == n
            for n, e in manifest.items()):
        raise InputError(f"{json_path} has a damaged list of files")
    for name, entry in manifest.items():
        path = directory / name
        if not path.is_file():
            raise InputError(f"{path} is missing; {json_path} lists it as part of the result")
        data = path.read_bytes()
        if len(data) != entry.get("bytes") or hashlib.sha256(data).hexdigest() != entry.get(
                "sha256"):
            raise InputError(f"{path} does not match {json_path} (size or SHA-256 differ: "
                             "corrupted, or the two come from different writes)")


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
    if not directory.is_dir():
        return _read_bundle(directory, npz_name, json_name, fmt, required, remedy)
    with directory_lock(directory):  # no writer replaces the files between the two reads
        recover(directory)
        return _read_bundle(directory, npz_name, json_name, fmt, required, remedy)


def _read_bundle(directory: Path, npz_name: str, json_name: str, fmt: str | None,
                 required: Sequence[str], remedy: str) -> tuple[dict[str, np.ndarray], dict]:
    npz_path, json_path = directory / npz_name, directory / json_name
    missing = [p.name for p in (json_path, npz_path) if not p.is_file()]
    if missing:
        raise InputError(f"{' and '.join(missing)} not found in {directory}; {remedy}")
    try:
        meta = read_json(json_path)
        if fmt is not None and meta.get("format") != fmt:
            raise InputError(f"{json_path} is not a {fmt} file")
        _check_manifest(directory, json_path, meta.get("files"))
        arrays = read_npz(npz_path, required)
    except InputError as exc:
        raise InputError(f"{exc}; {remedy}") from exc
    return arrays, meta
