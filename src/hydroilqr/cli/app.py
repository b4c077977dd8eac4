"""The ``hydroilqr`` command line.

    hydroilqr solve cart-pole-wall [--modulus 2e6] [--solver default|vanilla] [--output DIR]
    hydroilqr sweep-modulus [--count 9 --min 1e4 --max 1e8 | --moduli 1e5,1e6] [--jobs 2]

Errors are reported as one line on stderr with exit status 2; no partial result file is written.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import signal
import sys
import threading
import warnings
from collections.abc import Sequence
from dataclasses import asdict, fields
from pathlib import Path

import numpy as np

from hydroilqr.control.receding import FEEDBACK_RATES
from hydroilqr.core.errors import (
    HydroIlqrError,
    HydroIlqrWarning,
    InputError,
    check_choice,
    one_line,
)
from hydroilqr.derivatives.methods import DERIVATIVE_METHODS
from hydroilqr.ilqr.solver import ILQR, KEYPOINT_MODES, REGULARIZATIONS, STRATEGIES, SolverOptions
from hydroilqr.model.dynamics import CONTACT_APPROXIMATIONS
from hydroilqr.tasks import EXAMPLES, get_example
from hydroilqr.tasks.base import Example
from hydroilqr.tasks.benchmark import EXAMPLE_CASES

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


# More processes than this only thrash: each holds its own Drake system (~160 MB).
MAX_WORKERS = 4 * (os.cpu_count() or 1)


def _workers(text: str) -> int:
    value = _positive_int(text)
    if value > MAX_WORKERS:
        raise argparse.ArgumentTypeError(
            f"{value} processes on {os.cpu_count() or 1} cores: at most {MAX_WORKERS} "
            "(4 per core) are allowed")
    return value


def _positive_float(text: str) -> float:
    try:
        value = float(text)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(f"expected a positive number, got {text!r}") from exc
    if not (np.isfinite(value) and value > 0):
        raise argparse.ArgumentTypeError(f"expected a positive number, got {text!r}")
    return value


def _push(text: str) -> tuple[float, float]:
    try:
        values = [float(t) for t in text.split(",")]
    except ValueError:
        values = []
    if len(values) != 2 or not all(np.isfinite(values)) or values[0] < 0:
        raise argparse.ArgumentTypeError(f"expected T,VY (time >= 0 s, velocity m/s), got "
                                         f"{text!r}")
    return values[0], values[1]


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
        "--strategy",
        choices=STRATEGIES,
        default=None,
        help="portfolio (default): this solver and the paper's algorithm side by side, the "
        "lower cost kept; single: this solver alone (vanilla: always single)",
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
        out[name] = value
    return out


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of the ``hydroilqr`` command."""
    parser = _Parser(prog="hydroilqr", description=__doc__.split("\n\n")[0])
    parser.add_argument("--debug", action="store_true",
                        help="show the traceback of an unexpected error (or HYDROILQR_DEBUG=1)")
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
            "--init",
            type=Path,
            default=None,
            metavar="RESULT_DIR",
            help="warm start from the inputs of a saved result (same horizon and inputs)",
        )
        ex_p.add_argument(
            "--seek-contact", action="append", default=[], metavar="BODY_A,BODY_B",
            help="first solve a stage that also prices the gap between these bodies until they "
            "touch (repeatable; 'world' for geometry welded to the world)",
        )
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
    _add_executor_arguments(sweep_p)
    _add_solver_arguments(sweep_p)
    sweep_p.add_argument(
        "--output",
        "-o",
        type=Path,
        default=Path("results/sweep-modulus"),
        help="output directory (default results/sweep-modulus)",
    )
    grid_p = sub.add_parser("sweep-kinova", help="Kinova scenarios x torque limits grid",
                            description="Solve every Kinova-ball scenario with and/or without "
                            "torque limits, fanned out over local processes or a Dask cluster.")
    grid_p.add_argument("--scenarios", default="forward,left,lift",
                        help="comma-separated scenarios (default forward,left,lift)")
    grid_p.add_argument("--limits", choices=("both", "on", "off"), default="both",
                        help="torque limits: both, on or off (default both)")
    _add_executor_arguments(grid_p)
    _add_solver_arguments(grid_p)
    grid_p.add_argument("--output", "-o", type=Path, default=Path("results/sweep-kinova"),
                        help="output directory (default results/sweep-kinova)")

    mpc_p = sub.add_parser("mpc", help="receding-horizon run (gait discovery)",
                           description="Solve a window, execute its first steps, shift and warm "
                           "start, again and again; checkpoints after every resolve.")
    mpc_examples = mpc_p.add_subparsers(dest="example", required=True, parser_class=_Parser,
                                        metavar="EXAMPLE")
    for example in EXAMPLES.values():
        if type(example).receding_horizon is Example.receding_horizon:
            continue
        text = example.mpc_description or example.description
        ex_p = mpc_examples.add_parser(example.name, help=text, description=text)
        example.add_arguments(ex_p)
        ex_p.add_argument("--resolves", type=_positive_int, default=100,
                          help="number of windows solved (100)")
        ex_p.add_argument("--shift", type=_positive_int, default=4,
                          help="steps executed per resolve (4)")
        ex_p.add_argument("--first-iterations", type=_positive_int, default=None, metavar="N",
                          help="iteration cap of the first window, solved from the initial "
                          "guess (default: --max-iterations)")
        ex_p.add_argument("--resume", action="store_true",
                          help="continue an interrupted run from its checkpoint in --output")
        ex_p.add_argument("--no-progress", action="store_true", help="no progress bar")
        ex_p.add_argument("--execute-time-step", type=_positive_float, default=None,
                          metavar="DT", help="execute each window's first steps on the scene "
                          "simulated at DT s (e.g. 0.001; must divide the planning step): MPC "
                          "in the loop against a finer simulation (default: the planning "
                          "model)")
        ex_p.add_argument("--feedback", choices=FEEDBACK_RATES, default="step",
                          help="with --execute-time-step: the policy reads the state at every "
                          "simulated step (step, default: a controller at the simulation's "
                          "rate) or at each planning knot, holding its command in between "
                          "(knot; what runs before this option did)")
        ex_p.add_argument("--filmstrip", type=_positive_int, default=None, metavar="K",
                          help="also write filmstrip.png beside gait.png and velocity.png: K "
                          "knots evenly spaced over the run, side by side (the paper's Fig. 3; "
                          "needs Drake's VTK renderer; default: none, 'view --filmstrip' "
                          "writes one later)")
        ex_p.add_argument("--push", type=_push, default=None, metavar="T,VY",
                          help="at T s add VY m/s to the base's sideways (world y) velocity in "
                          "the executed simulation, unknown to the planner; mpc.json reports "
                          "the recovery (default: no push)")
        _add_solver_arguments(ex_p)
        ex_p.add_argument("--output", "-o", type=Path, default=None,
                          help=f"output directory (default results/{example.name}-mpc)")

    view_p = sub.add_parser("view", help="Meshcat playback of a result (HTML, live, PNGs)",
                            description="Show a saved trajectory in Meshcat with the hydroelastic "
                            "contact surfaces: a standalone HTML file, a live server, snapshots.")
    view_p.add_argument("result", type=Path, help="result directory (solve or mpc)")
    view_p.add_argument("--html", type=Path, default=None,
                        help="HTML file to write (default RESULT/view.html)")
    view_p.add_argument("--live", action="store_true",
                        help="also play it in a live Meshcat server (prints the URL)")
    view_p.add_argument("--loops", type=_positive_int, default=1, help="live repetitions (1)")
    view_p.add_argument("--snapshots", type=str, default=None,
                        help="comma-separated knots to render as PNG (e.g. 0,25,49): bodies, "
                        "contact surfaces by pressure, target, time")
    view_p.add_argument("--camera", type=str, default=None,
                        help="view: side, front, top, iso or AZIMUTH,ELEVATION[,DISTANCE] "
                        "(degrees, m; framed on the scene when no distance; default: the "
                        "example's, e.g. side-on for the cart-pole)")
    view_p.add_argument("--filmstrip", type=_positive_int, default=None, metavar="K",
                        help="also write RESULT/filmstrip.png: K knots side by side (the "
                        "--snapshots knots if given)")
    view_p.add_argument("--video", type=Path, default=None,
                        help="also write a video of every knot: .gif (Pillow) or .mp4 "
                        "(needs the 'video' extra: imageio with its ffmpeg)")
    view_p.add_argument("--format", choices=FIGURE_FORMATS, default="png",
                        help="filmstrip file format (png at 150 dpi, or vector svg/pdf)")

    fig_p = sub.add_parser("figure", help="paper figures from saved results",
                           description="iteration-times: box plot of seconds per iteration "
                           "(Fig. 9); base-velocity: forward velocity vs desired (Fig. 4).")
    fig_p.add_argument("kind", choices=("iteration-times", "base-velocity"))
    fig_p.add_argument("results", type=Path, nargs="+", help="result directories")
    fig_p.add_argument("--output", "-o", type=Path, required=True,
                       help="figure file to write (its format: --format)")
    fig_p.add_argument("--format", choices=FIGURE_FORMATS, default=None,
                       help="png (150 dpi), svg or pdf (default: from the output's suffix, "
                       "else png)")

    bench_p = sub.add_parser("benchmark", help="default solver vs the paper's algorithm, timed",
                             description="Every example: the paper's algorithm (serial "
                             "autodiff) and the default solver in the same run, per-phase "
                             "times, worker scaling; JSON lines and a Fig. 9 box plot.")
    bench_p.add_argument("--workers", type=_workers, default=None,
                         help="worker processes of the default solver (default: all cores; "
                         "--suite: 2, for both solvers)")
    bench_p.add_argument("--cases", default=None,
                         help=f"comma-separated cases (default {','.join(EXAMPLE_CASES)}); "
                         "with --suite: globs on case names, e.g. 'cart-pole-*,pusher-*'")
    bench_p.add_argument("--suite", choices=("robustness",), default=None,
                         help="robustness: the fixed grid of untuned problems, default vs "
                         "vanilla on the same workers (see hydroilqr.robustness)")
    bench_p.add_argument("--holdout-seed", type=int, default=None, metavar="SEED",
                         help="with --suite: cart-pole and pusher cases drawn from the grid's "
                         "ranges with this seed instead (a held-out check)")
    bench_p.add_argument("--quick", action="store_true",
                         help="with --suite: a two-case smoke subset at short horizons")
    bench_p.add_argument("--solver-options", type=Path, default=None, metavar="JSON",
                         help="with --suite: SolverOptions fields of the candidate (a JSON "
                         "object, e.g. a result.json's 'options'); --option applies last")
    bench_p.add_argument("--option", action="append", default=[], metavar="NAME=VALUE",
                         help="with --suite: set a SolverOptions field of the candidate")
    bench_p.add_argument("--resolves", type=_positive_int, default=10,
                         help="receding-horizon windows of the mini-cheetah case (10)")
    bench_p.add_argument("--no-scaling", action="store_true", help="skip the worker scaling")
    bench_p.add_argument("--output", "-o", type=Path, default=Path("results/benchmark"),
                         help="output directory (default results/benchmark)")

    play_p = sub.add_parser("playback", help="execute a saved plan in a finer simulation",
                            description="Execute a saved plan open loop in a separate simulation "
                            "(1 ms steps by default) with PD+ or the plan's iLQR policy.")
    play_p.add_argument("result", type=Path,
                        help="result directory written by 'solve' or 'mpc' (an mpc run replays "
                        "its executed trajectory with the gains it applied)")
    play_p.add_argument("--controller", choices=("pd", "ilqr", "mpc"), default="pd",
                        help="pd: PD+ on the joints (the paper); ilqr: the local feedback policy; "
                        "mpc: that policy replanned in the loop (shrinking horizon, speed 1)")
    play_p.add_argument("--speed", type=_positive_float, default=1.0,
                        help="execution speed relative to the plan, in (0, 1] (paper: 0.5)")
    play_p.add_argument("--standard", action="store_true",
                        help="run PD+ at half and full speed and the iLQR policy at full speed")
    play_p.add_argument("--mpc", action="store_true",
                        help="also run MPC in the loop (with --standard: a fourth run)")
    play_p.add_argument("--replan-every", type=_positive_int, default=5,
                        help="mpc: plan knots executed between replans (5)")
    play_p.add_argument("--mpc-iterations", type=_positive_int, default=5,
                        help="mpc: iteration cap of each replan (5)")
    play_p.add_argument("--workers", type=_workers, default=None,
                        help=f"mpc: solver worker processes (default {DEFAULT_WORKERS})")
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
    play_p.add_argument("--format", choices=FIGURE_FORMATS, default="png",
                        help="format of the playback figure: png (150 dpi), svg or pdf")
    play_p.add_argument("--shared-scale", action="store_true",
                        help="one metres-per-height scale on the x/y/z panels (an 8 mm drift "
                        "then looks smaller than an 11 cm push)")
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
    from hydroilqr.control.playback import PlaybackConfig, play
    from hydroilqr.storage.atomic import check_output_dir, write_files_atomically
    from hydroilqr.storage.bundles import json_bytes, npz_bytes
    from hydroilqr.tasks.saved import load_plan
    from hydroilqr.viz.plots import tracked_paths_png

    saved = load_plan(args.result)
    example, problem, plan, meta = saved.example, saved.problem, saved.plan, saved.metadata
    out = check_output_dir(args.output or args.result / "playback")
    _check_divides("--time-step", args.time_step, plan.time_step)
    system = example.playback_system(problem, args.time_step, args.mismatch)

    def make_config(controller: str, speed: float) -> PlaybackConfig:
        return PlaybackConfig(controller, speed, args.reference_period, args.kp, args.kd,
                              replan_every=args.replan_every,
                              max_iterations=args.mpc_iterations)

    configs = ([("PD+ half speed", make_config("pd", 0.5)),
                ("PD+ full speed", make_config("pd", 1.0)),
                ("iLQR policy", make_config("ilqr", 1.0))] if args.standard
               else [(f"{args.controller} x{args.speed:g}",
                      make_config(args.controller, args.speed))])
    if args.mpc and all(c.controller != "mpc" for _, c in configs):
        configs.append(("MPC in the loop", make_config("mpc", 1.0)))
    plan_points = example.tracked_point(problem, plan.xs)
    space = problem.dynamics.state_space
    runs, report, arrays = {}, [], {}
    replans = any(c.controller == "mpc" for _, c in configs)
    with (ILQR(SolverOptions(workers=args.workers or DEFAULT_WORKERS)) if replans
          else contextlib.nullcontext()) as solver:
        played = [(label, c, play(plan, system, c, problem=problem, solver=solver))
                  for label, c in configs]
    for i, (label, config, run) in enumerate(played):
        points = example.tracked_point(problem, run.xs)
        runs[label] = (run.times, points)
        entry = {"label": label, "controller": config.controller, "speed": config.speed,
                 "saturated_fraction": run.saturated_fraction,
                 **({"solver_seconds": run.solver_seconds} if config.controller == "mpc" else {}),
                 # Whole-state miss at the end (tangent norm, mixed units): every example has it;
                 # against the plan as executed at this speed (velocities scaled).
                 "final_state_discrepancy": float(np.linalg.norm(
                     space.diff(run.xs[-1], run.reference[-1])))}
        if points is not None:
            entry["final_discrepancy"] = float(np.linalg.norm(points[-1] - plan_points[-1]))
            entry["final_position"] = points[-1].tolist()
        # The task's own metrics of the executed motion (e.g. the ball's miss of its target).
        entry["task"] = example.summarize(problem, run.xs, run.us)
        report.append(entry)
        arrays.update({f"run{i}_times": run.times, f"run{i}_xs": run.xs, f"run{i}_us": run.us})
        print(_json_line(entry))
    files = {out / "playback.npz": npz_bytes(arrays),
             out / "playback.json": json_bytes({"format": "hydroilqr-playback/1", "runs": report,
                                                "mismatch": args.mismatch,
                                                "time_step": args.time_step,
                                                "plan_final_position": None if plan_points is None
                                                else plan_points[-1].tolist()})}
    if plan_points is not None:
        target = meta.get("summary", {}).get("ball_target")
        # A command is saturated when any joint's is clipped at its effort limit.
        saturation = {label: (run.times[:-1], np.any((run.us >= system.u_upper) |
                                                     (run.us <= system.u_lower), axis=1))
                      for label, _, run in played
                      if np.any(np.isfinite(system.u_upper) | np.isfinite(system.u_lower))}
        files[out / f"playback.{args.format}"] = tracked_paths_png(
            np.arange(len(plan_points)) * plan.time_step, plan_points,
            {k: v for k, v in runs.items() if v[1] is not None}, target,
            title=f"{_task_title(example, meta)}: planned vs executed",
            saturation=saturation or None, shared_scale=args.shared_scale, fmt=args.format)
    write_files_atomically(files)
    print(json.dumps({"output": str(out), "files": [str(path) for path in files]}))
    return 0


