"""Figures made from results (they only read results; they never run the solver).

Every function returns the file's bytes (PNG at ``DPI`` by default, or SVG/PDF with ``fmt``), so
callers can write them atomically with the result files. Figures use constrained layout, so
labels never overlap neighbouring panels.
"""

from __future__ import annotations

import io
import os
import tempfile
from collections.abc import Mapping, Sequence

import matplotlib

matplotlib.use("Agg")  # headless: figures go to files only
import matplotlib.pyplot as plt
import matplotlib.ticker
import numpy as np

from hydroilqr.core.errors import InputError
from hydroilqr.core.result import SolveResult

#: File formats of every figure: raster PNG or vector SVG/PDF.
FORMATS = ("png", "svg", "pdf")
#: Resolution of PNG figures, dots per inch.
DPI = 150
# Legends sit in a fixed corner: matplotlib's loc='best' search takes seconds on long curves
# under load, and then warns.


def _figure(*args, **kwargs):
    return plt.subplots(*args, layout="constrained", **kwargs)


def _save(fig, fmt: str = "png") -> bytes:
    if fmt not in FORMATS:
        plt.close(fig)
        raise InputError(f"figure format must be one of {', '.join(FORMATS)}, got {fmt!r}")
    buffer = io.BytesIO()
    fig.savefig(buffer, format=fmt, dpi=DPI)
    plt.close(fig)
    return buffer.getvalue()


def readable_log_axis(axis) -> None:
    """Labels a log axis (after its data are drawn) with round numbers inside the range used.

    Matplotlib labels only powers of ten, so a range within one decade gets no label; here
    1-9 per decade label ranges under 1.5 decades, 1, 2 and 5 ranges under 4.
    """
    lo, hi = sorted(axis.get_view_interval())
    decades = np.log10(hi / lo) if lo > 0 and hi > 0 else np.inf
    subs = (np.arange(1.0, 10.0) if decades < 1.5 else (1.0, 2.0, 5.0) if decades < 4
            else (1.0,))
    axis.set_major_locator(matplotlib.ticker.LogLocator(base=10, subs=subs))
    axis.set_major_formatter(matplotlib.ticker.FuncFormatter(lambda v, _: f"{v:g}"))
    axis.set_minor_locator(matplotlib.ticker.LogLocator(base=10, subs=np.arange(1.0, 10.0)))
    axis.set_minor_formatter(matplotlib.ticker.NullFormatter())


def convergence_png(results: Mapping[str, SolveResult], title: str = "",
                    fmt: str = "png") -> bytes:
    """Cost after each iteration (log scale; linear if some cost is 0) for one or more labelled
    solves; of a portfolio, the winning member's curve and where each other member ended (its
    own seconds)."""
    fig, (ax_cost, ax_time) = _figure(1, 2, figsize=(10, 3.8))
    plotted = []
    for label, result in results.items():
        h = result.history_arrays()
        iterations = np.concatenate([[0], h["iteration"]])
        costs = np.concatenate([[result.initial_cost], h["cost"]])
        name = f"{label}: {result.member}" if result.member else label
        ax_cost.plot(iterations, costs, marker=".", label=f"{name} ({result.cost:.4g})")
        elapsed = np.concatenate([[0.0], np.cumsum(result.iteration_times())])
        ax_time.plot(elapsed, costs, marker=".", label=name)
        plotted.extend(costs)
        for other in result.members:
            if other.get("chosen"):
                continue
            text = f"{label}: {other['name']} ({other['cost']:.4g}, {other['status']})"
            ax_cost.plot([other["iterations"]], [other["cost"]], "x", label=text)
            ax_time.plot([other["time_s"]], [other["cost"]], "x", label=text)
            plotted.append(other["cost"])
    plotted = np.asarray(plotted, dtype=float)
    # A log axis needs positive values (a cost of exactly 0 made matplotlib warn).
    log = bool(np.any(plotted > 0) and np.all(plotted[np.isfinite(plotted)] > 0))
    ax_cost.set_xlabel("iteration")
    ax_cost.set_ylabel("cost")
    ax_time.set_xlabel("solver time [s]")
    ax_time.set_ylabel("cost")
    for ax in (ax_cost, ax_time):
        if log:
            ax.set_yscale("log")
            readable_log_axis(ax.yaxis)
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(loc="upper right", fontsize=8)
    if title:
        fig.suptitle(title)
    return _save(fig, fmt)


