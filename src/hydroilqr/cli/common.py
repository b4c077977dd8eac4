"""What several commands share beyond their flags: the JSON line they print, reading a saved
result back, its title, and the check that a simulation step fits a plan's step."""

from __future__ import annotations

import json
from pathlib import Path

from hydroilqr.core.errors import InputError


def _json_line(data: dict) -> str:
    """One JSON line with non-finite numbers as null (valid JSON, unlike json.dumps' NaN)."""
    from hydroilqr.storage.bundles import clean_json

    return json.dumps(clean_json(data))


def _solve_result(directory: Path):
    """(example, problem, LoadedResult) of a solve result."""
    from hydroilqr.storage.results import load_result
    from hydroilqr.tasks.saved import example_of, rebuild_problem

    loaded = load_result(directory)
    return example_of(loaded), rebuild_problem(loaded), loaded


def _load_trajectory(directory: Path):
    """(example, problem, xs, dt, metadata) of a solve or mpc result."""
    from hydroilqr.tasks.saved import load_plan

    saved = load_plan(directory)
    return saved.example, saved.problem, saved.plan.xs, saved.plan.time_step, saved.metadata


def _task_title(example, meta: dict) -> str:
    """The example's name with its scenario, if any (e.g. 'kinova-ball forward')."""
    params = meta.get("params") or meta.get("problem", {}).get("metadata", {}).get("params", {})
    scenario = meta.get("summary", {}).get("scenario") or params.get("scenario")
    return f"{example.name} {scenario}" if scenario else example.name


def _check_divides(option: str, step: float, plan_step: float) -> None:
    """A simulation step must divide the plan's step, or the plan's knots fall between steps."""
    ratio = plan_step / step
    if round(ratio) < 1 or abs(ratio - round(ratio)) > 1e-9 * ratio:
        raise InputError(f"{option} {step:g} s must divide the plan's step {plan_step:g} s "
                         "(be that step over a whole number)")
