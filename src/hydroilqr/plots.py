"""Figures made from results (they only read results; they never run the solver).

Every function returns PNG bytes, so callers can write them atomically with the result files.
"""

from __future__ import annotations

import io
from collections.abc import Mapping, Sequence

import matplotlib

matplotlib.use("Agg")  # headless: figures go to files only
import matplotlib.pyplot as plt
import numpy as np

from .result import SolveResult


def _png(fig) -> bytes:
    buffer = io.BytesIO()
    fig.savefig(buffer, format="png", dpi=120, bbox_inches="tight")
    plt.close(fig)
    return buffer.getvalue()


def convergence_png(results: Mapping[str, SolveResult], title: str = "") -> bytes:
    """Cost after each iteration (log scale) for one or more labelled solves."""
    fig, (ax_cost, ax_time) = plt.subplots(1, 2, figsize=(10, 3.8))
    for label, result in results.items():
        h = result.history_arrays()
        iterations = np.concatenate([[0], h["iteration"]])
        costs = np.concatenate([[result.initial_cost], h["cost"]])
        ax_cost.semilogy(iterations, costs, marker=".", label=f"{label} ({result.cost:.4g})")
        elapsed = np.concatenate(
            [[0.0], np.cumsum(h["time_derivatives"] + h["time_backward"] + h["time_forward"])]
        )
        ax_time.semilogy(elapsed, costs, marker=".", label=label)
    ax_cost.set_xlabel("iteration")
    ax_cost.set_ylabel("cost")
    ax_time.set_xlabel("solver time [s]")
    ax_time.set_ylabel("cost")
    for ax in (ax_cost, ax_time):
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize=8)
    if title:
        fig.suptitle(title)
    return _png(fig)


def modulus_sweep_png(
    moduli: Sequence[float],
    max_overlap: Sequence[float],
    costs: Sequence[float],
    tunnelled: Sequence[bool],
    title: str = "",
) -> bytes:
    """The paper's Fig. 8: maximum tip/wall overlap (top) and optimal cost (bottom) vs modulus."""
    moduli = np.asarray(moduli, dtype=float)
    overlap = np.asarray(max_overlap, dtype=float)
    costs = np.asarray(costs, dtype=float)
    tunnelled = np.asarray(tunnelled, dtype=bool)
    fig, (ax_o, ax_c) = plt.subplots(2, 1, figsize=(6, 6), sharex=True)
    ax_o.loglog(moduli, overlap * 100.0, "o-", color="tab:blue")
    ax_o.loglog(
        moduli[tunnelled],
        overlap[tunnelled] * 100.0,
        "x",
        color="tab:red",
        ms=10,
        label="tunnelled through the wall",
    )
    ax_o.set_ylabel("max overlap [cm]")
    ax_c.loglog(moduli, costs, "o-", color="tab:green")
    ax_c.loglog(moduli[tunnelled], costs[tunnelled], "x", color="tab:red", ms=10)
    ax_c.set_ylabel("optimal cost")
    ax_c.set_xlabel("hydroelastic modulus [Pa]")
    for ax in (ax_o, ax_c):
        ax.grid(True, which="both", alpha=0.3)
    if np.any(tunnelled):
        ax_o.legend(fontsize=8)
    if title:
        fig.suptitle(title)
    return _png(fig)


def iteration_time_boxplot_png(samples: Mapping[str, Sequence[float]], title: str = "") -> bytes:
    """Box plot of seconds per iteration for each labelled example (the paper's Fig. 9)."""
    labels = list(samples)
    fig, ax = plt.subplots(figsize=(max(4.0, 1.4 * len(labels)), 3.8))
    ax.boxplot([np.asarray(samples[k], dtype=float) for k in labels], tick_labels=labels)
    ax.set_yscale("log")
    ax.set_ylabel("iteration time [s]")
    ax.grid(True, which="both", axis="y", alpha=0.3)
    plt.setp(ax.get_xticklabels(), rotation=20, ha="right")
    if title:
        ax.set_title(title)
    return _png(fig)


