"""The parser pieces every command shares: the one-line-error parser, argument types, the
solver and scale-out flag groups, and the translation of those flags into ``SolverOptions``.

Nothing here imports matplotlib or Drake's renderer, so ``--help`` stays fast.
"""

from __future__ import annotations

import argparse
import os
from dataclasses import fields

import numpy as np

from hydroilqr.core.errors import InputError, check_choice
from hydroilqr.derivatives.methods import DERIVATIVE_METHODS
from hydroilqr.ilqr.options import KEYPOINT_MODES, REGULARIZATIONS, STRATEGIES, SolverOptions
from hydroilqr.model.dynamics import CONTACT_APPROXIMATIONS

# Results are identical for any worker count, so the command uses the cores it has.
DEFAULT_WORKERS = max(1, min(os.cpu_count() or 1, 8))
#: Figure file formats (plots.FORMATS; not imported here, so --help needs no matplotlib).
FIGURE_FORMATS = ("png", "svg", "pdf")


class _Parser(argparse.ArgumentParser):
    """argparse with one-line errors (no usage dump) and exit status 2."""

    def error(self, message: str):
        self.exit(2, f"{self.prog}: error: {message} (see --help)\n")


def _positive_int(text: str) -> int:
    try:
        value = int(text)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(f"expected a positive integer, got {text!r}") from exc
    if value < 1:
        raise argparse.ArgumentTypeError(f"expected a positive integer, got {text!r}")
    return value


