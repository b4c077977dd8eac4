"""``hydroilqr figure KIND RESULT...``: the paper's figures from saved results (Fig. 9's
seconds per iteration, Fig. 4's base velocity)."""

from __future__ import annotations

import argparse
import json
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from hydroilqr.cli.common import _load_trajectory
from hydroilqr.cli.parser import FIGURE_FORMATS
from hydroilqr.core.errors import InputError


def add_parser(subparsers) -> None:
    """Declare ``figure``."""
    fig_p = subparsers.add_parser("figure", help="paper figures from saved results",
                                  description="iteration-times: box plot of seconds per "
                                  "iteration (Fig. 9); base-velocity: forward velocity vs desired "
                                  "(Fig. 4).")
    fig_p.add_argument("kind", choices=("iteration-times", "base-velocity"))
    fig_p.add_argument("results", type=Path, nargs="+", help="result directories")
    fig_p.add_argument("--output", "-o", type=Path, required=True,
                       help="figure file to write (its format: --format)")
    fig_p.add_argument("--format", choices=FIGURE_FORMATS, default=None,
                       help="png (150 dpi), svg or pdf (default: from the output's suffix, "
                       "else png)")


def _iteration_samples(directories: Sequence[Path]) -> dict[str, np.ndarray]:
    """Seconds of every iteration per result (see io.iteration_samples)."""
    from hydroilqr.storage.results import iteration_samples

    return iteration_samples(directories)


def run(args: argparse.Namespace) -> int:
    """Write the figure file (its format from --format or the output's suffix)."""
    from hydroilqr.storage.atomic import check_output_file, write_files_atomically
    from hydroilqr.viz.plots import base_velocity_png, iteration_time_boxplot_png

    check_output_file(args.output)
    fmt = args.format or (args.output.suffix.lower().lstrip(".")
                          if args.output.suffix.lower().lstrip(".") in FIGURE_FORMATS else "png")
    if args.kind == "iteration-times":
        samples = _iteration_samples(args.results)
        png = iteration_time_boxplot_png(samples, title="seconds per iteration", fmt=fmt)
    else:
        runs = {}
        for directory in args.results:
            example, problem, xs, dt, meta = _load_trajectory(directory)
            if not problem.dynamics.state_space.quaternion_starts:
                raise InputError(f"figure base-velocity needs a floating-base result; {directory} "
                                 f"({example.name}) has a fixed base")
            nq = problem.dynamics.state_space.nq
            v_des = meta.get("params", {}).get("v_des", 0.0)
            runs[f"v_des {v_des:g}"] = (np.arange(len(xs)) * dt, xs[:, nq + 3], v_des)
        png = base_velocity_png(runs, title="forward base velocity", fmt=fmt)
    write_files_atomically({args.output: png})
    print(json.dumps({"figure": str(args.output)}))
    return 0
