"""What governs the Mini Cheetah's gait: one setting changed at a time (issue 13, item 1).

Each row runs ``hydroilqr mpc mini-cheetah`` through the library (some settings, such as the time
step and friction, have no CLI flag) for --resolves windows and prints one JSON line: pair
correlations, duty factors, mean stride frequency, longest flight, mean foot slip at the contact
point, the velocity over the last second, ``trot_like``, iterations per resolve and solver
seconds (not comparable between rows when the machine is shared).

Every row keeps the simulated time (resolves x shift x dt) of the baseline, 60 x 4 x 5 ms = 1.2 s
by default: the 4 ms row executes 5 steps per resolve and plans 50-step (0.2 s) windows.

A receding-horizon run is causal, so the first R resolves of a longer run with the same settings
are this run bit for bit: ``--from DIR`` scores the first --resolves resolves of a saved ``mpc``
result instead of solving (its row name is taken from --rows).

Usage:
    python benchmarks/bench_gait_study.py --rows baseline,dt-4ms [--resolves 60] [--v-des 1.0]
    python benchmarks/bench_gait_study.py --rows baseline --from results/mini-cheetah-v1.0
    python benchmarks/bench_gait_study.py --list
"""

from __future__ import annotations

import argparse
import json
import time
from dataclasses import asdict, replace
from pathlib import Path

import numpy as np

from hydroilqr import ILQR, SolverOptions
from hydroilqr.control.checkpoint import CHECKPOINT_JSON, CHECKPOINT_NPZ
from hydroilqr.control.receding import RecedingHorizon
from hydroilqr.control.windows import STATS_FIELDS, RecedingHorizonConfig
from hydroilqr.storage.bundles import clean_json
from hydroilqr.tasks.mini_cheetah.gait import gait_summary
from hydroilqr.tasks.mini_cheetah.task import (
    MiniCheetahBuilder,
    MiniCheetahParams,
    MiniCheetahTask,
    params_from_dict,
)