def _check_divides(option: str, step: float, plan_step: float) -> None:
    """A simulation step must divide the plan's step, or the plan's knots fall between steps."""
    ratio = plan_step / step
    if round(ratio) < 1 or abs(ratio - round(ratio)) > 1e-9 * ratio:
        raise InputError(f"{option} {step:g} s must divide the plan's step {plan_step:g} s "
                         "(be that step over a whole number)")


def _check_scale_out(args: argparse.Namespace, options: SolverOptions) -> None:
    if options.workers > 1 and (args.jobs > 1 or args.executor == "dask"):
        raise InputError("use either parallel solves (--jobs/--executor) or --workers, not both")


def _cmd_sweep_kinova(args: argparse.Namespace) -> int:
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


def _cmd_benchmark(args: argparse.Namespace) -> int:
    from hydroilqr.storage.atomic import check_output_dir, write_files_atomically
    from hydroilqr.tasks.benchmark import run_all
    from hydroilqr.viz.plots import iteration_time_boxplot_png
    from hydroilqr.viz.progress import comparison_table

    if args.suite == "robustness":
        return _cmd_robustness(args)
    if args.quick or args.solver_options or args.option or args.holdout_seed is not None:
        raise InputError("--quick, --holdout-seed, --solver-options and --option need --suite "
                         "robustness")
    check_output_dir(args.output)
    cases = tuple(c.strip() for c in (args.cases or ",".join(EXAMPLE_CASES)).split(",")
                  if c.strip())
    for case in cases:
        check_choice("benchmark case", case, EXAMPLE_CASES)
    records = run_all(args.workers or os.cpu_count() or 1, cases, args.resolves,
                      scaling=not args.no_scaling, emit=lambda r: print(_json_line(r), flush=True))
    samples = {f"{r['case']} {r['solver']}": r["iteration_times_s"] for r in records
               if r.get("iteration_times_s")}
    lines = "".join(_json_line(r) + "\n" for r in records).encode()
    comparison_table(records)
    write_files_atomically({
        args.output / "benchmark.jsonl": lines,
        args.output / "iteration_times.png": iteration_time_boxplot_png(
            samples, title="seconds per iteration (vanilla = paper's algorithm)"),
    })
    return 0


