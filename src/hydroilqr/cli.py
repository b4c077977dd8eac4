"""The ``hydroilqr`` command line.

    hydroilqr solve cart-pole-wall [--modulus 2e6] [--solver default|vanilla] [--output DIR]
    hydroilqr sweep-modulus [--count 9 --min 1e4 --max 1e8 | --moduli 1e5,1e6] [--jobs 2]

Errors are reported as one line on stderr with exit status 2; no partial result file is written.
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Sequence
from concurrent.futures import ProcessPoolExecutor
from contextlib import nullcontext
from dataclasses import asdict
from pathlib import Path

import numpy as np

from .derivatives import DERIVATIVE_METHODS
from .dynamics import CONTACT_APPROXIMATIONS
from .errors import HydroIlqrError, InputError
from .examples import EXAMPLES, get_example
from .solver import ILQR, REGULARIZATIONS, SolverOptions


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


def _positive_float(text: str) -> float:
    try:
        value = float(text)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(f"expected a positive number, got {text!r}") from exc
    if not (np.isfinite(value) and value > 0):
        raise argparse.ArgumentTypeError(f"expected a positive number, got {text!r}")
    return value


def _float_list(text: str) -> list[float]:
    return [_positive_float(t) for t in text.split(",") if t.strip()]


def _add_solver_arguments(parser: argparse.ArgumentParser) -> None:
    g = parser.add_argument_group("solver")
    g.add_argument(
        "--solver",
        choices=("default", "vanilla"),
        default="default",
        help="default: this library's iLQR; vanilla: the paper's algorithm",
    )
    g.add_argument(
        "--derivatives",
        choices=DERIVATIVE_METHODS,
        default=None,
        help="dynamics Jacobians (default: forward for default, autodiff for vanilla)",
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
        type=_positive_int,
        default=1,
        help="worker processes for derivatives and line search (default 1)",
    )
    g.add_argument("--verbose", "-v", action="store_true", help="print a table row per iteration")


def _options(args: argparse.Namespace) -> SolverOptions:
    changes = {}
    if args.derivatives:
        changes["derivative_method"] = args.derivatives
    if args.regularization:
        changes["regularization"] = args.regularization
    if args.max_iterations:
        changes["max_iterations"] = args.max_iterations
    if getattr(args, "workers", 1) > 1:
        changes["workers"] = args.workers
    if args.solver == "vanilla":
        return SolverOptions.vanilla(**changes)
    return SolverOptions(**changes)


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of the ``hydroilqr`` command."""
    parser = _Parser(prog="hydroilqr", description=__doc__.split("\n\n")[0])
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)

    solve_p = sub.add_parser(
        "solve",
        help="solve one example problem and save the result",
        description="Solve one example problem and save the result.",
    )
    examples = solve_p.add_subparsers(
        dest="example", required=True, parser_class=_Parser, metavar="EXAMPLE"
    )
    for example in EXAMPLES.values():
        ex_p = examples.add_parser(
            example.name, help=example.description, description=example.description
        )
        example.add_arguments(ex_p)
        _add_solver_arguments(ex_p)
        ex_p.add_argument(
            "--output",
            "-o",
            type=Path,
            default=None,
            help=f"result directory (default results/{example.name})",
        )

    sweep_p = sub.add_parser(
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
    sweep_p.add_argument(
        "--jobs", type=_positive_int, default=1, help="solves run in parallel processes (default 1)"
    )
    _add_solver_arguments(sweep_p)
    sweep_p.add_argument(
        "--output",
        "-o",
        type=Path,
        default=Path("results/sweep-modulus"),
        help="output directory (default results/sweep-modulus)",
    )
    play_p = sub.add_parser("playback", help="execute a saved plan in a finer simulation",
                            description="Execute a saved plan open loop in a separate simulation "
                            "(1 ms steps by default) with PD+ or the plan's iLQR policy.")
    play_p.add_argument("result", type=Path, help="result directory written by 'solve'")
    play_p.add_argument("--controller", choices=("pd", "ilqr"), default="pd",
                        help="pd: PD+ on the joints (the paper); ilqr: the local feedback policy")
    play_p.add_argument("--speed", type=_positive_float, default=1.0,
                        help="execution speed relative to the plan, in (0, 1] (paper: 0.5)")
    play_p.add_argument("--standard", action="store_true",
                        help="run PD+ at half and full speed and the iLQR policy at full speed")
    play_p.add_argument("--time-step", type=_positive_float, default=0.001,
                        help="simulation step in s (default 0.001)")
    play_p.add_argument("--reference-period", type=_positive_float, default=None,
                        help="s between reference updates (default: one plan knot, dt / speed)")
    play_p.add_argument("--kp", type=float, default=500.0, help="PD+ stiffness (500)")
    play_p.add_argument("--kd", type=float, default=5.0, help="PD+ damping (5)")
    play_p.add_argument("--mismatch", type=_mismatch, default={},
                        help="model mismatch, e.g. mass=0.1,friction=-0.2,modulus=0.5 (+10 %% ...)")
    play_p.add_argument("--output", "-o", type=Path, default=None,
                        help="output directory (default RESULT/playback)")
    return parser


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


def _cmd_playback(args: argparse.Namespace) -> int:
    from .io import json_bytes, load_result, npz_bytes, write_files_atomically
    from .playback import PlaybackConfig, play
    from .plots import tracked_paths_png

    loaded = load_result(args.result)
    meta = loaded.metadata
    example = get_example(meta.get("example", ""))
    params = meta.get("problem", {}).get("metadata", {}).get("params")
    if params is None:
        raise InputError(f"{args.result} does not record its problem parameters")
    problem = example.rebuild(params)
    plan = loaded.result
    system = example.playback_system(problem, args.time_step, args.mismatch)
    configs = (
        [("PD+ half speed", PlaybackConfig("pd", 0.5, args.reference_period, args.kp, args.kd)),
         ("PD+ full speed", PlaybackConfig("pd", 1.0, args.reference_period, args.kp, args.kd)),
         ("iLQR policy", PlaybackConfig("ilqr", 1.0, args.reference_period, args.kp, args.kd))]
        if args.standard
        else [(f"{args.controller} x{args.speed:g}",
               PlaybackConfig(args.controller, args.speed, args.reference_period, args.kp,
                              args.kd))]
    )
    plan_points = example.tracked_point(problem, plan.xs)
    runs, report, arrays = {}, [], {}
    for i, (label, config) in enumerate(configs):
        run = play(plan, system, config)
        points = example.tracked_point(problem, run.xs)
        runs[label] = (run.times, points)
        entry = {"label": label, "controller": config.controller, "speed": config.speed,
                 "saturated_fraction": run.saturated_fraction}
        if points is not None:
            entry["final_discrepancy"] = float(np.linalg.norm(points[-1] - plan_points[-1]))
            entry["final_position"] = points[-1].tolist()
        report.append(entry)
        arrays.update({f"run{i}_times": run.times, f"run{i}_xs": run.xs, f"run{i}_us": run.us})
        print(json.dumps(entry))
    out = args.output or args.result / "playback"
    files = {out / "playback.npz": npz_bytes(arrays),
             out / "playback.json": json_bytes({"format": "hydroilqr-playback/1", "runs": report,
                                                "mismatch": args.mismatch,
                                                "time_step": args.time_step,
                                                "plan_final_position": None if plan_points is None
                                                else plan_points[-1].tolist()})}
    if plan_points is not None:
        target = meta.get("summary", {}).get("ball_target")
        files[out / "playback.png"] = tracked_paths_png(
            np.arange(len(plan_points)) * plan.time_step, plan_points,
            {k: v for k, v in runs.items() if v[1] is not None}, target,
            title=f"{example.name}: planned vs executed")
    write_files_atomically(files)
    print(json.dumps({"output": str(out)}))
    return 0


def _cmd_solve(args: argparse.Namespace) -> int:
    from .io import save_result
    from .plots import convergence_png
    from .progress import IterationTable

    example = get_example(args.example)
    options = _options(args)
    problem, us0 = example.build(args)
    callback = IterationTable(title=f"{example.name} ({args.solver})") if args.verbose else None
    with ILQR(options) as solver:
        result = solver.solve(problem, us0, callback=callback)
    summary = example.summarize(problem, result.xs, result.us)
    out = args.output or Path("results") / example.name
    png = convergence_png({args.solver: result}, title=example.name)
    save_result(
        out,
        result,
        problem,
        options,
        summary=summary,
        extra={"example": example.name, "command": sys.argv[1:]},
        attachments={"convergence.png": png},
    )
    print(
        json.dumps(
            {
                "example": example.name,
                "status": result.status.value,
                "cost": round(result.cost, 6),
                "iterations": result.iterations,
                "solve_time_s": round(result.solve_time, 3),
                "output": str(out),
                **{k: v for k, v in summary.items() if not isinstance(v, list)},
            }
        )
    )
    return 0


def _cmd_sweep(args: argparse.Namespace) -> int:
    from .io import json_bytes, versions, write_files_atomically
    from .plots import modulus_sweep_png
    from .progress import progress_bar
    from .sweeps import log_moduli, modulus_sweep, points_csv, tunnelling_onset

    options = _options(args)
    if args.jobs > 1 and options.workers > 1:
        raise InputError("use either --jobs (parallel solves) or --workers (parallel derivatives)")
    if args.moduli:
        moduli = np.array(sorted(args.moduli))
    else:
        if args.low >= args.high:
            raise InputError("--min must be smaller than --max")
        moduli = log_moduli(args.count, args.low, args.high)
    executor = ProcessPoolExecutor(args.jobs) if args.jobs > 1 else None
    with progress_bar() as bar, executor or nullcontext():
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
            json.dumps(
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


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point; returns the process exit status."""
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        if args.command == "solve":
            return _cmd_solve(args)
        if args.command == "sweep-modulus":
            return _cmd_sweep(args)
        if args.command == "playback":
            return _cmd_playback(args)
        raise InputError(f"unknown command {args.command!r}")
    except HydroIlqrError as exc:
        print(f"hydroilqr: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("hydroilqr: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
