"""A trajectory as a standalone HTML page (Drake's Meshcat static export): :func:`record_html`.

The page animates the trajectory, one frame per knot; a mesh file drawn by several geometries
is stored once (:mod:`~hydroilqr.viz.shared_meshes`), so the page grows with knots by poses.
Each knot's contact surfaces are drawn coloured by pressure, on top of the bodies that would
hide them, and only the current knot's surface is visible. The surfaces are unlit and not
tone-mapped, and split finely, so the screen shows the colormap's own colours; the page has a
colour bar in Pa/kPa/MPa, the task's target as a red cross, and a camera framed on the moving
geometry (:class:`CameraView`).

Offline guarantee: the page inlines the three.js/Meshcat viewer, and every scene command is
fetched from a ``data:`` URI; there is no ``<script src>`` or ``<link href>``, so it plays from
a local file with no network. (Only the viewer's WebXR mode would fetch controller models from
a CDN; normal viewing never enters it.)
"""

from __future__ import annotations

import base64
import html
import logging
import re
from collections.abc import Iterator, Sequence
from contextlib import contextmanager

import numpy as np
from pydrake.geometry import Cylinder, Meshcat, MeshcatAnimation, MeshcatParams, Rgba, Sphere
from pydrake.math import RigidTransform, RotationMatrix

from hydroilqr.model.dynamics import DrakeDynamics
from hydroilqr.viz.camera import HTML_ASPECT, MESHCAT_FOV_Y, CameraView, _frame, _scene_spheres
from hydroilqr.viz.contact_surfaces import (
    CONTACT_PATH,
    _contact_meshes,
    _draw_contact,
    pressure_colours,
    pressure_peak,
    pressure_unit,
)
from hydroilqr.viz.scene import TARGET_RGBA, _build_scene, _check_inputs, _check_point
from hydroilqr.viz.shared_meshes import share_repeated_meshes

#: Meshcat path of the task's target marker.
TARGET_PATH = "target"


#: msgpack of the material type Drake gives triangle colour meshes, and of its unlit twin
#: (the same length, so a command's bytes can be swapped in place).
_LIT_MATERIAL = b"\xb1MeshPhongMaterial"
_UNLIT_MATERIAL = b"\xb1MeshBasicMaterial"
_COMMAND_BLOB = re.compile(r"data:application/octet-binary;base64,([A-Za-z0-9+/=]+)")


def _unlit_contact(page: str) -> str:
    """The page with every contact surface's material unlit, so it shows the colormap's colours.

    Drake's Meshcat draws triangle colour meshes with a Phong material, which lighting darkens
    or brightens; three.js builds a MeshBasicMaterial from the same description unlit.
    """
    def swap(match: re.Match) -> str:
        raw = base64.b64decode(match.group(1))
        if f"/drake/{CONTACT_PATH}/".encode() not in raw or _LIT_MATERIAL not in raw:
            return match.group(0)
        raw = raw.replace(_LIT_MATERIAL, _UNLIT_MATERIAL)
        return f"data:application/octet-binary;base64,{base64.b64encode(raw).decode()}"

    return _COMMAND_BLOB.sub(swap, page)


def _animate_contact(
    animation: MeshcatAnimation, meshcat: Meshcat, paths: Sequence[str | None], frames: list[int]
) -> None:
    """Shows each knot's surface exactly on the animation frames that show that knot's pose."""
    # When knots share a frame the last one's pose is what the recording keeps.
    shown = [k for k in range(len(frames)) if k + 1 == len(frames) or frames[k + 1] != frames[k]]
    for i, k in enumerate(shown):
        path = paths[k]
        if path is None:
            continue
        # Boolean tracks hold their last keyframe, so each surface needs an explicit off
        # before (from frame 0) and after its own frame.
        if frames[k] > 0:
            animation.SetProperty(0, path, "visible", False)
        animation.SetProperty(frames[k], path, "visible", True)
        if i + 1 < len(shown):
            animation.SetProperty(frames[shown[i + 1]], path, "visible", False)
    # Outside the animation the scene holds the last knot's pose; match its surface.
    last = paths[shown[-1]]
    if last is not None:
        meshcat.SetProperty(last, "visible", True)


