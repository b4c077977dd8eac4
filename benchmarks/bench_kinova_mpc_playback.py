"""Kinova ``playback --controller mpc`` by several source trees, alternating, one JSON line per run.

Each variant is a label, a ``src`` directory put on PYTHONPATH and extra playback flags; rounds
run every variant once, in order, on every plan, so load changes hit them alike. A line gives
the playback's own solver seconds, real-time factor and the ball's target miss.

Usage (the plans from ``hydroilqr solve kinova-ball --scenario S --control-reference gravity
--target-weight 1000 -o PLAN``)::

    python benchmarks/bench_kinova_mpc_playback.py --plans left=PLAN_L,lift=PLAN_Z \\
        --variant 387f68d=/tmp/baseline/src --variant new=src --rounds 3 --out /tmp/bench
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np


def _pair(text: str) -> tuple[str, str]:
    name, _, value = text.partition("=")
    if not name or not value:
        raise argparse.ArgumentTypeError(f"expected NAME=VALUE, got {text!r}")
    return name, value


def run_once(src: str, plan: str, out: Path, flags: list[str]) -> dict:
    """One playback by the tree at ``src``; its mpc run's line of playback.json."""
    env = {**os.environ, "PYTHONPATH": str(Path(src).resolve())}
    # The venv's console script: its entry point resolves in whichever tree PYTHONPATH names.
    command = [str(Path(sys.executable).with_name("hydroilqr")), "playback", plan, "--controller",
               "mpc",
               "-o", str(out), *flags]
    subprocess.run(command, env=env, check=True, stdout=subprocess.DEVNULL)
    (entry,) = json.loads((out / "playback.json").read_text())["runs"]
    # Trees before issue 22 do not report the real-time factor: seconds per executed second.
    with np.load(out / "playback.npz") as arrays:
        duration = float(arrays["run0_times"][-1] - arrays["run0_times"][0])
    entry.setdefault("real_time_factor", entry["solver_seconds"] / duration)
    return entry


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--plans", required=True,
                        help="NAME=DIR,... saved kinova-ball plans")
    parser.add_argument("--variant", type=_pair, action="append", required=True,
                        help="LABEL=SRC[,flag,flag...]: a source tree and its playback flags")
    parser.add_argument("--rounds", type=int, default=1)
    parser.add_argument("--out", type=Path, required=True)
    args = parser.parse_args()
    plans = [_pair(item) for item in args.plans.split(",")]
    for round_ in range(1, args.rounds + 1):
        for scenario, plan in plans:
            for label, spec in args.variant:
                src, *flags = spec.split(",")
                out = args.out / f"{scenario}-{label}-{round_}"
                entry = run_once(src, plan, out, flags)
                print(json.dumps({
                    "round": round_, "scenario": scenario, "variant": label, "flags": flags,
                    "solver_seconds": round(entry["solver_seconds"], 3),
                    "real_time_factor": round(entry["real_time_factor"], 2),
                    "miss_cm": round(100 * entry["task"]["ball_error"], 3),
                    "load": round(os.getloadavg()[0], 1)}), flush=True)


if __name__ == "__main__":
    main()
