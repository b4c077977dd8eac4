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
from collections.abc import Sequence
from dataclasses import asdict, fields
from pathlib import Path

import numpy as np

from .benchmark import EXAMPLE_CASES
from .derivatives import DERIVATIVE_METHODS
from .dynamics import CONTACT_APPROXIMATIONS
from .errors import HydroIlqrError, InputError, check_choice
from .examples import EXAMPLES, get_example
from .examples.base import Example
from .solver import ILQR, KEYPOINT_MODES, REGULARIZATIONS, SolverOptions

# Results are identical for any worker count, so the command uses the cores it has.
DEFAULT_WORKERS = max(1, min(os.cpu_count() or 1, 8))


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
        help="dynamics Jacobians (default: auto, the faster of autodiff and forward "
        "differences measured on the first trajectory; vanilla: autodiff)",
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
        default=None,
        help=f"worker processes for derivatives and line search (default {DEFAULT_WORKERS}, "
        "the cores here, or 1 when solves already run in parallel; 1 runs serially)",
    )
    g.add_argument("--keypoints", choices=KEYPOINT_MODES, default="off",
                   help="Jacobians only at keypoints: off (default), interval or adaptive")
    g.add_argument("--keypoint-interval", type=_positive_int, default=5,
                   help="knots between keypoints (5)")
    g.add_argument("--keypoint-tolerance", type=_positive_float, default=0.1,
                   help="relative Jacobian change that adds a keypoint (adaptive; 0.1)")
    g.add_argument("--option", action="append", default=[], metavar="NAME=VALUE",
                   help="set any SolverOptions field, e.g. --option mu_init=1 --option "
                   "rel_cost_tolerance=1e-3 (repeatable; applied last)")
    g.add_argument("--verbose", "-v", action="store_true", help="print a table row per iteration")


def _add_executor_arguments(parser: argparse.ArgumentParser) -> None:
    g = parser.add_argument_group("scale-out")
    g.add_argument("--executor", choices=("local", "dask"), default="local",
                   help="where the independent solves run (default local)")
    g.add_argument("--jobs", type=_positive_int, default=1,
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
        ex_p = mpc_examples.add_parser(example.name, help=example.description)
        example.add_arguments(ex_p)
        ex_p.add_argument("--resolves", type=_positive_int, default=100,
                          help="number of windows solved (100)")
        ex_p.add_argument("--shift", type=_positive_int, default=4,
                          help="steps executed per resolve (4)")
        ex_p.add_argument("--resume", action="store_true",
                          help="continue an interrupted run from its checkpoint in --output")
        ex_p.add_argument("--no-progress", action="store_true", help="no progress bar")
        ex_p.add_argument("--execute-time-step", type=_positive_float, default=None,
                          metavar="DT", help="execute each window's first steps on the scene "
                          "simulated at DT s (e.g. 0.001; must divide the planning step), "
                          "controller at the planning rate: MPC in the loop against a finer "
                          "simulation (default: the planning model)")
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
                        help="comma-separated knots to render as PNG (e.g. 0,25,49)")

    fig_p = sub.add_parser("figure", help="paper figures from saved results",
                           description="iteration-times: box plot of seconds per iteration "
                           "(Fig. 9); base-velocity: forward velocity vs desired (Fig. 4).")
    fig_p.add_argument("kind", choices=("iteration-times", "base-velocity"))
    fig_p.add_argument("results", type=Path, nargs="+", help="result directories")
    fig_p.add_argument("--output", "-o", type=Path, required=True, help="PNG file to write")

    bench_p = sub.add_parser("benchmark", help="default solver vs the paper's algorithm, timed",
                             description="Every example: the paper's algorithm (serial "
                             "autodiff) and the default solver in the same run, per-phase "
                             "times, worker scaling; JSON lines and a Fig. 9 box plot.")
    bench_p.add_argument("--workers", type=_positive_int, default=os.cpu_count() or 1,
                         help="worker processes of the default solver (default: all cores)")
    bench_p.add_argument("--cases", default=",".join(EXAMPLE_CASES),
                         help=f"comma-separated cases (default {','.join(EXAMPLE_CASES)})")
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
    play_p.add_argument("--workers", type=_positive_int, default=None,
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
    from .io import json_bytes, npz_bytes, write_files_atomically
    from .playback import PlaybackConfig, play
    from .plots import tracked_paths_png

    example, problem, plan, meta = _playback_plan(args.result)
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
                 # Whole-state miss at the end (tangent norm, mixed units): every example has it.
                 "final_state_discrepancy": float(np.linalg.norm(
                     space.diff(run.xs[-1], plan.xs[-1])))}
        if points is not None:
            entry["final_discrepancy"] = float(np.linalg.norm(points[-1] - plan_points[-1]))
            entry["final_position"] = points[-1].tolist()
        # The task's own metrics of the executed motion (e.g. the ball's miss of its target).
        entry["task"] = example.summarize(problem, run.xs, run.us)
        report.append(entry)
        arrays.update({f"run{i}_times": run.times, f"run{i}_xs": run.xs, f"run{i}_us": run.us})
        print(_json_line(entry))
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