def _suite_options(args: argparse.Namespace) -> SolverOptions:
    """The candidate's options: SolverOptions() with --solver-options, then --option."""
    changes = {}
    if args.solver_options is not None:
        try:
            changes = json.loads(args.solver_options.read_text())
        except (OSError, json.JSONDecodeError) as exc:
            raise InputError(f"--solver-options {args.solver_options}: {exc}") from None
        if not isinstance(changes, dict):
            raise InputError(f"--solver-options {args.solver_options}: not a JSON object")
        if isinstance(changes.get("options"), dict):  # a result.json
            changes = changes["options"]
        for name in changes:
            check_choice("solver option", name, [f.name for f in fields(SolverOptions)])
    changes.update(_option_overrides(args.option))
    try:
        return SolverOptions(**changes)
    except TypeError as exc:
        raise InputError(f"solver options: {exc}") from None


def _cmd_robustness(args: argparse.Namespace) -> int:
    from hydroilqr.storage.atomic import check_output_dir, write_files_atomically
    from hydroilqr.tasks.robustness import (
        QUICK_HORIZON,
        run_suite,
        select_cases,
        summarize,
        summary_table,
    )
    from hydroilqr.viz.plots import ratio_scatter_png

    options = _suite_options(args)
    patterns = [c.strip() for c in args.cases.split(",") if c.strip()] if args.cases else None
    cases = select_cases(patterns, quick=args.quick, holdout_seed=args.holdout_seed)
    output = (args.output if args.output != Path("results/benchmark")
              else Path("results/robustness"))
    check_output_dir(output)
    records = run_suite(cases, options, args.workers or 2, QUICK_HORIZON if args.quick else None,
                        emit=lambda r: print(_json_line(r), flush=True))
    summary = summarize(records)
    print(_json_line(summary), flush=True)
    summary_table(records)
    lines = "".join(_json_line(r) + "\n" for r in [*records, summary]).encode()
    comparisons = [r for r in records if r["kind"] == "comparison"]
    write_files_atomically({
        output / "robustness.jsonl": lines,
        output / "ratios.png": ratio_scatter_png(
            comparisons, title=f"robustness suite, {len(comparisons)} cases"),
    })
    return 0