def modulus_sweep_png(
    moduli: Sequence[float],
    max_overlap: Sequence[float],
    costs: Sequence[float],
    tunnelled: Sequence[bool],
    title: str = "",
    fmt: str = "png",
) -> bytes:
    """The paper's Fig. 8: maximum tip/wall overlap (top) and optimal cost (bottom) vs modulus."""
    moduli = np.asarray(moduli, dtype=float)
    overlap = np.asarray(max_overlap, dtype=float)
    costs = np.asarray(costs, dtype=float)
    tunnelled = np.asarray(tunnelled, dtype=bool)
    fig, (ax_o, ax_c) = _figure(2, 1, figsize=(6, 6), sharex=True)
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
        readable_log_axis(ax.yaxis)
        ax.grid(True, which="both", alpha=0.3)
    if np.any(tunnelled):
        ax_o.legend(loc="upper right", fontsize=8)
    if title:
        fig.suptitle(title)
    return _save(fig, fmt)


def iteration_time_boxplot_png(samples: Mapping[str, Sequence[float]], title: str = "",
                               fmt: str = "png") -> bytes:
    """Box plot of seconds per iteration for each labelled example (the paper's Fig. 9)."""
    labels = list(samples)
    fig, ax = _figure(figsize=(max(4.0, 1.4 * len(labels)), 3.8))
    ax.boxplot([np.asarray(samples[k], dtype=float) for k in labels], tick_labels=labels)
    ax.set_yscale("log")
    readable_log_axis(ax.yaxis)
    ax.set_ylabel("iteration time [s]")
    ax.grid(True, which="both", axis="y", alpha=0.3)
    plt.setp(ax.get_xticklabels(), rotation=20, ha="right")
    if title:
        ax.set_title(title)
    return _save(fig, fmt)


