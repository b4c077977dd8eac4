"""The README demo, timed: ``hydroilqr solve cart-pole-wall`` against ``--solver vanilla``.

Runs the two commands (and any ``--variant 'NAME=ARGS'``) as fresh processes, taking turns,
``--rounds`` times; prints one JSON line per run (wall seconds of the whole command, the solve
time it reports, cost, iterations) and a summary line with the medians and the ratios
vanilla / default of the wall time and of the solve time.

Usage: python benchmarks/bench_demo.py [--rounds 5] [--variant 'single=--strategy single']
"""

from __future__ import annotations

import argparse
import json
import shlex
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path


def _run(args: list[str], out: Path) -> dict:
    start = time.perf_counter()
    proc = subprocess.run([sys.executable, "-m", "hydroilqr.cli", "solve", "cart-pole-wall",
                           *args, "-o", str(out)], capture_output=True, text=True, check=True)
    wall = time.perf_counter() - start
    line = json.loads(proc.stdout.strip().splitlines()[-1])
    return {"wall_s": wall, "solve_s": line["solve_time"], "cost": line["cost"],
            "iterations": line["iterations"], "member": line.get("member")}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rounds", type=int, default=5)
    parser.add_argument("--variant", action="append", default=[], metavar="NAME=ARGS")
    args = parser.parse_args()
    variants = {"default": [], "vanilla": ["--solver", "vanilla"]}
    for item in args.variant:
        name, _, rest = item.partition("=")
        variants[name] = shlex.split(rest)
    runs: dict[str, list[dict]] = {name: [] for name in variants}
    with tempfile.TemporaryDirectory() as tmp:
        for r in range(args.rounds):
            names = list(variants) if r % 2 == 0 else list(variants)[::-1]
            for name in names:
                run = _run(variants[name], Path(tmp) / name)
                runs[name].append(run)
                print(json.dumps({"variant": name, "round": r, **run}), flush=True)
    medians = {name: {k: statistics.median(x[k] for x in rs) for k in ("wall_s", "solve_s")}
               for name, rs in runs.items()}
    summary = {"kind": "summary", "rounds": args.rounds, "medians": medians,
               "costs": {name: rs[0]["cost"] for name, rs in runs.items()}}
    for name in variants:
        if name != "vanilla":
            summary[f"vanilla_over_{name}"] = {
                k: medians["vanilla"][k] / medians[name][k] for k in ("wall_s", "solve_s")}
    print(json.dumps(summary), flush=True)


if __name__ == "__main__":
    main()