def _check_scale_out(args: argparse.Namespace, options: SolverOptions) -> None:
    if options.workers > 1 and (args.jobs > 1 or args.executor == "dask"):
        raise InputError("use either parallel solves (--jobs/--executor) or --workers, not both")


def _cmd_sweep_kinova(args: argparse.Namespace) -> int:
    from .errors import check_choice
    from .examples.kinova_ball import SCENARIOS
    from .io import json_bytes, versions, write_files_atomically
    from .progress import progress_bar
    from .sweeps import kinova_grid, open_executor

    scenarios = [s.strip() for s in args.scenarios.split(",") if s.strip()]
    for name in scenarios:
        check_choice("scenario", name, SCENARIOS)
    limits = {"both": [True, False], "on": [True], "off": [False]}[args.limits]
    options = _options(args)
    _check_scale_out(args, options)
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
    from .benchmark import run_all
    from .io import write_files_atomically
    from .plots import iteration_time_boxplot_png
    from .progress import comparison_table

    cases = tuple(c.strip() for c in args.cases.split(",") if c.strip())
    for case in cases:
        check_choice("benchmark case", case, EXAMPLE_CASES)
    records = run_all(args.workers, cases, args.resolves, scaling=not args.no_scaling,
                      emit=lambda r: print(_json_line(r), flush=True))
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


def _cmd_mpc(args: argparse.Namespace) -> int:
    from .io import json_bytes, npz_bytes, versions, write_files_atomically
    from .mpc import STATS_FIELDS, RecedingHorizon, RecedingHorizonConfig, clear_checkpoint
    from .plots import base_velocity_png, gait_diagram_png
    from .progress import progress_bar

    example = get_example(args.example)
    options = _options(args)
    setup = example.receding_horizon(args)
    config = RecedingHorizonConfig(window=setup.window, shift=args.shift, resolves=args.resolves,
                                   max_iterations=args.max_iterations or 5)
    out = args.output or Path("results") / f"{example.name}-mpc"
    identity = {"example": example.name, "params": setup.identity,
                "options": options.to_dict(), "execute_time_step": args.execute_time_step}
    plant = None
    if args.execute_time_step is not None:
        plant = example.playback_system(setup.make_problem(0, setup.x0), args.execute_time_step)
    # The pool is started before the progress bar's thread: forked workers inherit no threads.
    with ILQR(options) as solver, progress_bar(disable=args.no_progress) as bar:
        task = bar.add_task(f"{example.name} resolves", total=config.resolves)
        if args.resume:
            from .mpc import CHECKPOINT_JSON

            done = json.loads((out / CHECKPOINT_JSON).read_text())["next_resolve"] if (
                out / CHECKPOINT_JSON).is_file() else 0
            bar.update(task, completed=done)
        driver = RecedingHorizon(solver, setup.make_problem, config, plant)
        result = driver.run(setup.x0, setup.us0, checkpoint_dir=out, resume=args.resume,
                            identity=identity, on_resolve=lambda st: bar.advance(task))
    summary = setup.summarize(result.xs, result.us) if setup.summarize else {}
    contacts = np.array(summary.pop("contacts", []), dtype=bool)
    times = np.arange(len(result.xs)) * result.time_step
    stats = [dict(zip(STATS_FIELDS, (getattr(s, f) for f in STATS_FIELDS), strict=True))
             for s in result.stats]
    iterations = [s["iterations"] for s in stats]
    meta = {
        "format": "hydroilqr-mpc/1", "example": example.name, "params": setup.identity,
        "config": asdict(config), "options": options.to_dict(), "summary": summary,
        "execute_time_step": args.execute_time_step,
        "derivative_method": result.derivative_method, "wall_time": result.wall_time,
        "iterations_per_resolve_mean": float(np.mean(iterations)),
        "seconds_per_iteration_mean": float(np.mean(result.iteration_times)),
        "stats": stats, "versions": versions(),
    }
    arrays = {"xs": result.xs, "us": result.us, "gains": result.gains,
              "iteration_times": result.iteration_times, "time_step": np.array(result.time_step),
              "contacts": contacts}
    files = {out / "mpc.npz": npz_bytes(arrays), out / "mpc.json": json_bytes(meta)}
    nq = setup.dynamics.state_space.nq
    if setup.dynamics.state_space.quaternion_starts:
        v_des = setup.identity.get("v_des", 0.0)
        files[out / "velocity.png"] = base_velocity_png(
            {f"v_des {v_des:g}": (times, result.xs[:, nq + 3], v_des)},
            title=f"{example.name}: forward base velocity")
    if contacts.size:
        files[out / "gait.png"] = gait_diagram_png(times[:-1], contacts, ("FL", "FR", "HL", "HR"),
                                                   title=f"{example.name}: foot contact")
    write_files_atomically(files)
    clear_checkpoint(out)
    print(_json_line({"example": example.name, "resolves": config.resolves,
                      "wall_time_s": round(result.wall_time, 2),
                      "iterations_per_resolve": round(meta["iterations_per_resolve_mean"], 2),
                      "seconds_per_iteration": round(meta["seconds_per_iteration_mean"], 4),
                      "output": str(out), **summary}))
    return 0


