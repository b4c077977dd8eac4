"""The interface every example exposes to the CLI, sweeps, playback and benchmarks."""

from __future__ import annotations

import argparse
from abc import ABC, abstractmethod
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from hydroilqr.core.errors import InputError
from hydroilqr.model.dynamics import DrakeDynamics
from hydroilqr.problem import Problem


@dataclass(frozen=True)
class RecedingHorizonSetup:
    """What the receding-horizon driver needs from an example.

    Attributes:
        make_problem: ``make_problem(k0, x_start)`` -> the window problem at absolute knot k0.
        x0: Start state. us0: Initial guess of the first window (window, nu).
        dynamics: The system. window: Steps per window.
        identity: JSON-able parameters (a resumed run must match them).
        summarize: ``summarize(xs, us)`` -> task metrics of the stitched trajectory.
        identity_defaults: What each (nested) key of ``identity`` meant before it existed, for
            resuming older checkpoints (a key without an entry there refuses them).
        summarize_push: ``summarize_push(xs, us, push)`` -> recovery metrics after a
            :class:`~hydroilqr.control.windows.Push` (None: the example takes no push).
        lateral_velocity_index: Index in v of the velocity a sideways push changes.
        push_recovery_time: Seconds a push must leave before the run's end (its metrics look
            at them).
        shift, resolves, iterations: The run's steps executed per resolve, resolves and
            iteration cap per resolve when the command line does not give them.
    """

    make_problem: Callable[[int, np.ndarray], Problem]
    x0: np.ndarray
    us0: np.ndarray
    dynamics: DrakeDynamics
    window: int
    identity: dict = field(default_factory=dict)
    summarize: Callable[[np.ndarray, np.ndarray], dict] | None = None
    identity_defaults: dict = field(default_factory=dict)
    summarize_push: Callable | None = None
    lateral_velocity_index: int | None = None
    push_recovery_time: float = 0.0
    shift: int = 4
    resolves: int = 100
    iterations: int = 5


class Example(ABC):
    """One paper experiment: builds its problem and initial guess, and scores a trajectory."""

    name: str = ""
    description: str = ""
    mpc_description: str = ""  # what ``hydroilqr mpc NAME`` does (default: description)
    #: Default camera of ``view`` (a viewer.CameraView text: side, front, top, iso or
    #: "azimuth,elevation[,distance]").
    view_camera: str = "iso"
    #: Whether a filmstrip's camera travels with the robot (for a robot that walks away).
    filmstrip_follow: bool = False

    def add_arguments(self, parser: argparse.ArgumentParser) -> None:
        """Adds the example's own CLI options (the common ones are added by the CLI)."""
        del parser  # no options of its own unless overridden

    @abstractmethod
    def build(self, args: argparse.Namespace) -> tuple[Problem, np.ndarray]:
        """The problem and initial input guess (N, nu) for parsed CLI ``args``."""

    def warm_start_stages(self, problem: Problem) -> list[Problem]:
        """Problems solved first, in order, each warm-starting the next and the last ``problem``.

        For costs that give the initial guess no gradient (e.g. towards a contact not yet made);
        ``solve`` runs them unless ``--init`` provides a warm start.
        """
        del problem
        return []

    def receding_horizon(self, args: argparse.Namespace) -> RecedingHorizonSetup:
        """The set-up of ``hydroilqr mpc`` for this example, from parsed CLI ``args``."""
        raise InputError(f"example {self.name!r} has no receding-horizon task")

    def rebuild(self, params: dict) -> Problem:
        """The problem again from the ``params`` its metadata stored (for playback/viewing)."""
        raise InputError(f"example {self.name!r} cannot rebuild its problem from a result")

    def summarize(self, problem: Problem, xs: np.ndarray, us: np.ndarray) -> dict:
        """Task metrics of a trajectory, stored in the result metadata."""
        return {}

    def target(self, problem: Problem) -> np.ndarray | None:
        """(3,) world position the task aims for, marked in views; None if it has none."""
        del problem
        return None

    def tracked_point(self, problem: Problem, xs: np.ndarray) -> np.ndarray | None:
        """(len(xs), 3) path of the point that matters (ball, base) for plots; None if none."""
        return None

    def playback_system(self, problem: Problem, time_step: float,
                        mismatch: dict[str, float] | None = None) -> DrakeDynamics:
        """The execution system for playback: the planning system at ``time_step``.

        ``mismatch`` maps parameter names to relative changes (0.1 = +10 %); examples that
        support model mismatch override this.
        """
        if mismatch:
            raise InputError(f"example {self.name!r} has no model-mismatch parameters")
        return problem.dynamics.with_config(time_step=time_step)