#: name -> (what changes, params changes, config changes, option changes); config changes are
#: RecedingHorizonConfig fields (max_iterations 5 unless given), option changes SolverOptions
#: fields.
ROWS: dict[str, tuple[str, dict, dict, dict]] = {
    # The CLI's defaults before issue 22 (today's 2 iterations per resolve are row k-2; the
    # recovery cap never fires on the planning model), kept so the rows stay comparable.
    "baseline": ("defaults: dt 5 ms, window 40, shift 4, 5 iterations, lagged, mu 0.5/0.6, "
                 "halfspace, ramp 0.4 s", {}, {}, {}),
    "dt-4ms": ("dt 4 ms (authors' code), window 50, shift 5", {"time_step": 0.004, "window": 50},
               {"shift": 5}, {}),
    "friction-1.0": ("ground friction mu 1.0/1.0 (feet 0.5/0.6: contact 0.67/0.75)",
                     {"builder": MiniCheetahBuilder(mu_dynamic=1.0, mu_static=1.0)}, {}, {}),
    "friction-1.0-both": ("contact friction 1.0/1.0 (ground and feet)", {
        "builder": MiniCheetahBuilder(mu_dynamic=1.0, mu_static=1.0, robot_friction=(1.0, 1.0))},
        {}, {}),
    "friction-0.3-both": ("contact friction 0.3/0.3 (ground and feet)", {
        "builder": MiniCheetahBuilder(mu_dynamic=0.3, mu_static=0.3, robot_friction=(0.3, 0.3))},
        {}, {}),
    "foot-mesh-0.035": ("foot sphere mesh hint 0.035 m (coarser than the radius)",
                        {"builder": MiniCheetahBuilder(foot_resolution_hint=0.035)}, {}, {}),
    "foot-mesh-0.01": ("foot sphere mesh hint 0.01 m (finer; ~5x the autodiff cost)",
                       {"builder": MiniCheetahBuilder(foot_resolution_hint=0.01)}, {}, {}),
    "body-modulus-1e5": ("body box modulus 1e5 Pa",
                         {"builder": MiniCheetahBuilder(body_modulus=1e5)}, {}, {}),
    "iterations-rule": ("up to 20 iterations per resolve (the stopping rule ends them)", {},
                        {"max_iterations": 20}, {}),
    "window-0.3s": ("window 60 steps (0.3 s)", {"window": 60}, {}, {}),
    "shift-2": ("shift 2 (twice the resolves)", {}, {"shift": 2}, {}),
    "similar": ("contact approximation similar", {"contact_approximation": "similar"}, {}, {}),
    "sap": ("contact approximation sap", {"contact_approximation": "sap"}, {}, {}),
    "ground-box": ("the paper's 25 x 25 x 1 m ground box", {"builder": MiniCheetahBuilder(
        ground="box")}, {}, {}),
    "ramp-0": ("the paper's step target (no ramp)", {"ramp_time": 0.0}, {}, {}),
    "prior-1000": ("optional trot prior W = 1000", {"trot_prior": 1000.0}, {}, {}),
    # Issue 22: iterations per resolve, a time budget, derivative interpolation, planning step.
    "k-1": ("1 iteration per resolve (real-time iteration)", {}, {"max_iterations": 1}, {}),
    "k-2": ("2 iterations per resolve", {}, {"max_iterations": 2}, {}),
    "k-3": ("3 iterations per resolve", {}, {"max_iterations": 3}, {}),
    "budget-1.5s": ("at most 5 iterations within 1.5 s of solver time per resolve", {},
                    {"resolve_budget": 1.5}, {}),
    "keypoints-2": ("Jacobians every 2nd knot, interpolated (K 5)", {}, {},
                    {"keypoints": "interval", "keypoint_interval": 2}),
    "keypoints-4": ("Jacobians every 4th knot, interpolated (K 5)", {}, {},
                    {"keypoints": "interval", "keypoint_interval": 4}),
    "adaptive-4": ("adaptive keypoints from every 4th knot, tolerance 0.1 (K 5)", {}, {},
                   {"keypoints": "adaptive", "keypoint_interval": 4}),
    "k-2-keypoints-2": ("2 iterations per resolve, Jacobians every 2nd knot", {},
                        {"max_iterations": 2}, {"keypoints": "interval", "keypoint_interval": 2}),
    "dt-10ms": ("plan at dt 10 ms, window 20, shift 2 (the same 0.2 s windows, K 5)",
                {"time_step": 0.01, "window": 20}, {"shift": 2}, {}),
    "dt-10ms-k-2": ("plan at dt 10 ms, window 20, shift 2, 2 iterations per resolve",
                    {"time_step": 0.01, "window": 20}, {"shift": 2, "max_iterations": 2}, {}),
}


def run_row(name: str, resolves: int, v_des: float, workers: int,
            checkpoint: Path | None = None) -> dict:
    _, param_changes, config_changes, option_changes = ROWS[name]
    params = replace(MiniCheetahParams(v_des=v_des), **param_changes)
    task = MiniCheetahTask(params)
    shift = config_changes.get("shift", 4)
    # The same simulated time as the baseline's resolves x 4 steps x 5 ms.
    resolves = round(resolves * 4 * 0.005 / (shift * params.time_step))
    config = RecedingHorizonConfig(**{"max_iterations": 5, **config_changes,
                                      "window": params.window, "resolves": resolves})
    start = time.perf_counter()
    with ILQR(SolverOptions(workers=workers, **option_changes)) as solver:
        result = RecedingHorizon(solver, task.window_problem, config).run(
            task.x0, task.initial_guess(), checkpoint_dir=checkpoint,
            identity={"params": asdict(params)})
    elapsed = time.perf_counter() - start
    iterations = [s.iterations for s in result.stats]
    jacobians = sum(s.jacobians for s in result.stats)
    return row_metrics(name, task, result.xs, result.us, resolves, iterations, elapsed,
                       jacobians=jacobians)


