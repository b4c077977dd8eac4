"""``hydroilqr mpc EXAMPLE``: a receding-horizon run (gait discovery) that checkpoints after
every resolve and writes mpc.npz/mpc.json with its figures."""

from __future__ import annotations

import argparse
from dataclasses import asdict
from pathlib import Path

import numpy as np

from hydroilqr.cli.common import _check_divides, _json_line
from hydroilqr.cli.parser import (
    _add_solver_arguments,
    _option_overrides,
    _options,
    _Parser,
    _positive_float,
    _positive_int,
    _push,
)
from hydroilqr.cli.scale_out import add_scale_out_arguments, open_pool
from hydroilqr.cli.view import _check_filmstrip, _check_renderer, _even_knots, _filmstrip
from hydroilqr.control.windows import FEEDBACK_RATES
from hydroilqr.core.errors import InputError
from hydroilqr.ilqr.options import SolverOptions
from hydroilqr.ilqr.solver import ILQR
from hydroilqr.tasks import EXAMPLES, get_example
from hydroilqr.tasks.base import Example


def add_parser(subparsers) -> None:
    """Declare ``mpc`` and one sub-command per example that has a receding-horizon setup."""
    mpc_p = subparsers.add_parser("mpc", help="receding-horizon run (gait discovery)",
                                  description="Solve a window, execute its first steps, shift "
                                  "and warm start, again and again; checkpoints after every "
                                  "resolve.")
    mpc_examples = mpc_p.add_subparsers(dest="example", required=True, parser_class=_Parser,
                                        metavar="EXAMPLE")
    for example in EXAMPLES.values():
        if type(example).receding_horizon is Example.receding_horizon:
            continue
        text = example.mpc_description or example.description
        ex_p = mpc_examples.add_parser(example.name, help=text, description=text)
        example.add_arguments(ex_p)
        _add_run_arguments(ex_p)
        _add_solver_arguments(ex_p)
        add_scale_out_arguments(ex_p)
        _example_defaults(ex_p, example)
        ex_p.add_argument("--output", "-o", type=Path, default=None,
                          help=f"output directory (default results/{example.name}-mpc)")


def _example_defaults(ex_p: argparse.ArgumentParser, example: Example) -> None:
    """The example's own defaults (:attr:`Example.mpc_defaults`), named in each flag's help."""
    if not example.mpc_defaults:
        return
    # The iterations' default is the fallback of three flags (see _iterations), not a value.
    ex_p.set_defaults(**{dest: value for dest, value in example.mpc_defaults.items()
                         if dest != "iterations_per_resolve"})
    for action in ex_p._actions:  # argparse keeps no public list of a parser's options
        if action.dest in example.mpc_defaults:
            value = example.mpc_defaults[action.dest]
            action.help = f"{action.help} [mpc {example.name}: {value}]"


def _add_run_arguments(ex_p: argparse.ArgumentParser) -> None:
    """The flags of the run itself, between the example's and the solver's."""
    ex_p.add_argument("--resolves", type=_positive_int, default=None,
                      help="number of windows solved (100, or the spec's [mpc] resolves)")
    ex_p.add_argument("--shift", type=_positive_int, default=None,
                      help="steps executed per resolve (4, or the spec's [mpc] shift)")
    ex_p.add_argument("--iterations-per-resolve", type=_positive_int, default=None,
                      metavar="K", help=f"iteration cap of each resolve (default "
                      f"{ITERATIONS_PER_RESOLVE} unless the example or the spec's [mpc] "
                      "iterations says otherwise; --max-iterations and --option "
                      "max_iterations=K say the same)")
    ex_p.add_argument("--first-iterations", type=_positive_int, default=None, metavar="N",
                      help="iteration cap of the first window, solved from the initial "
                      "guess (default: --iterations-per-resolve)")
    ex_p.add_argument("--resolve-budget", type=_positive_float, default=None, metavar="S",
                      help="solver seconds per resolve: iterate while they last (at least "
                      "once, at most K times) and execute the best iterate so far; results "
                      "then depend on the machine (default: none)")
    ex_p.add_argument("--recovery-iterations", type=_positive_int, default=None, metavar="K2",
                      help="iteration cap of a resolve that starts off the previous plan by "
                      "more than --recovery-threshold (after a push or on a plant unlike the "
                      "model; default: --iterations-per-resolve)")
    ex_p.add_argument("--recovery-threshold", type=_positive_float, default=0.5, metavar="D",
                      help="that distance: the norm of the tangent-space difference of the "
                      "executed and planned states (0.5)")
    ex_p.add_argument("--no-reuse", action="store_true",
                      help="linearize every knot and simulate every first-rollout step of "
                      "every resolve instead of passing the previous resolve's exact "
                      "Jacobians and steps on (same results, slower; for measurements)")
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