def _cmd_mpc(args: argparse.Namespace) -> int:
    from hydroilqr.control.checkpoint import clear_checkpoint, resolves_done
    from hydroilqr.control.receding import Push, RecedingHorizon, RecedingHorizonConfig
    from hydroilqr.control.windows import STATS_FIELDS
    from hydroilqr.storage.atomic import check_output_dir, write_files_atomically
    from hydroilqr.storage.bundles import bundle_files, versions
    from hydroilqr.storage.results import MPC_FORMAT, MPC_JSON, MPC_NPZ
    from hydroilqr.viz.plots import base_velocity_png, gait_diagram_png
    from hydroilqr.viz.progress import progress_bar

    example = get_example(args.example)
    out = check_output_dir(args.output or Path("results") / f"{example.name}-mpc")
    options = _options(args)
    setup = example.receding_horizon(args)
    config = RecedingHorizonConfig(window=setup.window, shift=args.shift, resolves=args.resolves,
                                   max_iterations=args.max_iterations or 5,
                                   first_max_iterations=args.first_iterations)
    # Results do not depend on the worker count: a run resumes on a machine with other cores.
    identity = {"example": example.name, "params": setup.identity,
                "options": {k: v for k, v in options.to_dict().items() if k != "workers"},
                "execute_time_step": args.execute_time_step, "feedback": args.feedback}
    # A checkpoint older than an options field (or example parameter) resumes with its default.
    identity_defaults = {"params": setup.identity_defaults,
                         "options": SolverOptions().to_dict(),
                         "execute_time_step": None, "feedback": "knot"}
    push = None
    if args.push is not None:
        if setup.summarize_push is None or setup.lateral_velocity_index is None:
            raise InputError(f"example {example.name!r} takes no --push")
        t_push, vy = args.push
        run_time = config.resolves * config.shift * setup.dynamics.time_step
        if t_push + setup.push_recovery_time > run_time + 1e-9:
            raise InputError(f"--push at {t_push:g} s leaves less than "
                             f"{setup.push_recovery_time:g} s of the {run_time:g} s run to "
                             "recover in")
        delta_v = np.zeros(setup.dynamics.state_space.nv)
        delta_v[setup.lateral_velocity_index] = vy
        push = Push(t_push, tuple(delta_v.tolist()))
    plant = None
    if args.execute_time_step is not None:
        _check_divides("--execute-time-step", args.execute_time_step, setup.dynamics.time_step)
        plant = example.playback_system(setup.make_problem(0, setup.x0), args.execute_time_step)
    if args.filmstrip:
        _check_renderer()
    # Everything that can be refused is checked before the progress bar starts.
    done = resolves_done(out, config, identity, identity_defaults, push) if args.resume else 0
    with ILQR(options) as solver, progress_bar(disable=args.no_progress) as bar:
        task = bar.add_task(f"{example.name} resolves", total=config.resolves)
        bar.update(task, completed=done)
        driver = RecedingHorizon(solver, setup.make_problem, config, plant, push, args.feedback)
        result = driver.run(setup.x0, setup.us0, checkpoint_dir=out, resume=args.resume,
                            identity=identity, identity_defaults=identity_defaults,
                            on_resolve=lambda st: bar.advance(task))
    summary = setup.summarize(result.xs, result.us) if setup.summarize else {}
    if push is not None:
        summary.update(setup.summarize_push(result.xs, result.us, push))
    contacts = np.array(summary.pop("contacts", []), dtype=bool)
    times = np.arange(len(result.xs)) * result.time_step
    stats = [dict(zip(STATS_FIELDS, (getattr(s, f) for f in STATS_FIELDS), strict=True))
             for s in result.stats]
    iterations = [s["iterations"] for s in stats]
    meta = {
        "format": MPC_FORMAT, "example": example.name, "params": setup.identity,
        "config": asdict(config), "options": options.to_dict(), "summary": summary,
        "execute_time_step": args.execute_time_step, "feedback": args.feedback,
        "push": None if push is None else {"time": push.time, "lateral_velocity": args.push[1]},
        "derivative_method": result.derivative_method, "wall_time": result.wall_time,
        "iterations_per_resolve_mean": float(np.mean(iterations)),
        "seconds_per_iteration_mean": float(np.mean(result.iteration_times)),
        "stats": stats, "versions": versions(),
    }
    arrays = {"xs": result.xs, "us": result.us, "gains": result.gains,
              "iteration_times": result.iteration_times, "time_step": np.array(result.time_step),
              "contacts": contacts}
    files = bundle_files(out, MPC_NPZ, arrays, MPC_JSON, meta)
    nq = setup.dynamics.state_space.nq
    if setup.dynamics.state_space.quaternion_starts:
        v_des = setup.identity.get("v_des", 0.0)
        files[out / "velocity.png"] = base_velocity_png(
            {f"v_des {v_des:g}": (times, result.xs[:, nq + 3], v_des)},
            title=f"{example.name}: forward base velocity")
    if contacts.size:
        files[out / "gait.png"] = gait_diagram_png(times[:-1], contacts, ("FL", "FR", "HL", "HR"),
                                                   title=f"{example.name}: foot contact")
    if args.filmstrip:
        files[out / "filmstrip.png"] = _filmstrip(
            example, setup.dynamics, result.xs, result.time_step, _even_knots(len(result.xs),
                                                                            args.filmstrip),
            title=f"{example.name}: v_des {setup.identity.get('v_des', 0.0):g} m/s")
    write_files_atomically(files)
    clear_checkpoint(out)
    print(_json_line({"example": example.name, "resolves": config.resolves,
                      "wall_time_s": round(result.wall_time, 2),
                      "iterations_per_resolve": round(meta["iterations_per_resolve_mean"], 2),
                      "seconds_per_iteration": round(meta["seconds_per_iteration_mean"], 4),
                      "output": str(out), **summary}))
    return 0


