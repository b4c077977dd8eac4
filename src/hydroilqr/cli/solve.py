"""``hydroilqr solve EXAMPLE``: solve one example problem and save the result."""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

from hydroilqr.cli.common import _json_line, _task_title
from hydroilqr.cli.parser import _add_solver_arguments, _options, _Parser, _positive_float
from hydroilqr.cli.scale_out import add_scale_out_arguments, open_pool
from hydroilqr.cli.signals import stop_on_signal
from hydroilqr.core.errors import InputError
from hydroilqr.core.result import SolveStatus
from hydroilqr.ilqr.solver import ILQR
from hydroilqr.tasks import EXAMPLES, get_example


def add_parser(subparsers) -> None:
    """Declare ``solve`` and one sub-command per example, each with its own and solver flags."""
    solve_p = subparsers.add_parser(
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
        add_scale_out_arguments(ex_p)
        ex_p.add_argument(
            "--init",
            type=Path,
            default=None,
            metavar="RESULT_DIR",
            help="warm start from the inputs of a saved result (same horizon and inputs)",
        )
        ex_p.add_argument(
            "--seek-contact", action="append", default=[], metavar="BODY_A,BODY_B",
            help="first solve a stage that also prices the gap between these bodies until they "
            "touch (repeatable; 'world' for geometry welded to the world)",
        )
        ex_p.add_argument(
            "--time-limit", type=_positive_float, default=None, metavar="S",
            help="stop after S seconds of solving (warm-start stages included) with the best "
            "trajectory so far and its policy (status time_limit)",
        )
        ex_p.add_argument(
            "--output",
            "-o",
            type=Path,
            default=None,
            help=f"result directory (default results/{example.name})",
        )


def _initial_inputs(directory: Path, problem) -> np.ndarray:
    """The inputs of a saved result for ``--init`` (see io.initial_inputs)."""
    from hydroilqr.tasks.saved import initial_inputs

    return initial_inputs(directory, problem)


def _body_pairs(items: list[str]) -> list[tuple[str, str]]:
    """``--seek-contact A,B`` values as (A, B) pairs."""
    pairs = []
    for item in items:
        names = [n.strip() for n in item.split(",")]
        if len(names) != 2 or not all(names):
            raise InputError(f"--seek-contact needs BODY_A,BODY_B, got {item!r}")
        pairs.append((names[0], names[1]))
    return pairs


def _solve_all(solver, problem, us0, stages, callback, time_limit: float | None):
    """The warm-start stages, then the problem, within ``time_limit`` seconds in all (None: no
    limit); (result, the stages' records). A stage that stops on the callback (a signal)
    or the limit ends the stages; the problem is then only evaluated at its inputs so far."""
    deadline = None if time_limit is None else time.perf_counter() + time_limit

    def remaining() -> float | None:
        # A spent budget still allows one iteration (0 would mean no limit).
        return None if deadline is None else max(deadline - time.perf_counter(), 1e-9)

    stage_records = []
    for stage in stages:
        warm = solver.solve(stage, stage.inputs_from(us0, problem.dynamics.time_step),
                            callback=callback, final_policy=False, time_limit=remaining())
        us0 = problem.inputs_from(warm.us, stage.dynamics.time_step)
        stage_records.append({"cost": warm.cost, "iterations": warm.iterations,
                              "solve_time": warm.solve_time, "status": warm.status.value,
                              "params": stage.metadata.get("params")})
        if warm.status in (SolveStatus.INTERRUPTED, SolveStatus.TIME_LIMIT):
            state = solver.start(problem, us0)
            state.status = warm.status
            return solver.finish(state), stage_records
    return solver.solve(problem, us0, callback=callback, time_limit=remaining()), stage_records


def run(args: argparse.Namespace) -> int:
    """Solve (after any warm-start stages), save the result and print its JSON line.

    A first SIGTERM or Ctrl-C during the solve stops it after the running iteration: the best
    trajectory so far is written (status ``interrupted``) and the exit status is 143 / 130.
    """
    from hydroilqr.storage.atomic import check_output_dir
    from hydroilqr.viz.progress import IterationTable

    example = get_example(args.example)
    out = check_output_dir(args.output or Path("results") / example.name)
    options = _options(args)
    problem, us0 = example.build(args)
    stages = [] if args.init is not None else example.warm_start_stages(problem)
    if args.init is not None:
        us0 = _initial_inputs(args.init, problem)
    if args.seek_contact:
        from hydroilqr.ilqr.diagnosis import contact_seeking_problem

        stages.append(contact_seeking_problem(problem, _body_pairs(args.seek_contact)))
    table = IterationTable(title=f"{example.name} ({args.solver})") if args.verbose else None
    with (stop_on_signal(table) as callback, open_pool(args) as pool,
          ILQR(options, pool=pool) as solver):
        result, stage_records = _solve_all(solver, problem, us0, stages, callback,
                                           args.time_limit or options.time_limit or None)
        _save(args, example, out, problem, options, result, stage_records)
    if callback.signum is not None:
        print(f"hydroilqr: interrupted: the best trajectory so far is in {out}",
              file=sys.stderr)
    return callback.exit_status


def _save(args, example, out: Path, problem, options, result, stage_records) -> None:
    """Writes the result directory and prints the solve's JSON line (and its hint)."""
    from hydroilqr.storage.results import save_result
    from hydroilqr.viz.plots import convergence_png

    summary = example.summarize(problem, result.xs, result.us)
    if stage_records:
        summary["warm_start_stages"] = stage_records
    png = convergence_png({args.solver: result}, title=_task_title(example, {"summary": summary}))
    save_result(
        out,
        result,
        problem,
        options,
        summary=summary,
        extra={"example": example.name, "command": sys.argv[1:], "executor": args.executor},
        attachments={"convergence.png": png},
    )
    print(
        _json_line(
            {
                "example": example.name,
                "status": result.status.value,
                "cost": round(result.cost, 6),
                "iterations": result.iterations,
                "solve_time": round(result.solve_time, 3),  # seconds, as in result.json
                **({"member": result.member} if result.member else {}),
                "output": str(out),
                **({"hint": result.hint} if result.hint else {}),
                **({"warm_start_iterations": sum(r["iterations"] for r in stage_records),
                    "warm_start_time": round(sum(r["solve_time"] for r in stage_records), 3)}
                   if stage_records else {}),
                **{k: v for k, v in summary.items() if not isinstance(v, list)},
            }
        )
    )
    if result.hint:
        print(f"hydroilqr: {result.status.value}: {result.hint}", file=sys.stderr)