def _json_line(data: dict) -> str:
    """One JSON line with non-finite numbers as null (valid JSON, unlike json.dumps' NaN)."""
    from .io import clean_json

    return json.dumps(clean_json(data))


def _solve_result(directory: Path):
    """(example, problem rebuilt from the stored parameters, LoadedResult) of a solve result."""
    from .io import load_result

    loaded = load_result(directory)
    example = get_example(loaded.metadata.get("example", ""))
    params = loaded.metadata.get("problem", {}).get("metadata", {}).get("params")
    if params is None:
        raise InputError(f"{directory} does not record its problem parameters")
    return example, example.rebuild(params), loaded


def _playback_plan(directory: Path):
    """(example, problem, plan, metadata) of a solve result or of a receding-horizon run.

    A receding-horizon run's plan is its executed trajectory with each step's first-knot
    feedback gains: the policy the controller actually applied, ready to replay at a finer step.
    """
    from .result import SolveResult, SolveStatus

    mpc_json = directory / "mpc.json"
    if not mpc_json.is_file():
        example, problem, loaded = _solve_result(directory)
        return example, problem, loaded.result, loaded.metadata
    meta = json.loads(mpc_json.read_text())
    example = get_example(meta["example"])
    problem = example.rebuild(meta["params"])
    with np.load(directory / "mpc.npz") as data:
        xs, us, gains, dt = data["xs"], data["us"], data["gains"], float(data["time_step"])
    plan = SolveResult(xs, us, gains, np.zeros_like(us), float("nan"), SolveStatus.CONVERGED,
                       (), 0.0, problem.dynamics.state_space, problem.u_lower.copy(),
                       problem.u_upper.copy(), dt, float("nan"))
    return example, problem, plan, meta


def _load_trajectory(directory: Path):
    """(example, problem, xs, dt, metadata) of a solve or mpc result."""
    example, problem, plan, meta = _playback_plan(directory)
    return example, problem, plan.xs, plan.time_step, meta


def _cmd_view(args: argparse.Namespace) -> int:
    from .io import write_files_atomically
    from .viewer import play_live, record_html, snapshot_pngs

    example, problem, xs, dt, _ = _load_trajectory(args.result)
    files = {}
    html_path = args.html or args.result / "view.html"
    files[html_path] = record_html(problem.dynamics, xs, dt, title=example.name).encode()
    if args.snapshots:
        try:
            knots = [int(k) for k in args.snapshots.split(",") if k.strip()]
        except ValueError as exc:
            raise InputError(f"--snapshots must be comma-separated knot numbers: {exc}") from exc
        for k, png in zip(knots, snapshot_pngs(problem.dynamics, xs, knots), strict=True):
            files[args.result / f"snapshot_{k:04d}.png"] = png
    write_files_atomically(files)
    print(json.dumps({"html": str(html_path), "snapshots": len(files) - 1}))
    if args.live:
        url = play_live(problem.dynamics, xs, dt, loops=args.loops)
        print(json.dumps({"live": url}))
    return 0


