"""``hydroilqr view RESULT``: a saved trajectory in Meshcat (standalone HTML, a live server),
PNG snapshots, a filmstrip and a video; the filmstrip helpers ``mpc --filmstrip`` uses too."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from hydroilqr.cli.common import _load_trajectory, _task_title
from hydroilqr.cli.parser import FIGURE_FORMATS, _positive_int
from hydroilqr.core.errors import InputError


def add_parser(subparsers) -> None:
    """Declare ``view``."""
    view_p = subparsers.add_parser("view", help="Meshcat playback of a result (HTML, live, PNGs)",
                                   description="Show a saved trajectory in Meshcat with the "
                                   "hydroelastic contact surfaces: a standalone HTML file, a live "
                                   "server, snapshots.")
    view_p.add_argument("result", type=Path, help="result directory (solve or mpc)")
    view_p.add_argument("--html", type=Path, default=None,
                        help="HTML file to write (default RESULT/view.html)")
    view_p.add_argument("--live", action="store_true",
                        help="also play it in a live Meshcat server (prints the URL)")
    view_p.add_argument("--loops", type=_positive_int, default=1, help="live repetitions (1)")
    view_p.add_argument("--snapshots", type=str, default=None,
                        help="comma-separated knots to render as PNG (e.g. 0,25,49): bodies, "
                        "contact surfaces by pressure, target, time")
    view_p.add_argument("--camera", type=str, default=None,
                        help="view: side, front, top, iso or AZIMUTH,ELEVATION[,DISTANCE] "
                        "(degrees, m; framed on the scene when no distance; default: the "
                        "example's, e.g. side-on for the cart-pole)")
    view_p.add_argument("--filmstrip", type=_positive_int, default=None, metavar="K",
                        help="also write RESULT/filmstrip.png: K knots side by side (the "
                        "--snapshots knots if given)")
    view_p.add_argument("--video", type=Path, default=None,
                        help="also write a video of every knot: .gif (Pillow) or .mp4 "
                        "(needs the 'video' extra: imageio with its ffmpeg)")
    view_p.add_argument("--format", choices=FIGURE_FORMATS, default="png",
                        help="filmstrip file format (png at 150 dpi, or vector svg/pdf)")


def _check_renderer() -> None:
    from hydroilqr.viz.snapshots import kHasRenderEngineVtk

    if not kHasRenderEngineVtk:
        raise InputError("--filmstrip needs Drake's VTK renderer, which this build lacks")


#: Most snapshots in one filmstrip: 24 panels of 480 px make an 11520 px wide image (the paper's
#: have 6 to 8; matplotlib cannot save one past 65536 px).
MAX_FILMSTRIP = 24


def _check_filmstrip(option: str, k: int, knots: int) -> None:
    """A filmstrip of ``k`` panels must fit the result's ``knots`` and the image size."""
    if k > knots:
        raise InputError(f"{option} {k}: the result has only {knots} knots")
    if k > MAX_FILMSTRIP:
        raise InputError(f"{option} {k}: at most {MAX_FILMSTRIP} snapshots fit one filmstrip "
                         f"({MAX_FILMSTRIP} x 480 px wide); use --video for every knot")


def _outputs(args: argparse.Namespace, html: Path, knots: list[int] | None) -> dict[str, Path]:
    """What each output option writes to (snapshots and filmstrip go into the result)."""
    out = {"--html": html}
    for k in knots or ():
        out[f"--snapshots knot {k}"] = args.result / f"snapshot_{k:04d}.png"
    if args.filmstrip:
        out["--filmstrip"] = args.result / f"filmstrip.{args.format}"
    if args.video is not None:
        out["--video"] = args.video
    return out


def _check_distinct(outputs: dict[str, Path], result: Path, listed) -> None:
    """Two outputs on one path would silently overwrite each other in the batch, and one on a
    file of the result (``listed`` in its JSON) would break it."""
    seen: dict[Path, str] = {(result / str(name)).resolve(): "the result itself"
                             for name in listed}
    for option, path in outputs.items():
        key = path.resolve()
        if key in seen:
            raise InputError(f"{option} {path} is also where {seen[key]} writes; give them "
                             "different files")
        seen[key] = option