def tracked_paths_png(plan_times: np.ndarray, plan_points: np.ndarray,
                      runs: Mapping[str, tuple[np.ndarray, np.ndarray]],
                      target: Sequence[float] | None = None, title: str = "") -> bytes:
    """Planned vs executed path of a tracked point (x, y, z against time; the paper's Fig. 7).

    Args:
        plan_times: (N+1,) plan times in s (on the execution clock of each run, see below).
        plan_points: (N+1, 3) planned positions.
        runs: label -> (times (M+1,), points (M+1, 3)); times are execution times divided by
            nothing: each run is drawn on normalized time t / t_end so that half-speed runs
            line up with the plan.
        target: Optional (3,) target position, drawn as dashed lines.
    """
    fig, axes = plt.subplots(1, 3, figsize=(12, 3.6), sharex=True)
    span = plan_times[-1] if plan_times[-1] > 0 else 1.0
    for i, (ax, label) in enumerate(zip(axes, ("x", "y", "z"), strict=True)):
        ax.plot(plan_times / span, plan_points[:, i], "k-", lw=2.5, label="planned")
        for name, (times, points) in runs.items():
            ax.plot(times / (times[-1] or 1.0), points[:, i], lw=1.3, label=name)
        if target is not None:
            ax.axhline(target[i], color="grey", ls="--", lw=1, label="target")
        ax.set_xlabel("normalized time t / T")
        ax.set_ylabel(f"{label} [m]")
        ax.grid(True, alpha=0.3)
    axes[0].legend(fontsize=8)
    if title:
        fig.suptitle(title)
    return _png(fig)


def base_velocity_png(runs: Mapping[str, tuple[np.ndarray, np.ndarray, float]],
                      title: str = "") -> bytes:
    """Forward base velocity against time, actual (solid) and desired (dashed): paper Fig. 4.

    Args:
        runs: label -> (times (M,), forward velocities (M,), desired velocity).
    """
    fig, ax = plt.subplots(figsize=(7, 3.6))
    for i, (label, (times, velocity, desired)) in enumerate(runs.items()):
        color = f"C{i}"
        ax.plot(times, velocity, color=color, lw=1.5, label=f"{label} actual")
        ax.axhline(desired, color=color, ls="--", lw=1.2, label=f"{label} desired")
    ax.set_xlabel("time [s]")
    ax.set_ylabel("forward base velocity [m/s]")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8, ncol=2)
    if title:
        ax.set_title(title)
    return _png(fig)


def gait_diagram_png(times: np.ndarray, contacts: np.ndarray, labels: Sequence[str],
                     title: str = "") -> bytes:
    """Foot contact over time: one row per foot, a bar where the foot touches the ground."""
    fig, ax = plt.subplots(figsize=(8, 0.5 * len(labels) + 1.2))
    dt = times[1] - times[0] if len(times) > 1 else 1.0
    for row in range(len(labels)):
        on = contacts[:, row]
        starts = np.flatnonzero(on & ~np.concatenate([[False], on[:-1]]))
        ends = np.flatnonzero(on & ~np.concatenate([on[1:], [False]]))
        ax.broken_barh([(times[a], times[b] - times[a] + dt) for a, b in zip(starts, ends,
                                                                               strict=True)],
                       (row - 0.4, 0.8), color=f"C{row}")
    ax.set_yticks(range(len(labels)), labels)
    ax.set_ylim(-0.6, len(labels) - 0.4)
    ax.invert_yaxis()
    ax.set_xlabel("time [s]")
    ax.grid(True, axis="x", alpha=0.3)
    if title:
        ax.set_title(title)
    return _png(fig)


def ratio_scatter_png(comparisons: Sequence[Mapping], title: str = "") -> bytes:
    """Cost ratio vs time ratio (default / vanilla, log axes), one point per case, coloured by
    ``system``; the lines at 1 split better/worse and faster/slower."""
    fig, ax = plt.subplots(figsize=(6.4, 4.8))
    systems = sorted({c["system"] for c in comparisons})
    for system in systems:
        points = [c for c in comparisons if c["system"] == system]
        ax.scatter([c["time_ratio"] for c in points], [c["cost_ratio"] for c in points],
                   label=f"{system} ({len(points)})", alpha=0.8)
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.axhline(1.0, color="0.5", lw=0.8)
    ax.axvline(1.0, color="0.5", lw=0.8)
    ax.set_xlabel("time ratio (default / vanilla)")
    ax.set_ylabel("cost ratio (default / vanilla)")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8)
    if title:
        ax.set_title(title)
    return _png(fig)