def _iteration_samples(directories: Sequence[Path]) -> dict[str, np.ndarray]:
    """Seconds of every iteration per result (solve or mpc), labelled by task."""
    from .io import load_result

    samples = {}
    for directory in directories:
        if (directory / "mpc.json").is_file():
            meta = json.loads((directory / "mpc.json").read_text())
            with np.load(directory / "mpc.npz") as data:
                times = data["iteration_times"]
            label = f"{meta['example']} v{meta['params'].get('v_des', '')}"
        else:
            loaded = load_result(directory)
            h = loaded.result.history_arrays()
            times = h["time_derivatives"] + h["time_backward"] + h["time_forward"]
            summary = loaded.metadata.get("summary", {})
            label = loaded.metadata.get("example", directory.name)
            if "scenario" in summary:
                label = f"{label} {summary['scenario']}"
        if label in samples:  # two variants of one task: tell them apart by directory
            label = f"{label} ({directory.name})"
        samples[label] = times
    return samples


def _cmd_figure(args: argparse.Namespace) -> int:
    from .io import write_files_atomically
    from .plots import base_velocity_png, iteration_time_boxplot_png

    if args.kind == "iteration-times":
        samples = _iteration_samples(args.results)
        png = iteration_time_boxplot_png(samples, title="seconds per iteration")
    else:
        runs = {}
        for directory in args.results:
            _, problem, xs, dt, meta = _load_trajectory(directory)
            nq = problem.dynamics.state_space.nq
            v_des = meta.get("params", {}).get("v_des", 0.0)
            runs[f"v_des {v_des:g}"] = (np.arange(len(xs)) * dt, xs[:, nq + 3], v_des)
        png = base_velocity_png(runs, title="forward base velocity")
    write_files_atomically({args.output: png})
    print(json.dumps({"figure": str(args.output)}))
    return 0


def _initial_inputs(directory: Path, problem) -> np.ndarray:
    """The inputs of a saved result, checked against ``problem`` (for ``--init``).

    A result with another time step is resampled onto this problem's (each input held over its
    own step), e.g. to refine a 10 ms plan at 5 ms.
    """
    from .io import load_result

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


def _cmd_solve(args: argparse.Namespace) -> int:
    from .io import save_result
    from .plots import convergence_png
    from .progress import IterationTable

    example = get_example(args.example)
    options = _options(args)
    problem, us0 = example.build(args)
    stages = [] if args.init is not None else example.warm_start_stages(problem)
    if args.init is not None:
        us0 = _initial_inputs(args.init, problem)
    callback = IterationTable(title=f"{example.name} ({args.solver})") if args.verbose else None
    stage_records = []
    with ILQR(options) as solver:
        for stage in stages:
            warm = solver.solve(stage, stage.inputs_from(us0, problem.dynamics.time_step),
                                callback=callback)
            us0 = problem.inputs_from(warm.us, stage.dynamics.time_step)
            stage_records.append({"cost": warm.cost, "iterations": warm.iterations,
                                  "solve_time": warm.solve_time, "status": warm.status.value,
                                  "params": stage.metadata.get("params")})
        result = solver.solve(problem, us0, callback=callback)
    summary = example.summarize(problem, result.xs, result.us)
    if stage_records:
        summary["warm_start_stages"] = stage_records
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
                **({"warm_start_iterations": sum(r["iterations"] for r in stage_records),
                    "warm_start_time_s": round(sum(r["solve_time"] for r in stage_records), 3)}
                   if stage_records else {}),
                **{k: v for k, v in summary.items() if not isinstance(v, list)},
            }
        )
    )
    return 0


def _cmd_sweep(args: argparse.Namespace) -> int:
    from .io import json_bytes, versions, write_files_atomically
    from .plots import modulus_sweep_png
    from .progress import progress_bar
    from .sweeps import log_moduli, modulus_sweep, open_executor, points_csv, tunnelling_onset

    options = _options(args)
    _check_scale_out(args, options)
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


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point; returns the process exit status."""
    parser = build_parser()
    args = parser.parse_args(argv)
    commands = {
        "solve": _cmd_solve, "sweep-modulus": _cmd_sweep, "sweep-kinova": _cmd_sweep_kinova,
        "mpc": _cmd_mpc, "playback": _cmd_playback, "view": _cmd_view,
        "figure": _cmd_figure, "benchmark": _cmd_benchmark,
    }
    try:
        if args.command in commands:
            with _sigterm_as_exit():
                return commands[args.command](args)
        raise InputError(f"unknown command {args.command!r}")
    except HydroIlqrError as exc:
        print(f"hydroilqr: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("hydroilqr: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
