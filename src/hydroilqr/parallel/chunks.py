"""Splitting a run of knots into contiguous pieces for workers."""

from __future__ import annotations

import itertools

import numpy as np


def contiguous_chunks(count: int, parts: int) -> list[tuple[int, int]]:
    """Splits range(count) into at most ``parts`` contiguous (start, stop) near-equal pieces."""
    parts = max(1, min(parts, count))
    edges = np.linspace(0, count, parts + 1).round().astype(int)
    return [(int(a), int(b)) for a, b in itertools.pairwise(edges) if b > a]


def balanced_chunks(costs: np.ndarray, parts: int) -> list[tuple[int, int]]:
    """Contiguous (start, stop) pieces of range(len(costs)) with near-equal total cost."""
    n = len(costs)
    parts = max(1, min(parts, n))
    cumulative = np.concatenate([[0.0], np.cumsum(np.maximum(costs, 1e-12))])
    targets = cumulative[-1] * np.arange(1, parts) / parts
    inner = np.searchsorted(cumulative, targets)
    edges = np.unique(np.concatenate([[0], np.clip(inner, 1, n - 1), [n]]))
    return [(int(a), int(b)) for a, b in itertools.pairwise(edges) if b > a]
