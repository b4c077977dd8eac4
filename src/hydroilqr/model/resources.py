"""Locating model files: Drake's bundled resources and the user's own files."""

from __future__ import annotations

from pathlib import Path

from pydrake.common import FindResourceOrThrow

from hydroilqr.core.errors import InputError


def drake_resource(path: str) -> str:
    """Absolute path of a file shipped with the Drake wheel (e.g. ``drake/examples/...``)."""
    try:
        return FindResourceOrThrow(path)
    except RuntimeError as exc:
        raise InputError(f"Drake resource not found: {path}") from exc


def model_file(path: str | Path) -> Path:
    """A user's URDF/SDF path, checked to exist and to have a model-file suffix."""
    p = Path(path).expanduser()
    if not p.is_file():
        raise InputError(f"model file not found: {p}")
    if not p.name.lower().endswith((".urdf", ".sdf", ".xml", ".dmd.yaml")):
        raise InputError(f"unsupported model file type {p.suffix!r}: {p}")
    return p
