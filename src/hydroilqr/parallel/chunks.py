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


def guided_chunks(costs: np.ndarray, parts: int) -> list[tuple[int, int]]:
    """Contiguous (start, stop) pieces of range(len(costs)) of decreasing total cost, for a pool
    that hands them out as its ``parts`` workers free up.

    Each piece takes half of the remaining cost's fair share, remaining / (2 parts), but no
    less than an eighth of the whole's, total / (8 parts), and at least one item: a worker that
    a mispredicted cost or a busy core holds back is made up for by the small pieces at the
    end, where one piece per worker would leave the others idle until it finishes; the floor
    keeps the round trips few (about 4 to 8 pieces per worker).
    """
    n = len(costs)
    parts = max(1, parts)
    costs = np.maximum(np.asarray(costs, dtype=float), 1e-12)
    cumulative = np.concatenate([[0.0], np.cumsum(costs)])
    out, start = [], 0
    while start < n:
        remaining = cumulative[-1] - cumulative[start]
        share = max(remaining / (2 * parts), cumulative[-1] / (8 * parts))
        target = cumulative[start] + share
        stop = max(start + 1, int(np.searchsorted(cumulative, target, side="right")) - 1)
        out.append((start, min(stop, n)))
        start = min(stop, n)
    return out
