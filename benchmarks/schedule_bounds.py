"""Bounds on what any portfolio schedule of the recorded members can reach (issue 21).

Reads full member runs (``bench_member_runs.py``: every member alone to its own end, serially)
and prints one JSON line per bound, all relative to the paper's member (its own full run):

- ``oracle``: a schedule that knew beforehand which member to run and when to stop: per case the
  least serial seconds any member needs to reach 1.01 x the paper's final cost, summed over the
  cases, over the paper's summed seconds. No rule can do better with these members and these
  iteration costs.
- ``reference``: a portfolio that keeps the paper's member and lets it run to its own end takes
  at least that member's time: the sum of its seconds over the paper's (1.0 by definition) --
  the floor of every schedule that keeps the guarantee by running the reference out.
- ``subset``: for every set of members *without* the paper's, the best final cost of the set per
  case: median ratio to the paper's, worst, the cases above 1.01, and the set's summed seconds
  (every member to its end) over the paper's.

Usage: python benchmarks/schedule_bounds.py RUNS.jsonl [RUNS2.jsonl ...] [--members a,b,c]
"""

from __future__ import annotations

import argparse
import itertools
import json
import statistics
from collections import defaultdict


def seconds(history: dict, upto: int | None = None) -> float:
    """Serial seconds of a run's first ``upto`` iterations (all if None)."""
    parts = ("time_derivatives", "time_backward", "time_forward")
    return float(sum(sum(history[p][:upto]) for p in parts))


def time_to(run: dict, target: float) -> float | None:
    """Serial seconds until ``run``'s cost first reached ``target`` (None: never)."""
    for k, cost in enumerate(run["history"]["cost"]):
        if cost <= target:
            return seconds(run["history"], k + 1)
    return None


def load(paths: list[str]) -> dict[str, dict[str, dict]]:
    runs: dict[str, dict[str, dict]] = defaultdict(dict)
    for path in paths:
        with open(path) as f:
            for line in f:
                record = json.loads(line)
                runs[record["case"]][record["member"]] = record
    return {case: members for case, members in runs.items() if "paper" in members}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("runs", nargs="+")
    parser.add_argument("--members", default="damped,damped-kp,paper-kp,light")
    args = parser.parse_args()
    runs = load(args.runs)
    others = [m for m in args.members.split(",") if all(m in r for r in runs.values())]
    paper_s = sum(seconds(r["paper"]["history"]) for r in runs.values())

    oracle, slowest = 0.0, []
    for case, members in runs.items():
        target = 1.01 * members["paper"]["cost"]
        reach = [t for m in members.values() if (t := time_to(m, target)) is not None]
        oracle += min(reach)
        slowest.append((min(reach) / seconds(members["paper"]["history"]), case))
    print(json.dumps({"bound": "oracle", "cases": len(runs), "time_ratio": oracle / paper_s,
                      "slowest_cases": sorted(slowest)[-3:]}))
    print(json.dumps({"bound": "reference", "cases": len(runs), "time_ratio": 1.0}))

    for size in range(1, len(others) + 1):
        for subset in itertools.combinations(others, size):
            ratios, above, spent = [], [], 0.0
            for case, members in runs.items():
                ratio = min(members[m]["cost"] for m in subset) / members["paper"]["cost"]
                ratios.append(ratio)
                spent += sum(seconds(members[m]["history"]) for m in subset)
                if ratio > 1.01:
                    above.append([case, round(ratio, 3)])
            print(json.dumps({"bound": "subset", "members": list(subset), "cases": len(runs),
                              "median_cost_ratio": statistics.median(ratios),
                              "worst_cost_ratio": max(ratios), "above_1.01": len(above),
                              "time_ratio": spent / paper_s, "above": above[:5]}))


if __name__ == "__main__":
    main()
