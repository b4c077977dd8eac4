"""Exceptions and input validation.

Every error a user can cause is raised as a :class:`InputError` whose message is a single line
naming the problem; the CLI prints that line and exits non-zero.
"""

from __future__ import annotations

import numpy as np


class HydroIlqrError(Exception):
    """Base class of every error raised on purpose by hydroilqr."""


class InputError(HydroIlqrError, ValueError):
    """Bad user input: wrong shape, non-finite value, bad weight, unknown name, missing file."""


class DynamicsError(HydroIlqrError, RuntimeError):
    """Drake failed to advance the system (e.g. the contact solver did not converge)."""


class HydroIlqrWarning(UserWarning):
    """Something the user should know that is not an error (the CLI prints it as one line)."""


def one_line(exc: BaseException, limit: int = 300) -> str:
    """An exception's message folded onto one line (Drake's messages span several)."""
    text = " ".join(str(exc).split()) or type(exc).__name__
    return text if len(text) <= limit else text[: limit - 3] + "..."


#: Deepest nesting of lists :func:`real_array` reads (numpy's own limit is 64 dimensions).
MAX_NESTING = 32
_REAL_KINDS = frozenset("iuf")


def real_array(name: str, value) -> np.ndarray:
    """``value`` (a number, nested lists of numbers or a numeric array) as a float array.

    Stricter than ``np.asarray(value, dtype=float)``, which reads ``True`` as 1 and ``"0.5"``
    as 0.5: a boolean, a string or any other non-number anywhere in ``value`` is an error.

    Raises:
        InputError: ``"<name> must be numeric, got <the first non-number>"``.
    """
    if isinstance(value, np.ndarray) and value.dtype.kind in _REAL_KINDS:
        return value.astype(float, copy=False)  # the common case, checked at no cost
    stack = [(value, 0)]
    while stack:  # iterative: a hostile file may nest thousands deep
        item, depth = stack.pop()
        if isinstance(item, list | tuple):
            if depth >= MAX_NESTING:
                raise InputError(f"{name} is nested more than {MAX_NESTING} lists deep")
            stack.extend((v, depth + 1) for v in item)
        elif isinstance(item, np.ndarray) or hasattr(item, "__array__"):
            kind = np.asarray(item).dtype  # numpy arrays and array-likes (other libraries')
            if kind.kind not in _REAL_KINDS:
                raise InputError(f"{name} must be numeric, got an array of {kind}")
        elif isinstance(item, bool | np.bool_) or not isinstance(
                item, int | float | np.integer | np.floating):
            raise InputError(f"{name} must be numeric, got {brief(item)}")
    try:
        return np.asarray(value, dtype=float)
    except (TypeError, ValueError, OverflowError) as exc:  # ragged lists, ints beyond float
        raise InputError(f"{name} must be a regular array of numbers ({one_line(exc, 80)})"
                         ) from exc


def as_vector(name: str, value, size: int | None = None) -> np.ndarray:
    """Returns ``value`` as a finite float vector, optionally of length ``size``."""
    arr = real_array(name, value)
    if arr.ndim == 0:
        arr = arr.reshape(1)
    if arr.ndim != 1:
        raise InputError(f"{name} must be a vector, got shape {arr.shape}")
    if size is not None and arr.shape[0] != size:
        raise InputError(f"{name} must have length {size}, got {arr.shape[0]}")
    if not np.all(np.isfinite(arr)):
        raise InputError(f"{name} contains NaN or inf")
    return arr


def as_array(name: str, value, shape: tuple[int, ...]) -> np.ndarray:
    """Returns ``value`` as a finite float array of exactly ``shape``."""
    arr = real_array(name, value)
    if arr.shape != tuple(shape):
        raise InputError(f"{name} must have shape {tuple(shape)}, got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise InputError(f"{name} contains NaN or inf")
    return arr


#: Largest magnitude of a weight entry :func:`as_weight` accepts.
MAX_WEIGHT = 1e150


def as_weight(name: str, value, size: int, *, definite: bool = False) -> np.ndarray:
    """Returns a symmetric positive semi-definite (or definite) ``size`` x ``size`` weight.

    A vector is read as the diagonal, a scalar as a multiple of the identity.
    """
    arr = real_array(name, value)
    if arr.ndim == 0:
        arr = float(arr) * np.eye(size)
    elif arr.ndim == 1:
        if arr.shape[0] != size:
            raise InputError(f"{name} diagonal must have length {size}, got {arr.shape[0]}")
        arr = np.diag(arr)
    arr = as_array(name, arr, (size, size))
    scale = max(1.0, float(np.max(np.abs(arr)))) if arr.size else 1.0
    if scale > MAX_WEIGHT:
        # Beyond this a cost dx' W dx (and its sum over knots) overflows to inf.
        raise InputError(f"{name} entries must be at most {MAX_WEIGHT:.0e} in magnitude, got "
                         f"{scale:.3g}")
    if not np.allclose(arr, arr.T, rtol=0.0, atol=1e-12 * scale):
        raise InputError(f"{name} must be symmetric")
    arr = 0.5 * (arr + arr.T)
    try:
        eig_min = float(np.min(np.linalg.eigvalsh(arr / scale))) * scale if size else 0.0
    except np.linalg.LinAlgError as exc:
        raise InputError(f"{name}: its eigenvalues could not be computed ({exc})") from exc
    if definite and eig_min <= 0.0:
        raise InputError(f"{name} must be positive definite (smallest eigenvalue {eig_min:.3g})")
    if eig_min < -1e-10 * scale:
        raise InputError(
            f"{name} must be positive semi-definite (smallest eigenvalue {eig_min:.3g})"
        )
    return arr


def real_number(name: str, value) -> float:
    """``value`` as a float; InputError for anything but a real number (bool excluded)."""
    if isinstance(value, bool | np.bool_) or not isinstance(
        value, int | float | np.integer | np.floating
    ):
        raise InputError(f"{name} must be a number, got {brief(value)}")
    return float(value)


def positive_int(name: str, value) -> int:
    """``value`` as an int >= 1 (a numpy integer too, never a bool); else a one-line error.

    Raises:
        InputError: ``"<name> must be a positive integer, got <value>"``.
    """
    if isinstance(value, bool | np.bool_) or not isinstance(value, int | np.integer) or value < 1:
        raise InputError(f"{name} must be a positive integer, got {brief(value)}")
    return int(value)


def check_choice(name: str, value: str, choices) -> str:
    """Returns ``value`` if it is one of ``choices``; otherwise raises a one-line error."""
    choices = tuple(choices)
    if not isinstance(value, str) or value not in choices:
        raise InputError(f"unknown {name} {brief(value)}; choose one of: {', '.join(choices)}")
    return value


def brief(value, limit: int = 60) -> str:
    """``repr(value)`` on one short line, for error messages about arbitrary user values."""
    text = " ".join(repr(value).split())
    return text if len(text) <= limit else text[: limit - 3] + "..."


def normalized(space, name: str, x: np.ndarray) -> np.ndarray:
    """``space.normalize(x)`` for a finite x; a zero quaternion (no rotation) is an InputError."""
    with np.errstate(divide="ignore", invalid="ignore"):
        out = space.normalize(x)
    if not np.all(np.isfinite(out)):
        raise InputError(f"{name} has a zero quaternion (a unit quaternion is w, x, y, z)")
    return out