def _check_renderer() -> None:
    from hydroilqr.viz.viewer import kHasRenderEngineVtk

    if not kHasRenderEngineVtk:
        raise InputError("--filmstrip needs Drake's VTK renderer, which this build lacks")


def _even_knots(n: int, k: int) -> list[int]:
    """k knot indices evenly spaced over 0..n-1."""
    return np.linspace(0, n - 1, k).round().astype(int).tolist()


def _filmstrip(example, dynamics, xs: np.ndarray, dt: float, knots: list[int], title: str,
               fmt: str = "png", camera=None, target=None) -> bytes:
    """The knots rendered side by side (each snapshot is labelled with its time); the camera
    travels with the robot where the example asks for it (``filmstrip_follow``)."""
    from hydroilqr.viz.plots import filmstrip
    from hydroilqr.viz.viewer import CameraView, snapshot_images

    camera = camera or CameraView.parse(example.view_camera)
    images = snapshot_images(dynamics, xs, knots, width=480, height=360, camera=camera,
                             time_step=dt, target=target,
                             follow=example.filmstrip_follow and isinstance(camera, CameraView))
    return filmstrip(images, title=title, fmt=fmt)


def _json_line(data: dict) -> str:
    """One JSON line with non-finite numbers as null (valid JSON, unlike json.dumps' NaN)."""
    from hydroilqr.storage.bundles import clean_json

    return json.dumps(clean_json(data))


