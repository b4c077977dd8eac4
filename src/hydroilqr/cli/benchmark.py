"""``hydroilqr benchmark``: the default solver against the paper's algorithm on every example,
timed; with ``--suite robustness`` the fixed grid of untuned problems instead."""

from __future__ import annotations

import argparse
import json
import os
from dataclasses import fields
from pathlib import Path

from hydroilqr.cli.common import _json_line
from hydroilqr.cli.parser import _nonnegative_int, _option_overrides, _positive_int, _workers
from hydroilqr.core.errors import InputError, check_choice
from hydroilqr.ilqr.options import SolverOptions
from hydroilqr.tasks.benchmark import EXAMPLE_CASES


def add_parser(subparsers) -> None:
    """Declare ``benchmark`` (its ``--suite`` flags included)."""
    bench_p = subparsers.add_parser("benchmark",
                                    help="default solver vs the paper's algorithm, timed",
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
                         "vanilla on the same workers (see hydroilqr.tasks.robustness)")
    bench_p.add_argument("--holdout-seed", type=_nonnegative_int, default=None, metavar="SEED",
                         help="with --suite: cart-pole and pusher cases drawn from the grid's "
                         "ranges with this seed instead (a held-out check)")
    bench_p.add_argument("--quick", action="store_true",
                         help="with --suite: a two-case smoke subset at short horizons")
    bench_p.add_argument("--solver-options", type=Path, default=None, metavar="JSON",
                         help="with --suite: SolverOptions fields of the candidate (a JSON "
                         "object, e.g. a result.json's 'options'; its workers are --workers'); "
                         "--option applies last")
    bench_p.add_argument("--option", action="append", default=[], metavar="NAME=VALUE",
                         help="with --suite: set a SolverOptions field of the candidate")
    bench_p.add_argument("--resolves", type=_positive_int, default=10,
                         help="receding-horizon windows of the mini-cheetah case (10)")
    bench_p.add_argument("--no-scaling", action="store_true", help="skip the worker scaling")
    bench_p.add_argument("--output", "-o", type=Path, default=Path("results/benchmark"),
                         help="output directory (default results/benchmark)")


def run(args: argparse.Namespace) -> int:
    """Every case under both solvers: benchmark.jsonl, iteration_times.png, a table."""
    from hydroilqr.storage.atomic import check_output_dir, write_files_atomically
    from hydroilqr.tasks.benchmark import run_all
    from hydroilqr.viz.plots import iteration_time_boxplot_png
    from hydroilqr.viz.progress import comparison_table

    if args.suite == "robustness":
        return _run_robustness(args)
    if args.quick or args.solver_options or args.option or args.holdout_seed is not None:
        raise InputError("--quick, --holdout-seed, --solver-options and --option need --suite "
                         "robustness")
    check_output_dir(args.output)
    cases = _case_list(args.cases) or EXAMPLE_CASES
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


def _case_list(text: str | None) -> tuple[str, ...] | None:
    """``--cases`` as names (None when not given); one that names nothing is an error, not
    the whole suite."""
    if text is None:
        return None
    cases = tuple(c.strip() for c in text.split(",") if c.strip())
    if not cases:
        raise InputError(f"--cases {text!r} names no case; give comma-separated names (or "
                         "globs with --suite), or leave --cases out for all of them")
    return cases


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
    overrides = _option_overrides(args.option)
    if "workers" in overrides:  # the suite runs both solvers on --workers: it would be ignored
        raise InputError("--option workers: with --suite both solvers run on --workers N; give "
                         "that instead")
    changes.update(overrides)
    try:
        return SolverOptions(**changes)
    except TypeError as exc:
        raise InputError(f"solver options: {exc}") from None


def _run_robustness(args: argparse.Namespace) -> int:
    """The robustness suite, candidate vs vanilla: robustness.jsonl, ratios.png, a table."""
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
    patterns = _case_list(args.cases)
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
