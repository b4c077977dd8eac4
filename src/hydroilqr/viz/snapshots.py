"""Chosen knots rendered offscreen with Drake's VTK renderer: :func:`snapshot_pngs`.

Each image shows the bodies on a ground that reaches a sky-coloured horizon; the knot's contact
surfaces, the colour bar, the target and the time are drawn over the rendering with matplotlib
(:func:`_annotate`).
"""

from __future__ import annotations

import io
from collections.abc import Sequence

import matplotlib
import matplotlib.colorbar
import matplotlib.colors
import matplotlib.image
import numpy as np
from pydrake.geometry import (
    ClippingRange,
    ColorRenderCamera,
    RenderCameraCore,
    kHasRenderEngineVtk,
)
from pydrake.math import RigidTransform
from pydrake.systems.sensors import CameraInfo

from hydroilqr.core.errors import InputError, one_line, positive_int
from hydroilqr.model.dynamics import DrakeDynamics
from hydroilqr.viz.camera import (
    CAMERA_FOV_Y,
    CameraView,
    _check_camera,
    _following_frame,
    _frame,
    _look_at,
    _project,
    _scene_spheres,
)
from hydroilqr.viz.contact_surfaces import (
    PRESSURE_COLORMAP,
    _contact_meshes,
    _ContactMesh,
    pressure_colours,
    pressure_peak,
    pressure_unit,
    refine_for_colour,
)
from hydroilqr.viz.scene import (
    _RENDERER,
    HORIZON_GROUND_SIZE,
    TARGET_RGBA,
    _build_scene,
    _check_inputs,
    _check_point,
)


def snapshot_pngs(
    dynamics: DrakeDynamics,
    xs,
    knots: Sequence[int],
    *,
    width: int = 640,
    height: int = 480,
    camera: str | CameraView | tuple[Sequence[float], Sequence[float]] | None = None,
    time_step: float | None = None,
    show_contact: bool = True,
    target: Sequence[float] | None = None,
    follow: bool = False,
) -> list[bytes]:
    """PNG images of chosen knots, rendered offscreen with Drake's VTK renderer.

    Each image shows the bodies on a ground that reaches a sky-coloured horizon, the knot's
    hydroelastic contact surfaces drawn on top coloured by pressure (with the colour scale),
    the target marker and the time.

    Args:
        dynamics: The system that produced ``xs``.
        xs: (N+1, nx) states.
        knots: Knot indices in [0, N] to render, in the order wanted.
        width, height: Image size in pixels.
        camera: A view (:class:`CameraView` or its text, e.g. ``side``; default ``iso``) that
            frames where the moving bodies go over the whole trajectory (the same view for every
            knot), or ``(eye_xyz, target_xyz)`` in world coordinates, z up.
        time_step: Seconds between knots; labels each image with its time (else its knot).
        show_contact: Draw the knots' contact surfaces.
        target: The task's target position (3,), m, marked by a red cross; None: no marker.
        follow: With a view, move the camera sideways with the moving bodies (their
            bounding box's horizontal centre at each knot) and frame them as at any one knot,
            so a robot that travels far stays large in every image.

    Returns:
        One PNG file's bytes per knot.

    Raises:
        InputError: On bad input, or if VTK rendering is unavailable on this machine.
    """
    images = snapshot_images(dynamics, xs, knots, width=width, height=height, camera=camera,
                             time_step=time_step, show_contact=show_contact, target=target,
                             follow=follow)
    pngs = []
    for image in images:
        buffer = io.BytesIO()
        matplotlib.image.imsave(buffer, image, format="png")
        pngs.append(buffer.getvalue())
    return pngs