def tracked_paths_png(plan_times: np.ndarray, plan_points: np.ndarray,
                      runs: Mapping[str, tuple[np.ndarray, np.ndarray]],
                      target: Sequence[float] | None = None, title: str = "",
                      saturation: Mapping[str, tuple[np.ndarray, np.ndarray]] | None = None,
                      shared_scale: bool = False, fmt: str = "png") -> bytes:
    """Planned vs executed path of a tracked point (x, y, z against time; the paper's Fig. 7).

    Args:
        plan_times: (N+1,) plan times in s.
        plan_points: (N+1, 3) planned positions.
        runs: label -> (times (M+1,), points (M+1, 3)); each run is drawn on normalized time
            t / t_end so that half-speed runs line up with the plan.
        target: Optional (3,) target position, drawn as dashed lines.
        title: Figure title (name the task and scenario).
        saturation: Optional label -> (times (M,), saturated (M,) bool: a command clipped at an
            effort limit); adds a panel with each run's saturated share over time, and the
            share overall in the legend.
        shared_scale: Give the x/y/z panels one scale (the same metres per panel height), so
            small drifts look small beside large motions.
        fmt: File format (png, svg, pdf).
    """
    panels = 4 if saturation else 3
    fig, axes = _figure(1, panels, figsize=(3.6 * panels + 1.0, 3.6), sharex=True)
    span = plan_times[-1] if plan_times[-1] > 0 else 1.0
    labels = {name: name for name in runs}
    if saturation:
        for name, (_, saturated) in saturation.items():
            if name in labels:
                labels[name] = f"{name} (saturated {100 * np.mean(saturated):.0f} %)"
    for i, (ax, label) in enumerate(zip(axes[:3], ("x", "y", "z"), strict=True)):
        ax.plot(plan_times / span, plan_points[:, i], "k-", lw=2.5, label="planned")
        for j, (name, (times, points)) in enumerate(runs.items()):
            ax.plot(times / (times[-1] or 1.0), points[:, i], lw=1.3, color=f"C{j}",
                    label=labels[name])
        if target is not None:
            ax.axhline(target[i], color="grey", ls="--", lw=1, label="target")
        ax.set_xlabel("normalized time t / T")
        ax.set_ylabel(f"{label} [m]")
        ax.grid(True, alpha=0.3)
    if shared_scale:
        limits = [ax.get_ylim() for ax in axes[:3]]
        half = 0.5 * max(hi - lo for lo, hi in limits)
        for ax, (lo, hi) in zip(axes[:3], limits, strict=True):
            mid = 0.5 * (lo + hi)
            ax.set_ylim(mid - half, mid + half)
    if saturation:
        ax = axes[3]
        for j, (name, (times, saturated)) in enumerate(saturation.items()):
            t = times / (times[-1] or 1.0)
            window = max(1, len(saturated) // 25)  # a moving share over 4 % of the run
            share = np.convolve(saturated.astype(float), np.ones(window) / window, mode="same")
            ax.plot(t, 100 * share, lw=1.3, color=f"C{j}", label=name)
        ax.set_ylim(-3, 103)
        ax.set_xlabel("normalized time t / T")
        ax.set_ylabel("commands at an effort limit [%]")
        ax.grid(True, alpha=0.3)
    axes[0].legend(loc="upper right", fontsize=7)
    if title:
        fig.suptitle(title)
    return _save(fig, fmt)


def base_velocity_png(runs: Mapping[str, tuple[np.ndarray, np.ndarray, float]],
                      title: str = "", fmt: str = "png") -> bytes:
    """Forward base velocity against time, actual (solid) and desired (dashed): paper Fig. 4.

    Args:
        runs: label -> (times (M,), forward velocities (M,), desired velocity).
    """
    fig, ax = _figure(figsize=(7, 3.6))
    for i, (label, (times, velocity, desired)) in enumerate(runs.items()):
        color = f"C{i}"
        ax.plot(times, velocity, color=color, lw=1.5, label=f"{label} actual")
        ax.axhline(desired, color=color, ls="--", lw=1.2, label=f"{label} desired")
    ax.set_xlabel("time [s]")
    ax.set_ylabel("forward base velocity [m/s]")
    ax.grid(True, alpha=0.3)
    ax.legend(loc="upper right", fontsize=8, ncol=2)
    if title:
        ax.set_title(title)
    return _save(fig, fmt)


def gait_diagram_png(times: np.ndarray, contacts: np.ndarray, labels: Sequence[str],
                     title: str = "", fmt: str = "png") -> bytes:
    """Foot contact over time: one row per foot, a bar where the foot touches the ground."""
    fig, ax = _figure(figsize=(8, 0.5 * len(labels) + 1.2))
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
    return _save(fig, fmt)


def filmstrip(images: Sequence[np.ndarray], labels: Sequence[str] | None = None,
              title: str = "", fmt: str = "png") -> bytes:
    """Snapshots side by side, each captioned (e.g. with its time): the paper's Figs. 3 and 5.

    Args:
        images: (H, W, 3) uint8 images, one per knot, all of one size.
        labels: One caption per image (None: none, e.g. when the images carry their time).
        title: Figure title.
        fmt: File format (png, svg, pdf).
    """
    if not images or (labels is not None and len(images) != len(labels)):
        raise InputError("a filmstrip needs at least one image and one label per image")
    labels = labels if labels is not None else [""] * len(images)
    height, width = images[0].shape[:2]
    panel = 3.2
    fig, axes = _figure(1, len(images), figsize=(panel * len(images),
                                                 panel * height / width + 0.5), squeeze=False)
    for ax, image, label in zip(axes[0], images, labels, strict=True):
        ax.imshow(image)
        if label:
            ax.set_title(label, fontsize=10)
        ax.set_axis_off()
    if title:
        fig.suptitle(title)
    return _save(fig, fmt)


def video_bytes(frames: Sequence[np.ndarray], fps: float, suffix: str = ".gif") -> bytes:
    """An animated GIF (Pillow) or MP4 (imageio's ffmpeg, the ``video`` extra) of the frames.

    Args:
        frames: (H, W, 3) uint8 images.
        fps: Frames per second (> 0).
        suffix: ``.gif`` or ``.mp4``.
    """
    if not frames:
        raise InputError("a video needs at least one frame")
    if not (np.isfinite(fps) and fps > 0):
        raise InputError(f"fps must be positive, got {fps!r}")
    suffix = suffix.lower()
    if suffix == ".gif":
        from PIL import Image

        images = [Image.fromarray(np.asarray(f, dtype=np.uint8)) for f in frames]
        buffer = io.BytesIO()
        images[0].save(buffer, format="GIF", save_all=True, append_images=images[1:],
                       duration=max(20, round(1000 / fps)), loop=0)
        return buffer.getvalue()
    if suffix == ".mp4":
        try:
            import imageio.v2 as imageio
        except ImportError as exc:
            raise InputError("MP4 needs imageio with its ffmpeg: pip install "
                             "'hydroilqr[video]' (or write a .gif)") from exc
        with tempfile.TemporaryDirectory(prefix="hydroilqr_video_") as tmp:
            path = os.path.join(tmp, "video.mp4")
            imageio.mimwrite(path, [np.asarray(f, dtype=np.uint8) for f in frames], fps=fps,
                             format="FFMPEG", codec="libx264", quality=8)
            with open(path, "rb") as f:
                return f.read()
    raise InputError(f"video must be .gif or .mp4, got {suffix!r}")


def ratio_scatter_png(comparisons: Sequence[Mapping], title: str = "") -> bytes:
    """Cost ratio vs time ratio (default / vanilla, log axes), one point per case, coloured by
    ``system``; the lines at 1 split better/worse and faster/slower."""
    fig, ax = _figure(figsize=(6.4, 4.8))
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
    ax.legend(loc="upper right", fontsize=8)
    if title:
        ax.set_title(title)
    return _save(fig, "png")