#: Iterations per resolve unless a flag says otherwise.
ITERATIONS_PER_RESOLVE = 5


def _iterations(args: argparse.Namespace, example: Example, setup) -> int:
    """The per-resolve cap: ``--iterations-per-resolve``, ``--max-iterations`` or ``--option
    max_iterations`` (which must agree when several are given), else the example's default
    (:attr:`Example.mpc_defaults`, then the setup's, e.g. a spec's ``[mpc] iterations``)."""
    given = {"--iterations-per-resolve": args.iterations_per_resolve,
             "--max-iterations": args.max_iterations,
             "--option max_iterations": _option_overrides(args.option).get("max_iterations")}
    values = {flag: value for flag, value in given.items() if value is not None}
    if len(set(values.values())) > 1:
        said = ", ".join(f"{flag} {value}" for flag, value in values.items())
        raise InputError(f"the iterations per resolve are given twice ({said}): give one")
    return next(iter(values.values()),
                example.mpc_defaults.get("iterations_per_resolve", setup.iterations))


def _push_of(args: argparse.Namespace, example, setup, config):
    """The ``--push`` as a receding.Push (None without one), refused when the run leaves too
    little time to recover in."""
    from hydroilqr.control.windows import Push

    if args.push is None:
        return None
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
    return Push(t_push, tuple(delta_v.tolist()))


def run(args: argparse.Namespace) -> int:
    """Run (or resume) the receding horizon, write its files and print its JSON line."""
    from hydroilqr.control.checkpoint import clear_checkpoint
    from hydroilqr.control.receding import RecedingHorizon
    from hydroilqr.control.windows import RecedingHorizonConfig
    from hydroilqr.storage.atomic import check_output_dir, write_files_atomically
    from hydroilqr.viz.progress import progress_bar

    example = get_example(args.example)
    out = check_output_dir(args.output or Path("results") / f"{example.name}-mpc")
    options = _options(args)
    setup = example.receding_horizon(args)
    config = RecedingHorizonConfig(window=setup.window, shift=args.shift or setup.shift,
                                   resolves=args.resolves or setup.resolves,
                                   max_iterations=_iterations(args, example, setup),
                                   first_max_iterations=args.first_iterations,
                                   resolve_budget=args.resolve_budget,
                                   recovery_iterations=args.recovery_iterations,
                                   recovery_threshold=args.recovery_threshold)
    # Results do not depend on the worker count: a run resumes on a machine with other cores.
    identity = {"example": example.name, "params": setup.identity,
                "options": {k: v for k, v in options.to_dict().items() if k != "workers"},
                "execute_time_step": args.execute_time_step, "feedback": args.feedback}
    # A checkpoint older than an options field (or example parameter) resumes with its default.
    identity_defaults = {"params": setup.identity_defaults,
                         "options": SolverOptions().to_dict(),
                         "execute_time_step": None, "feedback": "knot"}
    push = _push_of(args, example, setup, config)
    plant = None
    if args.execute_time_step is not None:
        _check_divides("--execute-time-step", args.execute_time_step, setup.dynamics.time_step)
        plant = example.playback_system(setup.make_problem(0, setup.x0), args.execute_time_step)
    if args.filmstrip:
        _check_renderer()
        _check_filmstrip("--filmstrip", args.filmstrip, config.resolves * config.shift + 1)
    with open_pool(args) as pool, ILQR(options, pool=pool) as solver:
        driver = RecedingHorizon(solver, setup.make_problem, config, plant, push, args.feedback,
                                 reuse=not args.no_reuse)
        # The identity pins the options, feedback and plant, so a checkpoint from before the
        # driver recorded them was written with this run's.
        resume = {"identity": identity, "identity_defaults": identity_defaults,
                  "run_defaults": driver.run_record}
        # Everything that can be refused is checked before the progress bar starts.
        done = driver.resolves_done(out, **resume) if args.resume else 0
        with progress_bar(disable=args.no_progress) as bar:
            task = bar.add_task(f"{example.name} resolves", total=config.resolves)
            bar.update(task, completed=done)
            result = driver.run(setup.x0, setup.us0, checkpoint_dir=out, resume=args.resume,
                                on_resolve=lambda st: bar.advance(task), **resume)
    files, meta, summary = _run_files(args, example, setup, config, options, push, result, out)
    write_files_atomically(files)
    clear_checkpoint(out)
    print(_json_line({"example": example.name, "resolves": config.resolves,
                      "wall_time_s": round(result.wall_time, 2),
                      "real_time_factor": round(result.real_time_factor, 2),
                      "iterations_per_resolve": round(meta["iterations_per_resolve_mean"], 2),
                      "seconds_per_iteration": round(meta["seconds_per_iteration_mean"], 4),
                      "output": str(out), **summary}))
    return 0