def snapshot_images(
    dynamics: DrakeDynamics,
    xs,
    knots: Sequence[int],
    *,
    width: int = 640,
    height: int = 480,
    camera: str | CameraView | tuple[Sequence[float], Sequence[float]] | None = None,
    time_step: float | None = None,
    show_contact: bool = True,
    target: Sequence[float] | None = None,
    follow: bool = False,
) -> list[np.ndarray]:
    """The images of :func:`snapshot_pngs` as (height, width, 3) uint8 arrays."""
    xs = _check_inputs(dynamics, xs, time_step)
    width = positive_int("width", width)
    height = positive_int("height", height)
    if isinstance(knots, int | np.integer):
        raise InputError("knots must be a sequence of knot indices, e.g. [0, 10]")
    knot_list = list(knots)
    for k in knot_list:
        if isinstance(k, bool) or not isinstance(k, int | np.integer):
            raise InputError(f"knot indices must be integers, got {k!r}")
        if not 0 <= k < len(xs):
            raise InputError(f"knot {k} is out of range [0, {len(xs) - 1}]")
    target_point = _check_point("target", target)
    fixed = camera is not None and not isinstance(camera, str | CameraView)
    if fixed:
        eye, look_at = _check_camera(camera)
    else:
        view = CameraView.parse(camera or "iso")
    if not kHasRenderEngineVtk:
        raise InputError("snapshots need Drake's VTK renderer, which this build lacks")
    # A plain copy finds the extent and the surfaces; the rendering copy adds a ground at the
    # lowest point reached (below any ground of the system's own), out to the horizon.
    plain = _build_scene(dynamics)
    spheres = _scene_spheres(plain, xs)
    meshes = _contact_meshes(plain, xs) if show_contact else [None] * len(xs)
    peak = pressure_peak(meshes)
    shifts = np.zeros((len(knot_list), 3))
    if not fixed and follow:
        eye, look_at, shifts = _following_frame(plain, xs, knot_list, view, width / height)
    elif not fixed:
        extra = [] if target_point is None else [target_point]
        eye, look_at = _frame(spheres, view, CAMERA_FOV_Y, width / height, extra)
    horizon_z = min(0.0, float(spheres[:, 2].min())) - 1e-3
    scene = _build_scene(dynamics, render=True, horizon_z=horizon_z)
    distance = float(np.linalg.norm(look_at - eye))
    core = RenderCameraCore(
        _RENDERER,
        CameraInfo(width, height, CAMERA_FOV_Y),
        # The far plane reaches the horizon ground's edge.
        ClippingRange(min(0.01, 0.1 * distance), max(HORIZON_GROUND_SIZE, 10.0 * distance)),
        RigidTransform(),
    )
    color_camera = ColorRenderCamera(core, False)
    world = scene.scene_graph.world_frame_id()
    images = []
    for k, shift in zip(knot_list, shifts, strict=True):
        X_WC = _look_at(eye + shift, look_at + shift)
        scene.set_state(xs[k])
        try:
            image = scene.query().RenderColorImage(color_camera, world, X_WC)
        except RuntimeError as exc:
            raise InputError(f"VTK rendering is unavailable here: {one_line(exc)}") from exc
        label = f"t = {k * time_step:.2f} s" if time_step is not None else f"knot {k}"
        images.append(_annotate(np.ascontiguousarray(image.data[:, :, :3]), X_WC,
                                meshes[k], peak if any(m is not None for m in meshes) else None,
                                target_point, label))
    return images


def _annotate(image: np.ndarray, X_WC: RigidTransform, mesh: _ContactMesh | None,
              peak: float | None, target: np.ndarray | None, label: str) -> np.ndarray:
    """The rendered image with the contact surface (on top), colour bar, target and label."""
    from matplotlib.collections import PolyCollection
    from matplotlib.figure import Figure

    height, width = image.shape[:2]
    fig = Figure(figsize=(width / 100, height / 100), dpi=100)
    ax = fig.add_axes((0, 0, 1, 1))
    ax.imshow(image, interpolation="nearest")
    ax.set_xlim(-0.5, width - 0.5)
    ax.set_ylim(height - 0.5, -0.5)
    ax.set_axis_off()
    if mesh is not None:
        mesh = refine_for_colour(mesh, peak)
        uv, depth = _project(X_WC, mesh.vertices, width, height)
        faces = mesh.faces.T
        front = np.all(depth[faces] > 1e-3, axis=1)
        colours = pressure_colours(mesh.pressure[faces].mean(axis=1), peak)
        ax.add_collection(PolyCollection(uv[faces[front]], facecolors=colours[front],
                                         edgecolors=colours[front], linewidths=0.3))
    if target is not None:
        uv, depth = _project(X_WC, target.reshape(3, 1), width, height)
        if depth[0] > 0:
            ax.plot(*uv[0], marker="o", ms=9, mfc="none", mec=TARGET_RGBA[:3], mew=2)
            ax.plot(*uv[0], marker="+", ms=15, color=TARGET_RGBA[:3], mew=2)
    ax.text(8, 8, label, va="top", ha="left", fontsize=11,
            bbox={"facecolor": "white", "alpha": 0.8, "edgecolor": "none"})
    if peak is not None:
        unit, scale = pressure_unit(peak)
        cax = fig.add_axes((0.93, 0.08, 0.025, 0.4))
        bar = matplotlib.colorbar.ColorbarBase(
            cax, cmap=matplotlib.colormaps[PRESSURE_COLORMAP],
            norm=matplotlib.colors.Normalize(0.0, peak / scale))
        bar.ax.tick_params(labelsize=8)
        cax.yaxis.set_ticks_position("left")
        cax.set_title(unit, fontsize=8)
    canvas = fig.canvas
    if canvas is None or not hasattr(canvas, "buffer_rgba"):
        from matplotlib.backends.backend_agg import FigureCanvasAgg

        canvas = FigureCanvasAgg(fig)
    canvas.draw()
    return np.asarray(canvas.buffer_rgba())[:, :, :3].copy()