def _solve_result(directory: Path):
    """(example, problem, LoadedResult) of a solve result."""
    from hydroilqr.storage.results import load_result
    from hydroilqr.tasks.saved import example_of, rebuild_problem

    loaded = load_result(directory)
    return example_of(loaded), rebuild_problem(loaded), loaded


def _load_trajectory(directory: Path):
    """(example, problem, xs, dt, metadata) of a solve or mpc result."""
    from hydroilqr.tasks.saved import load_plan

    saved = load_plan(directory)
    return saved.example, saved.problem, saved.plan.xs, saved.plan.time_step, saved.metadata


def _task_title(example, meta: dict) -> str:
    """The example's name with its scenario, if any (e.g. 'kinova-ball forward')."""
    params = meta.get("params") or meta.get("problem", {}).get("metadata", {}).get("params", {})
    scenario = meta.get("summary", {}).get("scenario") or params.get("scenario")
    return f"{example.name} {scenario}" if scenario else example.name


def _cmd_view(args: argparse.Namespace) -> int:
    from hydroilqr.storage.atomic import check_output_dir, check_output_file, write_files_atomically
    from hydroilqr.viz.plots import video_bytes
    from hydroilqr.viz.viewer import (
        CameraView,
        play_live,
        record_html,
        snapshot_images,
        snapshot_pngs,
    )

    example, problem, xs, dt, meta = _load_trajectory(args.result)
    camera = CameraView.parse(args.camera or example.view_camera)
    target = example.target(problem)
    title = _task_title(example, meta)
    if args.video is not None and args.video.suffix.lower() not in (".gif", ".mp4"):
        raise InputError(f"--video must end in .gif or .mp4, got {args.video}")
    html_path = check_output_file(args.html or args.result / "view.html", "--html")
    if args.snapshots or args.filmstrip:
        check_output_dir(args.result, "snapshot directory")
    if args.video is not None:
        check_output_file(args.video, "--video")
    knots = None
    if args.snapshots:
        try:
            knots = [int(k) for k in args.snapshots.split(",") if k.strip()]
        except ValueError as exc:
            raise InputError(f"--snapshots must be comma-separated knot numbers: {exc}") from exc
    files = {}
    files[html_path] = record_html(problem.dynamics, xs, dt, title=title, camera=camera,
                                   target=target).encode()
    snapshots = []
    common = {"camera": camera, "time_step": dt, "target": target}
    if knots:
        for k, png in zip(knots, snapshot_pngs(problem.dynamics, xs, knots, **common),
                          strict=True):
            path = args.result / f"snapshot_{k:04d}.png"
            files[path] = png
            snapshots.append(str(path))
    filmstrip_path = None
    if args.filmstrip:
        strip = knots or _even_knots(len(xs), args.filmstrip)
        filmstrip_path = args.result / f"filmstrip.{args.format}"
        files[filmstrip_path] = _filmstrip(example, problem.dynamics, xs, dt, strip, title,
                                           args.format, camera, target)
    if args.video is not None:
        frames = snapshot_images(problem.dynamics, xs, range(len(xs)), **common)
        files[args.video] = video_bytes(frames, fps=min(30.0, 1.0 / dt), suffix=args.video.suffix)
    write_files_atomically(files)
    print(json.dumps({"html": str(html_path), "snapshots": snapshots,
                      **({"filmstrip": str(filmstrip_path)} if filmstrip_path else {}),
                      **({"video": str(args.video)} if args.video is not None else {})}))
    if args.live:
        url = play_live(problem.dynamics, xs, dt, loops=args.loops)
        print(json.dumps({"live": url}))
    return 0


