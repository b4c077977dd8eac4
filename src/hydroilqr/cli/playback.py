"""``hydroilqr playback RESULT``: execute a saved plan in a finer (optionally mismatched)
simulation under PD+, the plan's iLQR policy or MPC in the loop, and compare with the plan."""

from __future__ import annotations

import argparse
import contextlib
import json
from pathlib import Path

import numpy as np

from hydroilqr.cli.common import _check_divides, _json_line, _task_title
from hydroilqr.cli.parser import (
    DEFAULT_WORKERS,
    FIGURE_FORMATS,
    _mismatch,
    _nonnegative_float,
    _positive_float,
    _positive_int,
    _workers,
)
from hydroilqr.control.playback import (
    EARLY_ITERATIONS,
    REPLAN_EVERY,
    REPLAN_ITERATIONS,
    REPLAN_REGULARIZATION,
    WARM_STARTS,
)
from hydroilqr.control.windows import FEEDBACK_RATES
from hydroilqr.ilqr.options import KEYPOINT_MODES, SolverOptions
from hydroilqr.ilqr.solver import ILQR

#: The replans' keypoints by default (measured on the Kinova targets: docs/gait_study.md).
MPC_KEYPOINTS, MPC_KEYPOINT_INTERVAL = "interval", 2


def add_parser(subparsers) -> None:
    """Declare ``playback``."""
    play_p = subparsers.add_parser("playback", help="execute a saved plan in a finer simulation",
                                   description="Execute a saved plan in a separate "
                                   "simulation (1 ms steps by default): open loop with PD+, with "
                                   "the plan's iLQR policy, or replanning as it goes (mpc).")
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
    play_p.add_argument("--replan-every", type=_positive_int, default=REPLAN_EVERY,
                        help=f"mpc: plan knots executed between replans ({REPLAN_EVERY})")
    play_p.add_argument("--mpc-iterations", type=_positive_int, default=REPLAN_ITERATIONS,
                        help=f"mpc: iteration cap of each replan ({REPLAN_ITERATIONS}; 5 "
                        "before)")
    play_p.add_argument("--mpc-early-iterations", type=_positive_int, default=EARLY_ITERATIONS,
                        help=f"mpc: iteration cap of the replans in the first half of the plan "
                        f"({EARLY_ITERATIONS}; --mpc-iterations before)")
    play_p.add_argument("--mpc-regularization", type=_nonnegative_float,
                        default=REPLAN_REGULARIZATION, metavar="MU",
                        help=f"mpc: regularization at the start of each replan "
                        f"({REPLAN_REGULARIZATION:g}; 0: undamped Newton steps, as before)")
    play_p.add_argument("--mpc-warm-start", choices=WARM_STARTS, default="policy",
                        help="mpc: each replan starts from the previous one's feedback policy "
                        "rolled out from the state reached (policy, default) or its inputs "
                        "replayed open loop (inputs, as before)")
    play_p.add_argument("--mpc-carry-jacobians", action="store_true",
                        help="mpc: a replan's first linearization is the previous replan's "
                        "last, shifted (an approximation)")
    play_p.add_argument("--mpc-replan-start", action="store_true",
                        help="mpc: replan at the first knot too (as before; by default the "
                        "plan is that replan's solution)")
    play_p.add_argument("--mpc-retry-rejected", action="store_true",
                        help="mpc: a replan whose step is rejected iterates on with more "
                        "regularization up to its cap (as before; by default it keeps its "
                        "trajectory)")
    play_p.add_argument("--mpc-feedback", choices=FEEDBACK_RATES, default="step",
                        help="mpc: the policy reads the state at every simulated step against "
                        "the plan interpolated between knots (step, default) or at each knot, "
                        "holding its command (knot; runs before issue 22)")
    play_p.add_argument("--mpc-keypoints", choices=KEYPOINT_MODES, default=MPC_KEYPOINTS,
                        help=f"mpc: Jacobians of the replans only at keypoints "
                        f"({MPC_KEYPOINTS}; off: at every knot, as runs before issue 22)")
    play_p.add_argument("--mpc-keypoint-interval", type=_positive_int,
                        default=MPC_KEYPOINT_INTERVAL,
                        help=f"mpc: knots between keypoints ({MPC_KEYPOINT_INTERVAL})")
    play_p.add_argument("--mpc-budget", type=_positive_float, default=None, metavar="S",
                        help="mpc: solver seconds per replan; iterate while they last and "
                        "execute the best so far (default: none)")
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