def _nonnegative_int(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        value = -1
    if value < 0:
        raise argparse.ArgumentTypeError(f"expected an integer >= 0, got {text!r}")
    return value


# More processes than this only thrash: each holds its own Drake system (~160 MB).
MAX_WORKERS = 4 * (os.cpu_count() or 1)


def _workers(text: str) -> int:
    value = _positive_int(text)
    if value > MAX_WORKERS:
        raise argparse.ArgumentTypeError(_too_many_workers(value))
    return value


def _too_many_workers(value: int) -> str:
    return (f"{value} processes on {os.cpu_count() or 1} cores: at most {MAX_WORKERS} "
            "(4 per core) are allowed")


def _positive_float(text: str) -> float:
    return _finite_float(text, lambda v: v > 0, "a positive number")


def _nonnegative_float(text: str) -> float:
    return _finite_float(text, lambda v: v >= 0, "a number >= 0")


def _finite_float(text: str, valid, what: str) -> float:
    try:
        value = float(text)
    except ValueError:
        value = float("nan")
    if not (np.isfinite(value) and valid(value)):
        raise argparse.ArgumentTypeError(f"expected {what}, got {text!r}")
    return value


#: Largest --push velocity change, m/s (a shove, not a launch: the recovery is what is measured).
MAX_PUSH = 100.0


def _push(text: str) -> tuple[float, float]:
    try:
        values = [float(t) for t in text.split(",")]
    except ValueError:
        values = []
    if (len(values) != 2 or not all(np.isfinite(values)) or values[0] < 0
            or abs(values[1]) > MAX_PUSH):
        raise argparse.ArgumentTypeError(f"expected T,VY (time >= 0 s, velocity within "
                                         f"+-{MAX_PUSH:g} m/s), got {text!r}")
    return values[0], values[1]


def _float_list(text: str) -> list[float]:
    return [_positive_float(t) for t in text.split(",") if t.strip()]


def _mismatch(text: str) -> dict[str, float]:
    out = {}
    for item in filter(None, (t.strip() for t in text.split(","))):
        key, sep, value = item.partition("=")
        if not sep:
            raise argparse.ArgumentTypeError(f"expected name=fraction, got {item!r}")
        try:
            out[key.strip()] = float(value)
        except ValueError as exc:
            raise argparse.ArgumentTypeError(f"expected a number in {item!r}") from exc
        if not np.isfinite(out[key.strip()]) or out[key.strip()] <= -1.0:
            raise argparse.ArgumentTypeError(f"mismatch fraction must be > -1, got {item!r}")
    return out


def _add_solver_arguments(parser: argparse.ArgumentParser) -> None:
    g = parser.add_argument_group("solver")
    g.add_argument(
        "--solver",
        choices=("default", "vanilla"),
        default="default",
        help="default: this library's iLQR; vanilla: the paper's algorithm",
    )
    g.add_argument(
        "--strategy",
        choices=STRATEGIES,
        default=None,
        help="portfolio (default): this solver, the paper's algorithm and (small problems) "
        "keypoint scouts side by side, losers cut, the lowest cost kept; single: this solver "
        "alone (vanilla: always single)",
    )
    g.add_argument(
        "--derivatives",
        choices=DERIVATIVE_METHODS,
        default=None,
        help="dynamics Jacobians (default: auto, forward differences below 10 partials "
        "ndx + nu and autodiff from there on; vanilla: autodiff)",
    )
    g.add_argument(
        "--regularization",
        choices=REGULARIZATIONS,
        default=None,
        help="regularization of the backward pass (default: control; vanilla: none)",
    )
    g.add_argument(
        "--max-iterations",
        type=_positive_int,
        default=None,
        help="iteration limit (default 100; vanilla 1000)",
    )
    g.add_argument(
        "--contact-approximation",
        choices=CONTACT_APPROXIMATIONS,
        default="lagged",
        help="Drake discrete contact solver (default lagged)",
    )
    g.add_argument(
        "--workers",
        type=_workers,
        default=None,
        help=f"worker processes for derivatives and line search (default {DEFAULT_WORKERS}, "
        "the cores here, or 1 when solves already run in parallel; 1 runs serially)",
    )
    g.add_argument("--keypoints", choices=KEYPOINT_MODES, default="off",
                   help="Jacobians only at keypoints: off (default), interval or adaptive")
    g.add_argument("--keypoint-interval", type=_positive_int, default=5,
                   help="knots between keypoints (5)")
    g.add_argument("--keypoint-tolerance", type=_positive_float, default=0.1,
                   help="relative interpolation error at a segment's midpoint that "
                   "bisects it (adaptive; 0.1)")
    g.add_argument("--option", action="append", default=[], metavar="NAME=VALUE",
                   help="set any SolverOptions field, e.g. --option mu_init=1 --option "
                   "rel_cost_tolerance=1e-3 (repeatable; applied last)")
    g.add_argument("--verbose", "-v", action="store_true", help="print a table row per iteration")


def _add_executor_arguments(parser: argparse.ArgumentParser) -> None:
    g = parser.add_argument_group("scale-out")
    g.add_argument("--executor", choices=("local", "dask"), default="local",
                   help="where the independent solves run (default local)")
    g.add_argument("--jobs", type=_workers, default=1,
                   help="local processes, or LocalCluster workers for dask (default 1)")
    g.add_argument("--scheduler", default=None,
                   help="address of a running Dask scheduler, e.g. tcp://10.0.0.5:8786")


def _options(args: argparse.Namespace) -> SolverOptions:
    changes = {}
    if args.derivatives:
        changes["derivative_method"] = args.derivatives
    if args.regularization:
        changes["regularization"] = args.regularization
    if args.max_iterations:
        changes["max_iterations"] = args.max_iterations
    if args.strategy and args.solver != "vanilla":
        changes["strategy"] = args.strategy
    parallel_solves = getattr(args, "jobs", 1) > 1 or getattr(args, "executor", "") == "dask"
    workers = args.workers or (1 if parallel_solves else DEFAULT_WORKERS)
    if workers > 1 and args.solver != "vanilla":  # the baseline stays serial
        changes["workers"] = workers
    if args.keypoints != "off":
        changes.update(keypoints=args.keypoints, keypoint_interval=args.keypoint_interval,
                       keypoint_tolerance=args.keypoint_tolerance)
    changes.update(_option_overrides(args.option))
    if args.solver == "vanilla":
        return SolverOptions.vanilla(**changes)
    return SolverOptions(**changes)


def _option_overrides(items: list[str]) -> dict:
    """``--option NAME=VALUE`` pairs, each converted to its SolverOptions field's type."""
    defaults = SolverOptions()
    names = [f.name for f in fields(SolverOptions)]
    out = {}
    for item in items:
        name, sep, text = item.partition("=")
        name, text = name.strip(), text.strip()
        if not sep or not name or not text:
            raise InputError(f"--option needs NAME=VALUE, got {item!r}")
        check_choice("solver option", name, names)
        kind = type(getattr(defaults, name))
        try:
            if kind is bool:
                if text.lower() not in ("true", "false", "1", "0"):
                    raise ValueError(text)
                value = text.lower() in ("true", "1")
            elif kind is int:
                value = int(text)
            elif kind is float:
                value = float(text)
            else:
                value = text
        except ValueError:
            raise InputError(f"--option {name}: {text!r} is not a valid {kind.__name__}") from None
        if name == "workers" and value > MAX_WORKERS:  # the cap --workers has
            raise InputError(f"--option workers={value}: {_too_many_workers(value)}")
        out[name] = value
    return out