def _iteration_samples(directories: Sequence[Path]) -> dict[str, np.ndarray]:
    """Seconds of every iteration per result (see io.iteration_samples)."""
    from hydroilqr.storage.results import iteration_samples

    return iteration_samples(directories)


def _cmd_figure(args: argparse.Namespace) -> int:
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


def _initial_inputs(directory: Path, problem) -> np.ndarray:
    """The inputs of a saved result for ``--init`` (see io.initial_inputs)."""
    from hydroilqr.tasks.saved import initial_inputs

    return initial_inputs(directory, problem)


def _body_pairs(items: list[str]) -> list[tuple[str, str]]:
    """``--seek-contact A,B`` values as (A, B) pairs."""
    pairs = []
    for item in items:
        names = [n.strip() for n in item.split(",")]
        if len(names) != 2 or not all(names):
            raise InputError(f"--seek-contact needs BODY_A,BODY_B, got {item!r}")
        pairs.append((names[0], names[1]))
    return pairs


def _cmd_solve(args: argparse.Namespace) -> int:
    from hydroilqr.storage.atomic import check_output_dir
    from hydroilqr.storage.results import save_result
    from hydroilqr.viz.plots import convergence_png
    from hydroilqr.viz.progress import IterationTable

    example = get_example(args.example)
    out = check_output_dir(args.output or Path("results") / example.name)
    options = _options(args)
    problem, us0 = example.build(args)
    stages = [] if args.init is not None else example.warm_start_stages(problem)
    if args.init is not None:
        us0 = _initial_inputs(args.init, problem)
    if args.seek_contact:
        from hydroilqr.ilqr.diagnosis import contact_seeking_problem

        stages.append(contact_seeking_problem(problem, _body_pairs(args.seek_contact)))
    callback = IterationTable(title=f"{example.name} ({args.solver})") if args.verbose else None
    stage_records = []
    with ILQR(options) as solver:
        for stage in stages:
            warm = solver.solve(stage, stage.inputs_from(us0, problem.dynamics.time_step),
                                callback=callback, final_policy=False)
            us0 = problem.inputs_from(warm.us, stage.dynamics.time_step)
            stage_records.append({"cost": warm.cost, "iterations": warm.iterations,
                                  "solve_time": warm.solve_time, "status": warm.status.value,
                                  "params": stage.metadata.get("params")})
        result = solver.solve(problem, us0, callback=callback)
    summary = example.summarize(problem, result.xs, result.us)
    if stage_records:
        summary["warm_start_stages"] = stage_records
    png = convergence_png({args.solver: result}, title=_task_title(example, {"summary": summary}))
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
        _json_line(
            {
                "example": example.name,
                "status": result.status.value,
                "cost": round(result.cost, 6),
                "iterations": result.iterations,
                "solve_time_s": round(result.solve_time, 3),
                **({"member": result.member} if result.member else {}),
                "output": str(out),
                **({"hint": result.hint} if result.hint else {}),
                **({"warm_start_iterations": sum(r["iterations"] for r in stage_records),
                    "warm_start_time_s": round(sum(r["solve_time"] for r in stage_records), 3)}
                   if stage_records else {}),
                **{k: v for k, v in summary.items() if not isinstance(v, list)},
            }
        )
    )
    if result.hint:
        print(f"hydroilqr: {result.status.value}: {result.hint}", file=sys.stderr)
    return 0