def record_html(
    dynamics: DrakeDynamics,
    xs,
    time_step: float,
    *,
    show_contact: bool = True,
    title: str = "",
    camera: str | CameraView | None = None,
    target: Sequence[float] | None = None,
) -> str:
    """A standalone HTML page that plays the trajectory; it opens offline.

    Args:
        dynamics: The system that produced ``xs`` (only its builder and config are used).
        xs: (N+1, nx) states at a spacing of ``time_step``.
        time_step: Seconds between knots; the animation has one frame per knot.
        show_contact: Draw each knot's hydroelastic contact surfaces, coloured by pressure
            (unlit, on top of the bodies; the page shows the colour scale in Pa or kPa).
        title: Page title and caption (default: Drake's title, no caption).
        camera: View (a :class:`CameraView` or its text, e.g. ``side``); the camera frames
            the moving bodies over the trajectory. Default ``iso``.
        target: The task's target position (3,), m, marked by a red cross; None: no marker.

    Returns:
        The HTML text (a few MB: the viewer's JavaScript is embedded).
    """
    xs = _check_inputs(dynamics, xs, time_step)
    view = CameraView.parse(camera or "iso")
    target_point = _check_point("target", target)
    with _quiet_drake():
        # A private server on an ephemeral local port: it only exists to export the page.
        meshcat = Meshcat(MeshcatParams(host="localhost", port=0))
    scene = _build_scene(dynamics, meshcat=meshcat, publish_period=float(time_step))
    animation = scene.visualizer.StartRecording(set_transforms_while_recording=True)
    frames = []
    for k, x in enumerate(xs):
        # Half a frame past the knot: MeshcatAnimation.frame() floors t * fps, and k * dt
        # rounds below k for some k, which would put two knots on one frame.
        t = (k + 0.5) * float(time_step)
        scene.set_state(x, t)
        scene.diagram.ForcedPublish(scene.context)
        frames.append(animation.frame(t))
    scene.visualizer.StopRecording()
    overlay = ""
    if show_contact:
        meshes = _contact_meshes(scene, xs)
        paths = _draw_contact(meshcat, meshes)
        _animate_contact(animation, meshcat, paths, frames)
        if any(m is not None for m in meshes):
            overlay += _colour_bar_html(pressure_peak(meshes))
    if target_point is not None:
        _draw_target(meshcat, target_point)
    extra = [] if target_point is None else [target_point]
    eye, look_at = _frame(_scene_spheres(scene, xs), view, MESHCAT_FOV_Y, HTML_ASPECT, extra)
    meshcat.SetCameraPose(eye, look_at)
    scene.visualizer.PublishRecording()
    page = share_repeated_meshes(_unlit_contact(meshcat.StaticHtml()))
    if title:
        page = page.replace(
            "<title>Drake MeshCat</title>", f"<title>{html.escape(title)}</title>", 1
        )
        overlay += (f'<div id="hydroilqr-title" style="{_OVERLAY_STYLE} top: 8px; left: 8px;">'
                    f"{html.escape(title)}</div>")
    if overlay:
        page = page.replace("</body>", overlay + "\n</body>", 1)
    return page


_OVERLAY_STYLE = ("position: fixed; z-index: 10; font: 13px sans-serif; color: #222; "
                  "background: rgba(255, 255, 255, 0.8); padding: 4px 6px; border-radius: 3px;")


def _colour_bar_html(peak: float) -> str:
    """A fixed vertical colour bar (0 at the bottom, ``peak`` Pa at the top) for the page."""
    unit, scale = pressure_unit(peak)
    stops = ", ".join(
        "rgb({}, {}, {}) {:.0f}%".format(*np.round(255 * c).astype(int), 100 * f)
        for f, c in zip(np.linspace(0, 1, 11),
                        pressure_colours(np.linspace(0, peak, 11), peak), strict=True)
    )
    labels = "".join(
        f'<div style="position: absolute; right: 0; bottom: {100 * f:.0f}%; '
        f'transform: translateY(50%);">{peak * f / scale:.3g}</div>'
        for f in (0.0, 0.25, 0.5, 0.75, 1.0)
    )
    return (
        f'<div id="hydroilqr-colorbar" style="{_OVERLAY_STYLE} bottom: 16px; left: 8px; '
        f'width: 92px;">contact pressure<br>[{unit}]'
        f'<div style="position: relative; height: 180px; margin-top: 6px;">'
        f'<div style="position: absolute; left: 0; top: 0; bottom: 0; width: 18px; '
        f'background: linear-gradient(to top, {stops});"></div>'
        f'<div style="position: absolute; left: 24px; right: 0; top: 0; bottom: 0;">{labels}'
        f"</div></div></div>"
    )


def _draw_target(meshcat: Meshcat, point: np.ndarray) -> None:
    """A red ball with a three-axis cross through it at ``point``."""
    meshcat.Delete(TARGET_PATH)
    rgba = Rgba(*TARGET_RGBA)
    meshcat.SetObject(f"{TARGET_PATH}/centre", Sphere(0.012), rgba)
    arm = Cylinder(0.003, 0.12)
    for name, turn in (("z", RotationMatrix()), ("x", RotationMatrix.MakeYRotation(np.pi / 2)),
                       ("y", RotationMatrix.MakeXRotation(np.pi / 2))):
        meshcat.SetObject(f"{TARGET_PATH}/{name}", arm, rgba)
        meshcat.SetTransform(f"{TARGET_PATH}/{name}", RigidTransform(turn))
    meshcat.SetTransform(TARGET_PATH, RigidTransform(point))


@contextmanager
def _quiet_drake() -> Iterator[None]:
    """Silences Drake's 'Meshcat listening' notice for the private export server."""
    logger = logging.getLogger("drake")
    level = logger.level
    logger.setLevel(logging.WARNING)
    try:
        yield
    finally:
        logger.setLevel(level)
