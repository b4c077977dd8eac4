"""Shared fixtures."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).parent))  # the picklable test systems in systems.py
# Test modules share helpers by module name across sub-directories; with every directory on the
# path a single file runs alone as it does in the whole suite.
for _directory in sorted(Path(__file__).parent.iterdir()):
    if _directory.is_dir() and not _directory.name.startswith((".", "_")):
        sys.path.append(str(_directory))


@pytest.fixture
def rng() -> np.random.Generator:
    """A seeded generator so every test is reproducible."""
    return np.random.default_rng(20261213)