def _cmd_sweep(args: argparse.Namespace) -> int:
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


def _terminated(signum, frame) -> None:
    # SIGTERM becomes an exception so that `with` blocks shut worker pools down and no file is
    # half written; the exit status stays the conventional 128 + signal number.
    raise SystemExit(128 + signum)


@contextlib.contextmanager
def _sigterm_as_exit():
    """SIGTERM raises SystemExit while a command runs (the caller's handler is restored)."""
    if threading.current_thread() is not threading.main_thread():
        yield  # signal handlers can only be set from the main thread
        return
    previous = signal.signal(signal.SIGTERM, _terminated)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous)


@contextlib.contextmanager
def _warnings_as_lines():
    """The library's warnings as one ``hydroilqr: warning:`` line each on stderr, once."""
    shown: set[str] = set()
    previous = warnings.showwarning

    def show(message, category, filename, lineno, file=None, line=None):
        if not issubclass(category, HydroIlqrWarning):
            previous(message, category, filename, lineno, file, line)
        elif str(message) not in shown:
            shown.add(str(message))
            print(f"hydroilqr: warning: {one_line(message)}", file=sys.stderr)

    with warnings.catch_warnings():
        warnings.simplefilter("always", HydroIlqrWarning)
        warnings.showwarning = show
        yield


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point; returns the process exit status.

    2 for a user's error (bad input, unreadable or unwritable file: one line on stderr), 1 for
    an unexpected exception (one line; ``--debug`` or ``HYDROILQR_DEBUG=1`` shows the
    traceback), 130 when interrupted.
    """
    parser = build_parser()
    args = parser.parse_args(argv)
    debug = args.debug or os.environ.get("HYDROILQR_DEBUG", "") not in ("", "0")
    commands = {
        "solve": _cmd_solve, "sweep-modulus": _cmd_sweep, "sweep-kinova": _cmd_sweep_kinova,
        "mpc": _cmd_mpc, "playback": _cmd_playback, "view": _cmd_view,
        "figure": _cmd_figure, "benchmark": _cmd_benchmark,
    }
    try:
        # Every command but figure writes a directory: a file in the way would fail only when
        # the results are written, after the work (figure's -o is the PNG file itself).
        output = getattr(args, "output", None)
        if args.command != "figure" and output is not None:
            from hydroilqr.storage.atomic import check_output_dir

            check_output_dir(output)
        if args.command in commands:
            with _sigterm_as_exit(), _warnings_as_lines():
                return commands[args.command](args)
        raise InputError(f"unknown command {args.command!r}")
    except KeyboardInterrupt:
        print("hydroilqr: interrupted", file=sys.stderr)
        return 130
    except HydroIlqrError as exc:
        if debug:
            raise
        print(f"hydroilqr: error: {exc}", file=sys.stderr)
        return 2
    except OSError as exc:  # permissions, a full disk, a vanished file: the user's to fix
        if debug:
            raise
        where = f": {exc.filename}" if exc.filename else ""
        print(f"hydroilqr: error: {exc.strerror or one_line(exc)}{where}", file=sys.stderr)
        return 2
    except Exception as exc:  # a bug: say so in one line, never hide it
        if debug:
            raise
        print(f"hydroilqr: internal error: {type(exc).__name__}: {one_line(exc)} (rerun with "
              "--debug or HYDROILQR_DEBUG=1 for the traceback)", file=sys.stderr)
        return 1


if __name__ == "__main__":
    sys.exit(main())