def _run_files(args: argparse.Namespace, example, setup, config, options: SolverOptions, push,
               result, out: Path) -> tuple[dict, dict, dict]:
    """(files to write, mpc.json's metadata, the run's summary) of a finished run: the bundle
    and the velocity, gait and filmstrip figures."""
    from hydroilqr.control.windows import STATS_FIELDS
    from hydroilqr.storage.bundles import bundle_files, versions
    from hydroilqr.storage.results import MPC_FORMAT, MPC_JSON, MPC_NPZ
    from hydroilqr.viz.plots import base_velocity_png, gait_diagram_png

    summary = setup.summarize(result.xs, result.us) if setup.summarize else {}
    if push is not None:
        summary.update(setup.summarize_push(result.xs, result.us, push))
    contacts = np.array(summary.pop("contacts", []), dtype=bool)
    times = np.arange(len(result.xs)) * result.time_step
    stats = [{**dict(zip(STATS_FIELDS, (getattr(s, f) for f in STATS_FIELDS), strict=True)),
              "real_time_factor": s.real_time_factor} for s in result.stats]
    iterations = [s["iterations"] for s in stats]
    meta = {
        "format": MPC_FORMAT, "example": example.name, "params": setup.identity,
        "config": asdict(config), "options": options.to_dict(), "summary": summary,
        "execute_time_step": args.execute_time_step, "feedback": args.feedback,
        "executor": args.executor,
        "push": None if push is None else {"time": push.time, "lateral_velocity": args.push[1]},
        "derivative_method": result.derivative_method, "wall_time": result.wall_time,
        # Solver seconds per executed second, over the run (per resolve in stats).
        "real_time_factor": result.real_time_factor,
        "jacobians": {"computed": sum(s["jacobians"] for s in stats),
                      "reused": sum(s["reused"] for s in stats)},
        "iterations_per_resolve_mean": float(np.mean(iterations)),
        "seconds_per_iteration_mean": float(np.mean(result.iteration_times)),
        "stats": stats, "versions": versions(),
    }
    arrays = {"xs": result.xs, "us": result.us, "gains": result.gains,
              "iteration_times": result.iteration_times, "time_step": np.array(result.time_step),
              "contacts": contacts}
    figures = {}  # in mpc.json's list of files, as the npz is
    nq = setup.dynamics.state_space.nq
    if setup.dynamics.state_space.quaternion_starts:
        v_des = setup.identity.get("v_des", 0.0)
        figures["velocity.png"] = base_velocity_png(
            {f"v_des {v_des:g}": (times, result.xs[:, nq + 3], v_des)},
            title=f"{example.name}: forward base velocity")
    if contacts.size:
        feet = tuple(summary.pop("foot_names", ("FL", "FR", "HL", "HR")))
        figures["gait.png"] = gait_diagram_png(times[:-1], contacts, feet,
                                               title=f"{example.name}: foot contact")
    files = bundle_files(out, MPC_NPZ, arrays, MPC_JSON, meta, figures)
    if args.filmstrip:  # not listed: 'view --filmstrip' may write another one in its place
        files[out / "filmstrip.png"] = _filmstrip(
            example, setup.dynamics, result.xs, result.time_step, _even_knots(len(result.xs),
                                                                            args.filmstrip),
            title=f"{example.name}: v_des {setup.identity.get('v_des', 0.0):g} m/s")
    return files, meta, summary