def run(args: argparse.Namespace) -> int:
    """Play the plan under each asked controller: playback.npz, playback.json, the figure."""
    from hydroilqr.control.playback import play
    from hydroilqr.storage.atomic import check_output_dir, write_files_atomically
    from hydroilqr.storage.bundles import json_bytes, npz_bytes
    from hydroilqr.tasks.saved import load_plan
    from hydroilqr.viz.plots import tracked_paths_png

    saved = load_plan(args.result)
    example, problem, plan, meta = saved.example, saved.problem, saved.plan, saved.metadata
    out = check_output_dir(args.output or args.result / "playback")
    _check_divides("--time-step", args.time_step, plan.time_step)
    system = example.playback_system(problem, args.time_step, args.mismatch)

    configs = _configs(args)
    plan_points = example.tracked_point(problem, plan.xs)
    space = problem.dynamics.state_space
    runs, report, arrays = {}, [], {}
    replans = any(c.controller == "mpc" for _, c in configs)
    replan_options = SolverOptions(workers=args.workers or DEFAULT_WORKERS,
                                   keypoints=args.mpc_keypoints,
                                   keypoint_interval=args.mpc_keypoint_interval)
    with (ILQR(replan_options) if replans else contextlib.nullcontext()) as solver:
        played = [(label, c, play(plan, system, c, problem=problem, solver=solver))
                  for label, c in configs]
    for i, (label, config, run) in enumerate(played):
        points = example.tracked_point(problem, run.xs)
        runs[label] = (run.times, points)
        entry = _entry(args, label, config, run, space)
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


def _configs(args: argparse.Namespace) -> list:
    """(label, PlaybackConfig) of each run the flags ask for."""
    from hydroilqr.control.playback import PlaybackConfig

    def make_config(controller: str, speed: float) -> PlaybackConfig:
        return PlaybackConfig(controller, speed, args.reference_period, args.kp, args.kd,
                              replan_every=args.replan_every,
                              max_iterations=args.mpc_iterations,
                              early_iterations=args.mpc_early_iterations,
                              mpc_feedback=args.mpc_feedback, replan_budget=args.mpc_budget,
                              warm_start=args.mpc_warm_start,
                              replan_regularization=args.mpc_regularization,
                              replan_at_start=args.mpc_replan_start,
                              carry_jacobians=args.mpc_carry_jacobians,
                              stop_on_rejection=not args.mpc_retry_rejected)

    configs = ([("PD+ half speed", make_config("pd", 0.5)),
                ("PD+ full speed", make_config("pd", 1.0)),
                ("iLQR policy", make_config("ilqr", 1.0))] if args.standard
               else [(f"{args.controller} x{args.speed:g}",
                      make_config(args.controller, args.speed))])
    if args.mpc and all(c.controller != "mpc" for _, c in configs):
        configs.append(("MPC in the loop", make_config("mpc", 1.0)))
    return configs


def _entry(args: argparse.Namespace, label: str, config, run, space) -> dict:
    """A run's line of playback.json before its tracked point and task metrics."""
    return {"label": label, "controller": config.controller, "speed": config.speed,
            "saturated_fraction": run.saturated_fraction,
            **({"solver_seconds": run.solver_seconds, "real_time_factor": run.real_time_factor,
                "replan_every": config.replan_every, "mpc_feedback": config.mpc_feedback,
                "mpc_iterations": config.max_iterations,
                "mpc_early_iterations": config.early_iterations,
                "mpc_warm_start": config.warm_start,
                "mpc_regularization": config.replan_regularization,
                "mpc_replan_start": config.replan_at_start,
                "mpc_carry_jacobians": config.carry_jacobians,
                "mpc_stop_on_rejection": config.stop_on_rejection,
                "setup_seconds": run.setup_seconds,
                "replan_iterations": [iterations for _, iterations in run.replans],
                "mpc_keypoints": args.mpc_keypoints,
                "mpc_keypoint_interval": args.mpc_keypoint_interval}
               if config.controller == "mpc" else {}),
            # Whole-state miss at the end (tangent norm, mixed units): every example has it;
            # against the plan as executed at this speed (velocities scaled).
            "final_state_discrepancy": float(np.linalg.norm(
                space.diff(run.xs[-1], run.reference[-1])))}