def from_result(name: str, directory: Path, resolves: int) -> dict:
    """The row from a finished ``mpc`` result, or from the checkpoint of an unfinished one."""
    if (directory / "mpc.json").is_file():
        meta = json.loads((directory / "mpc.json").read_text())
        data = np.load(directory / "mpc.npz")
        params, stats = meta["params"], meta["stats"]
        iterations = [s["iterations"] for s in stats]
        seconds = [s["solve_time"] for s in stats]
        jacobians = [s.get("jacobians", 0) for s in stats]
    else:
        meta = json.loads((directory / CHECKPOINT_JSON).read_text())
        data = np.load(directory / CHECKPOINT_NPZ)
        params, stats = meta["identity"]["params"], data["stats"]  # CLI or this script
        iterations = [int(row[STATS_FIELDS.index("iterations")]) for row in stats]
        seconds = [float(row[STATS_FIELDS.index("solve_time") - 1]) for row in stats]
        column = STATS_FIELDS.index("jacobians") - 1
        jacobians = [int(row[column]) if len(row) > column else 0 for row in stats]
        meta["execute_time_step"] = meta["identity"].get("execute_time_step")
    if meta.get("execute_time_step") is not None or meta.get("push") is not None:
        raise SystemExit(f"{directory} was executed on another plant or pushed")
    if len(iterations) < resolves:
        raise SystemExit(f"{directory} holds {len(iterations)} resolves, not {resolves}")
    task = MiniCheetahTask(params_from_dict(params))
    steps = resolves * meta["config"]["shift"]
    return row_metrics(name, task, data["xs"][: steps + 1], data["us"][:steps], resolves,
                       iterations[:resolves], sum(seconds[:resolves]), source=str(directory),
                       jacobians=sum(jacobians[:resolves]))


def row_metrics(name: str, task: MiniCheetahTask, xs: np.ndarray, us: np.ndarray,
                resolves: int, iterations: list[int], elapsed: float, source: str = "",
                jacobians: int = 0) -> dict:
    """The row's JSON: gait metrics, iterations, knots linearized (``jacobians``, reused ones
    not counted; 0 for runs before issue 22) and solver seconds."""
    s = gait_summary(task, xs, us)
    loaded = list(s["foot_slip_speed"].values())
    return {
        "row": name, "change": ROWS[name][0], "v_des": task.params.v_des, "resolves": resolves,
        "simulated_s": round((len(xs) - 1) * task.params.time_step, 4),
        "corr_diagonal": s["correlation_diagonal"], "corr_lateral": s["correlation_lateral"],
        "corr_front_back": s["correlation_front_back"], "duty_factor": s["duty_factor"],
        "stride_hz_mean": s["stride_frequency_mean_hz"], "longest_flight_s": s["longest_flight_s"],
        "slip_mean_m_s": float(np.mean(loaded)),
        "body_clearance_min_m": s["body_clearance_min_m"],
        "v_mean_last_s": s["mean_forward_velocity_last_s"],
        "v_error_last_s": s["velocity_error_last_s"], "upright": s["upright"],
        "trot_like": s["trot_like"], "iterations_mean": float(np.mean(iterations)),
        "iterations_total": int(np.sum(iterations)), "jacobians": int(jacobians),
        "solver_s": round(elapsed, 1),
        **({"from": source} if source else {}),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rows", default="baseline", help="comma-separated row names")
    parser.add_argument("--resolves", type=int, default=60,
                        help="baseline resolves (others keep its simulated time)")
    parser.add_argument("--v-des", type=float, default=1.0)
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--from", dest="source", type=Path, default=None,
                        help="score the first --resolves resolves of this mpc result")
    parser.add_argument("--checkpoint", type=Path, default=None,
                        help="write a checkpoint per resolve here (a killed row can then be "
                        "scored with --from)")
    parser.add_argument("--list", action="store_true", help="list the rows and exit")
    args = parser.parse_args()
    if args.list:
        for name, (change, *_) in ROWS.items():
            print(f"{name:16s} {change}")
        return
    for name in args.rows.split(","):
        if name not in ROWS:
            raise SystemExit(f"unknown row {name!r}; --list shows them")
        row = (from_result(name, args.source, args.resolves) if args.source is not None
               else run_row(name, args.resolves, args.v_des, args.workers,
                            args.checkpoint and args.checkpoint / name))
        print(json.dumps(clean_json(row)), flush=True)  # NaN correlations as null


if __name__ == "__main__":
    main()