def _even_knots(n: int, k: int) -> list[int]:
    """k knot indices evenly spaced over 0..n-1."""
    return np.linspace(0, n - 1, k).round().astype(int).tolist()


def _filmstrip(example, dynamics, xs: np.ndarray, dt: float, knots: list[int], title: str,
               fmt: str = "png", camera=None, target=None) -> bytes:
    """The knots rendered side by side (each snapshot is labelled with its time); the camera
    travels with the robot where the example asks for it (``filmstrip_follow``)."""
    from hydroilqr.viz.camera import CameraView
    from hydroilqr.viz.plots import filmstrip
    from hydroilqr.viz.snapshots import snapshot_images

    camera = camera or CameraView.parse(example.view_camera)
    images = snapshot_images(dynamics, xs, knots, width=480, height=360, camera=camera,
                             time_step=dt, target=target,
                             follow=example.filmstrip_follow and isinstance(camera, CameraView))
    return filmstrip(images, title=title, fmt=fmt)


def run(args: argparse.Namespace) -> int:
    """Write view.html and whatever snapshots, filmstrip and video were asked for."""
    from hydroilqr.storage.atomic import check_output_dir, check_output_file, write_files_atomically
    from hydroilqr.viz.camera import CameraView
    from hydroilqr.viz.html_page import record_html
    from hydroilqr.viz.live import play_live
    from hydroilqr.viz.plots import video_bytes
    from hydroilqr.viz.snapshots import snapshot_images, snapshot_pngs

    example, problem, xs, dt, meta = _load_trajectory(args.result)
    camera = CameraView.parse(args.camera or example.view_camera)
    target = example.target(problem)
    title = _task_title(example, meta)
    if args.video is not None and args.video.suffix.lower() not in (".gif", ".mp4"):
        raise InputError(f"--video must end in .gif or .mp4, got {args.video}")
    html_path = check_output_file(args.html or args.result / "view.html", "--html")
    if args.snapshots or args.filmstrip:
        check_output_dir(args.result, "snapshot directory")
    if args.video is not None:
        check_output_file(args.video, "--video")
    knots = None
    if args.snapshots:
        try:
            knots = [int(k) for k in args.snapshots.split(",") if k.strip()]
        except ValueError as exc:
            raise InputError(f"--snapshots must be comma-separated knot numbers: {exc}") from exc
    if args.filmstrip:  # before anything renders
        _check_filmstrip("--snapshots" if knots else "--filmstrip",
                         len(knots) if knots else args.filmstrip, len(xs))
    _check_distinct(_outputs(args, html_path, knots), args.result, meta.get("files") or {})
    files = {}
    files[html_path] = record_html(problem.dynamics, xs, dt, title=title, camera=camera,
                                   target=target).encode()
    snapshots = []
    common = {"camera": camera, "time_step": dt, "target": target}
    if knots:
        for k, png in zip(knots, snapshot_pngs(problem.dynamics, xs, knots, **common),
                          strict=True):
            path = args.result / f"snapshot_{k:04d}.png"
            files[path] = png
            snapshots.append(str(path))
    filmstrip_path = None
    if args.filmstrip:
        strip = knots or _even_knots(len(xs), args.filmstrip)
        filmstrip_path = args.result / f"filmstrip.{args.format}"
        files[filmstrip_path] = _filmstrip(example, problem.dynamics, xs, dt, strip, title,
                                           args.format, camera, target)
    if args.video is not None:
        frames = snapshot_images(problem.dynamics, xs, range(len(xs)), **common)
        files[args.video] = video_bytes(frames, fps=min(30.0, 1.0 / dt), suffix=args.video.suffix)
    write_files_atomically(files)
    print(json.dumps({"html": str(html_path), "snapshots": snapshots,
                      **({"filmstrip": str(filmstrip_path)} if filmstrip_path else {}),
                      **({"video": str(args.video)} if args.video is not None else {})}))
    if args.live:
        url = play_live(problem.dynamics, xs, dt, loops=args.loops)
        print(json.dumps({"live": url}))
    return 0
