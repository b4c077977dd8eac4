"""``hydroilqr sweep-modulus`` and ``hydroilqr sweep-kinova``: grids of independent solves,
fanned out over local processes or a Dask cluster."""

from __future__ import annotations

import argparse
import json
from dataclasses import asdict
from pathlib import Path

import numpy as np

from hydroilqr.cli.common import _json_line
from hydroilqr.cli.parser import (
    _add_executor_arguments,
    _add_solver_arguments,
    _float_list,
    _options,
    _positive_float,
    _positive_int,
)
from hydroilqr.core.errors import InputError
from hydroilqr.ilqr.options import SolverOptions


def add_parser(subparsers) -> None:
    """Declare ``sweep-modulus`` and ``sweep-kinova``."""
    sweep_p = subparsers.add_parser(
        "sweep-modulus",
        help="cart-pole-with-wall modulus sweep (Fig. 8)",
        description="Solve the cart-pole with wall at log-spaced tip moduli "
        "and plot maximum overlap and optimal cost (the paper's Fig. 8).",
    )
    sweep_p.add_argument("--count", type=_positive_int, default=9, help="number of moduli (9)")
    sweep_p.add_argument(
        "--min", dest="low", type=_positive_float, default=1e4, help="smallest modulus in Pa (1e4)"
    )
    sweep_p.add_argument(
        "--max", dest="high", type=_positive_float, default=1e8, help="largest modulus in Pa (1e8)"
    )
    sweep_p.add_argument(
        "--moduli",
        type=_float_list,
        default=None,
        help="explicit comma-separated moduli in Pa (overrides --count/--min/--max)",
    )
    _add_executor_arguments(sweep_p)
    _add_solver_arguments(sweep_p)
    sweep_p.add_argument(
        "--output",
        "-o",
        type=Path,
        default=Path("results/sweep-modulus"),
        help="output directory (default results/sweep-modulus)",
    )
    grid_p = subparsers.add_parser("sweep-kinova", help="Kinova scenarios x torque limits grid",
                                   description="Solve every Kinova-ball scenario with and/or "
                                   "without torque limits, fanned out over local processes or a "
                                   "Dask cluster.")
    grid_p.add_argument("--scenarios", default="forward,left,lift",
                        help="comma-separated scenarios (default forward,left,lift)")
    grid_p.add_argument("--limits", choices=("both", "on", "off"), default="both",
                        help="torque limits: both, on or off (default both)")
    _add_executor_arguments(grid_p)
    _add_solver_arguments(grid_p)
    grid_p.add_argument("--output", "-o", type=Path, default=Path("results/sweep-kinova"),
                        help="output directory (default results/sweep-kinova)")


def _check_scale_out(args: argparse.Namespace, options: SolverOptions) -> None:
    if options.workers > 1 and (args.jobs > 1 or args.executor == "dask"):
        raise InputError("use either parallel solves (--jobs/--executor) or --workers, not both")


def run_modulus(args: argparse.Namespace) -> int:
    """The cart-pole with wall at each modulus: sweep.csv, sweep.json, sweep.png."""
    from hydroilqr.storage.atomic import check_output_dir, write_files_atomically
    from hydroilqr.storage.bundles import json_bytes, versions
    from hydroilqr.tasks.sweeps import (
        log_moduli,
        modulus_sweep,
        open_executor,
        points_csv,
        tunnelling_onset,
    )
    from hydroilqr.viz.plots import modulus_sweep_png
    from hydroilqr.viz.progress import progress_bar

    options = _options(args)
    _check_scale_out(args, options)
    check_output_dir(args.output)
    if args.moduli:
        moduli = np.array(sorted(args.moduli))
    else:
        if args.low >= args.high:
            raise InputError("--min must be smaller than --max")
        moduli = log_moduli(args.count, args.low, args.high)
    with open_executor(args.executor, args.jobs, args.scheduler) as executor, progress_bar() as bar:
        task = bar.add_task("modulus sweep", total=len(moduli))
        points = modulus_sweep(
            moduli,
            options,
            args.contact_approximation,
            executor,
            on_done=lambda i, p: bar.advance(task),
        )
    onset = tunnelling_onset(points)
    png = modulus_sweep_png(
        [p.modulus for p in points],
        [p.max_overlap for p in points],
        [p.cost for p in points],
        [p.tunnelled for p in points],
        title=f"cart-pole with wall ({args.solver}, {args.contact_approximation})",
    )
    meta = {
        "format": "hydroilqr-sweep/1",
        "points": [asdict(p) for p in points],
        "tunnelling_onset_modulus": onset,
        "options": options.to_dict(),
        "contact_approximation": args.contact_approximation,
        "versions": versions(),
    }
    out = args.output
    write_files_atomically(
        {
            out / "sweep.csv": points_csv(points),
            out / "sweep.json": json_bytes(meta),
            out / "sweep.png": png,
        }
    )
    for p in points:
        print(
            _json_line(
                {
                    "modulus": p.modulus,
                    "cost": round(p.cost, 6),
                    "max_overlap": round(p.max_overlap, 6),
                    "tunnelled": p.tunnelled,
                    "iterations": p.iterations,
                    "status": p.status,
                }
            )
        )
    print(json.dumps({"tunnelling_onset_modulus": onset, "output": str(out)}))
    return 0


def run_kinova(args: argparse.Namespace) -> int:
    """Every Kinova-ball scenario with and/or without torque limits: grid.json."""
    from hydroilqr.core.errors import check_choice
    from hydroilqr.storage.atomic import check_output_dir, write_files_atomically
    from hydroilqr.storage.bundles import json_bytes, versions
    from hydroilqr.tasks.kinova_ball import SCENARIOS
    from hydroilqr.tasks.sweeps import kinova_grid, open_executor
    from hydroilqr.viz.progress import progress_bar

    scenarios = [s.strip() for s in args.scenarios.split(",") if s.strip()]
    for name in scenarios:
        check_choice("scenario", name, SCENARIOS)
    limits = {"both": [True, False], "on": [True], "off": [False]}[args.limits]
    options = _options(args)
    _check_scale_out(args, options)
    check_output_dir(args.output)
    with open_executor(args.executor, args.jobs, args.scheduler) as executor, progress_bar() as bar:
        task = bar.add_task("kinova grid", total=len(scenarios) * len(limits))
        rows = kinova_grid(scenarios, limits, options, executor,
                           on_done=lambda i, r: bar.advance(task))
    write_files_atomically({args.output / "grid.json": json_bytes(
        {"format": "hydroilqr-grid/1", "rows": rows, "options": options.to_dict(),
         "executor": args.executor, "versions": versions()})})
    keys = ("scenario", "torque_limits", "ball_error", "cost", "iterations", "solve_time",
            "max_torque_over_limit")
    for row in rows:
        print(_json_line({k: row[k] for k in keys}))
    print(json.dumps({"output": str(args.output)}))
    return 0
