"""The interface every example exposes to the CLI, sweeps and benchmarks."""

from __future__ import annotations

import argparse
from abc import ABC, abstractmethod

import numpy as np

from ..problem import Problem


class Example(ABC):
    """One paper experiment: builds its problem and initial guess, and scores a trajectory."""

    name: str = ""
    description: str = ""

    def add_arguments(self, parser: argparse.ArgumentParser) -> None:
        """Adds the example's own CLI options (the common ones are added by the CLI)."""
        del parser  # no options of its own unless overridden

    @abstractmethod
    def build(self, args: argparse.Namespace) -> tuple[Problem, np.ndarray]:
        """The problem and initial input guess (N, nu) for parsed CLI ``args``."""

    def summarize(self, problem: Problem, xs: np.ndarray, us: np.ndarray) -> dict:
        """Task metrics of a trajectory, stored in the result metadata."""
        return {}
