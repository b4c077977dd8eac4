"""Saved results of the built-in tasks read back as problems and plans to replay, view or plot."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from hydroilqr.core.errors import InputError
from hydroilqr.core.result import SolveResult, SolveStatus
from hydroilqr.storage.results import (
    MPC_JSON,
    MPC_NPZ,
    LoadedResult,
    _check_trajectory,
    load_mpc,
    load_result,
)
from hydroilqr.tasks import get_example


def example_of(loaded: LoadedResult):
    """The :class:`~hydroilqr.tasks.base.Example` that wrote a loaded result."""
    name = loaded.metadata.get("example")
    if not name:
        raise InputError(f"{loaded.directory} was not written by an example (solve it again "
                         "in Python to get its problem)")
    return get_example(name)


def rebuild_problem(loaded: LoadedResult):
    """The :class:`~hydroilqr.problem.Problem` of a loaded result again, from the parameters
    its example stored."""
    example = example_of(loaded)
    params = loaded.metadata.get("problem", {}).get("metadata", {}).get("params")
    if params is None:
        raise InputError(f"{loaded.directory} does not record its problem parameters")
    return example.rebuild(params)


@dataclass(frozen=True)
class SavedPlan:
    """A saved trajectory ready to replay, view or plot.

    Attributes:
        example: The example that wrote it.
        problem: Its problem, rebuilt from the stored parameters.
        plan: A solve's result, or a receding-horizon run's executed trajectory with each
            step's first-knot gains (the policy the controller applied).
        metadata: The run's JSON metadata.
        kind: ``"solve"`` or ``"mpc"``.
    """

    example: object
    problem: object
    plan: SolveResult
    metadata: dict
    kind: str


def load_plan(directory: str | Path) -> SavedPlan:
    """Reads a ``solve`` or ``mpc`` result directory as a :class:`SavedPlan`."""
    directory = Path(directory)
    if not (directory / MPC_JSON).is_file() and not (directory / MPC_NPZ).is_file():
        loaded = load_result(directory)
        return SavedPlan(example_of(loaded), rebuild_problem(loaded), loaded.result,
                         loaded.metadata, "solve")
    arrays, meta = load_mpc(directory)
    try:
        example = get_example(meta["example"])
        problem = example.rebuild(meta["params"])
    except (KeyError, TypeError) as exc:
        raise InputError(f"{directory / MPC_JSON} lacks the run's example or parameters") from exc
    us = arrays["us"]
    plan = SolveResult(arrays["xs"], us, arrays["gains"], np.zeros_like(us), float("nan"),
                       SolveStatus.CONVERGED, (), 0.0, problem.dynamics.state_space,
                       problem.u_lower.copy(), problem.u_upper.copy(),
                       float(arrays["time_step"]), float("nan"))
    try:
        _check_trajectory(plan)
    except InputError as exc:
        raise InputError(f"{directory / MPC_NPZ}: {exc}; run mpc again") from exc
    return SavedPlan(example, problem, plan, meta, "mpc")


def initial_inputs(directory: str | Path, problem) -> np.ndarray:
    """The inputs of a saved result, checked against ``problem`` (for ``solve --init``).

    A result with another time step is resampled onto this problem's (each input held over its
    own step), e.g. to refine a 10 ms plan at 5 ms.

    Returns:
        (problem.horizon, problem.nu) inputs.
    """
    saved = load_result(directory).result
    try:
        us = problem.inputs_from(saved.us, saved.time_step)
    except InputError as exc:
        raise InputError(f"--init {directory}: {exc}") from exc
    expected = (problem.horizon, problem.nu)
    if us.shape != expected:
        raise InputError(f"--init {directory}: inputs have shape {us.shape}, this problem needs "
                         f"{expected}")
    return us
