"""Tables of a real robustness run, and its portfolio's cuts checked against full member runs.

Reads the JSON lines of ``hydroilqr benchmark --suite robustness`` (``robustness.jsonl``, or
its stdout) and prints a Markdown table per system (cases, default worse than 1.01x, median and
worst cost ratio, cases at or below 0.9, total time of each solver and their ratio). With
``--full-runs`` (``bench_member_runs.py`` output: every member run alone to its own end), every
member the default's portfolio cancelled (or stopped as a stalled leader) in the real run is
looked up in its own full run: a *wrong cut* is one whose full run ended lower than the
portfolio's result (``relative_loss``: by how much, relative to the portfolio's cost).

Usage: python benchmarks/robustness_tables.py RUN.jsonl [--full-runs RUNS.jsonl ...]
"""

from __future__ import annotations

import argparse
import json
import statistics
from collections import defaultdict


def _rows(path: str) -> list[dict]:
    with open(path) as f:
        return [json.loads(line) for line in f if line.startswith("{")]


def _table(comparisons: list[dict]) -> list[str]:
    groups: dict[str, list[dict]] = defaultdict(list)
    for r in comparisons:
        groups[r["system"]].append(r)
    groups["all"] = comparisons
    lines = ["| | cases | default worse (> 1.01x) | median cost ratio | worst cost ratio "
             "| cases <= 0.9 | time default / vanilla |", "| --- " * 7 + "|"]
    for system, rs in groups.items():
        ratios = [r["cost_ratio"] for r in rs]
        td = sum(r["time_default_s"] for r in rs)
        tv = sum(r["time_vanilla_s"] for r in rs)
        lines.append(f"| {system} | {len(rs)} | {sum(x > 1.01 for x in ratios)} "
                     f"| {statistics.median(ratios):.3f} | {max(ratios):.3f} "
                     f"| {sum(x <= 0.9 for x in ratios)} | {td:.0f} s / {tv:.0f} s "
                     f"({td / tv:.2f}x) |")
    return lines


def _cuts(solves: list[dict], full: dict[tuple[str, str], dict]) -> dict:
    counted: dict[str, int] = defaultdict(int)
    wrong: dict[str, int] = defaultdict(int)
    worst: dict[str, float] = defaultdict(float)
    missing = 0
    details = []
    for s in solves:
        for m in s.get("members") or []:
            if m.get("status") not in ("cancelled", "stalled"):
                continue
            run = full.get((s["case"], m["name"]))
            if run is None:
                missing += 1
                continue
            how = m["status"]
            counted[how] += 1
            lower = run["cost"] < s["cost"] * (1 - 1e-9)
            wrong[how] += lower
            loss = (s["cost"] - run["cost"]) / s["cost"]
            worst[how] = max(worst[how], loss)
            details.append({"case": s["case"], "member": m["name"], "how": m["status"],
                            "cut_at": m["iterations"],
                            "cost_at_cut": m["cost"], "full_run_cost": run["cost"],
                            "full_run_iterations": run["iterations"],
                            "portfolio_cost": s["cost"], "wrong": bool(lower),
                            "relative_loss": loss})
    return {"cuts": dict(counted), "wrong_cuts": dict(wrong),
            "largest_relative_loss": dict(worst), "cuts_without_full_run": missing,
            "details": details}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("run")
    parser.add_argument("--full-runs", nargs="*", default=[])
    args = parser.parse_args()
    rows = _rows(args.run)
    print("\n".join(_table([r for r in rows if r.get("kind") == "comparison"])))
    if args.full_runs:
        full = {(r["case"], r["member"]): r for path in args.full_runs for r in _rows(path)}
        solves = [r for r in rows if r.get("kind") == "solve" and r.get("solver") == "default"]
        report = _cuts(solves, full)
        for d in report.pop("details"):
            print(json.dumps(d))
        print(json.dumps(report))


if __name__ == "__main__":
    main()
