"""A model started 0.5 mm short of contact: plain solve vs a contact-seeking first stage.

The pusher-box of the robustness suite (examples/data/pusher_box.*) with the pusher sphere 0.5 mm
short of the box's face: hydroelastic contact gives the cost no gradient, so a plain solve ends
with the cost unchanged (status no_contact_gradient; ``raw_status`` is what the solver's own
stopping rule said). With ``contact_seeking_problem(problem, [("pusher", "box")])`` solved first,
its inputs warm-start the user's problem. For reference, the same problem started 1 mm in
contact. Default and vanilla solvers, one JSON line per run.

Usage: python benchmarks/bench_seek_contact.py [--workers 2] [--horizon 50]
"""

from __future__ import annotations

import argparse
import json
import time
from dataclasses import replace

from hydroilqr import ILQR, SolverOptions
from hydroilqr.ilqr import solver as solver_module
from hydroilqr.ilqr.diagnosis import contact_seeking_problem, diagnose
from hydroilqr.tasks.robustness import pusher_problem

SHORT_X = -0.1405  # sphere (r 0.04) centre: 0.5 mm short of the face at x = -0.1


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--horizon", type=int, default=50)
    args = parser.parse_args()
    touching, us0 = pusher_problem(0.0, (0.2, 0.0), args.horizon)
    x0 = touching.x0.copy()
    x0[0] = SHORT_X
    short = replace(touching, x0=x0)
    raw = {}

    def keep_raw(problem, result):  # what the stopping rule said before the diagnosis
        raw["status"] = result.status.value
        return diagnose(problem, result)

    solver_module.diagnose = keep_raw
    for label, base in (("default", SolverOptions()), ("vanilla", SolverOptions.vanilla())):
        options = replace(base, workers=args.workers) if label == "default" else base
        with ILQR(options) as solver:
            for run, problem, stage in (("short-plain", short, None),
                                        ("short-seek", short,
                                         contact_seeking_problem(short, [("pusher", "box")])),
                                        ("touching", touching, None)):
                start = time.perf_counter()
                warm = solver.solve(stage, us0) if stage is not None else None
                result = solver.solve(problem, warm.us if warm is not None else us0)
                print(json.dumps({
                    "solver": label, "run": run, "status": result.status.value,
                    "raw_status": raw["status"], "cost": result.cost,
                    "initial_cost": result.initial_cost, "iterations": result.iterations,
                    "stage_iterations": warm.iterations if warm is not None else 0,
                    "box_x_final": float(result.xs[-1, 2]),
                    "time_s": time.perf_counter() - start, "hint": result.hint}), flush=True)


if __name__ == "__main__":
    main()
