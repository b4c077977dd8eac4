"""Viewers for planned or executed trajectories: offline HTML, live Meshcat and PNG snapshots.

Viewers only consume a trajectory ``xs`` of shape (N+1, nx) (states x = [q; v] at a spacing of
``time_step`` seconds); they never run the solver. Each viewer rebuilds its own copy of the
system from ``dynamics.builder`` and ``dynamics.config``, so the solver's diagram is untouched.

* :func:`record_html` returns a standalone HTML page (Drake's Meshcat static export) with the
  trajectory as an animation, one frame per knot. The hydroelastic contact surfaces of every
  knot's configuration (SceneGraph's triangle representation, as for the plant's strict or
  fallback hydroelastic model; none under point contact) are drawn coloured by pressure,
  on top of the bodies that would hide them, and only the current knot's surface is visible.
  Offline guarantee: the page inlines the three.js/Meshcat viewer, and every scene command is
  fetched from a ``data:`` URI; there is no ``<script src>`` or ``<link href>``, so it plays
  from a local file with no network. (Only the viewer's WebXR mode would fetch controller
  models from a CDN; normal viewing never enters it.)
* :func:`play_live` plays the trajectory in real time in a running Meshcat server.
* :func:`snapshot_pngs` renders chosen knots offscreen with Drake's VTK renderer to PNG bytes.
"""

from __future__ import annotations

import html
import io
import logging
import time
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass

import matplotlib
import matplotlib.colors
import matplotlib.image
import numpy as np
from pydrake.geometry import (
    ClippingRange,
    ColorRenderCamera,
    HydroelasticContactRepresentation,
    MakeRenderEngineVtk,
    Meshcat,
    MeshcatAnimation,
    MeshcatParams,
    MeshcatVisualizer,
    MeshcatVisualizerParams,
    QueryObject,
    RenderCameraCore,
    RenderEngineVtkParams,
    SceneGraph,
    kHasRenderEngineVtk,
)
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.multibody.plant import (
    ContactModel,
    MultibodyPlant,
)
from pydrake.multibody.tree import BodyIndex
from pydrake.systems.framework import Context, Diagram, DiagramBuilder
from pydrake.systems.sensors import CameraInfo

from .dynamics import DrakeDynamics, build_plant
from .errors import InputError, one_line

#: Meshcat path (under /drake) holding one contact-surface mesh per knot, ``contact/k{index}``.
CONTACT_PATH = "contact"
#: Meshcat path of the bodies drawn by the MeshcatVisualizer.
BODIES_PATH = "visualizer"
#: Three.js render order of the contact surfaces: after every body (whose order is 0).
CONTACT_RENDER_ORDER = 1000.0
#: Matplotlib colormap for the contact pressure, normalized to [0, max over the trajectory].
PRESSURE_COLORMAP = "viridis"
#: Vertical field of view of the snapshot camera, rad.
CAMERA_FOV_Y = np.deg2rad(45.0)

_RENDERER = "hydroilqr_vtk"
# Meshcat created by play_live when none is given; kept so that the returned URL stays served.
_live_meshcat: Meshcat | None = None


@dataclass
class _Scene:
    """A visualization copy of a system: its diagram and the contexts viewers write to."""

    diagram: Diagram
    plant: MultibodyPlant
    scene_graph: SceneGraph
    context: Context
    plant_context: Context
    scene_graph_context: Context
    visualizer: MeshcatVisualizer | None

    def set_state(self, x: np.ndarray, t: float = 0.0) -> None:
        self.context.SetTime(t)
        self.plant.SetPositionsAndVelocities(self.plant_context, x)

    def query(self) -> QueryObject:
        return self.scene_graph.get_query_output_port().Eval(self.scene_graph_context)


@dataclass(frozen=True)
class _ContactMesh:
    """All contact surfaces of one configuration merged into one world-frame triangle mesh."""

    vertices: np.ndarray  # (3, V)
    faces: np.ndarray  # (3, F) int32
    pressure: np.ndarray  # (V,) Pa


def _build_scene(
    dynamics: DrakeDynamics,
    *,
    meshcat: Meshcat | None = None,
    publish_period: float | None = None,
    render: bool = False,
) -> _Scene:
    """Rebuilds ``dynamics``'s plant in a new diagram, with a Meshcat visualizer or a renderer."""
    builder = DiagramBuilder()

    def add_renderer(plant, scene_graph) -> None:
        if not kHasRenderEngineVtk:
            raise InputError("snapshots need Drake's VTK renderer, which this build lacks")
        try:
            # Before the builder runs, so every perception geometry reaches the renderer.
            scene_graph.AddRenderer(_RENDERER, MakeRenderEngineVtk(RenderEngineVtkParams()))
        except RuntimeError as exc:
            raise InputError(f"VTK rendering is unavailable here: {one_line(exc)}") from exc

    plant, scene_graph = build_plant(dynamics.builder, dynamics.config, builder,
                                     before_models=add_renderer if render else None)
    visualizer = None
    if meshcat is not None:
        params = MeshcatVisualizerParams(prefix=BODIES_PATH)
        if publish_period is not None:
            # A recording runs at 1 / publish_period frames per second: one frame per knot.
            params.publish_period = publish_period
        visualizer = MeshcatVisualizer.AddToBuilder(builder, scene_graph, meshcat, params)
    diagram = builder.Build()
    context = diagram.CreateDefaultContext()
    return _Scene(
        diagram,
        plant,
        scene_graph,
        context,
        plant.GetMyMutableContextFromRoot(context),
        scene_graph.GetMyContextFromRoot(context),
        visualizer,
    )


# -- input checks -------------------------------------------------------------------------------
def _check_inputs(dynamics: DrakeDynamics, xs, time_step: float | None = None) -> np.ndarray:
    """Returns ``xs`` as a finite (N+1, nx) array with unit quaternions."""
    if not isinstance(dynamics, DrakeDynamics):
        raise InputError(f"dynamics must be a DrakeDynamics, got {type(dynamics).__name__}")
    try:
        arr = np.array(xs, dtype=float)
    except (TypeError, ValueError) as exc:
        raise InputError(f"xs must be numeric, got {type(xs).__name__}") from exc
    nx = dynamics.nx
    if arr.ndim != 2 or arr.shape[0] < 1 or arr.shape[1] != nx:
        raise InputError(f"xs must have shape (N+1, {nx}), got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        bad = int(np.nonzero(~np.all(np.isfinite(arr), axis=1))[0][0])
        raise InputError(f"xs contains NaN or inf (first at knot {bad})")
    if time_step is not None and not (
        isinstance(time_step, int | float | np.floating | np.integer)
        and np.isfinite(time_step)
        and time_step > 0
    ):
        raise InputError(f"time_step must be a positive number of seconds, got {time_step!r}")
    space = dynamics.state_space
    for start in space.quaternion_starts:
        norms = np.linalg.norm(arr[:, start : start + 4], axis=1)
        if np.any(norms < 1e-12):
            raise InputError(f"xs has a zero quaternion at knot {int(np.argmax(norms < 1e-12))}")
    arr = space.normalize(arr)
    return arr


def _check_positive_int(name: str, value) -> int:
    if isinstance(value, bool) or not isinstance(value, int | np.integer) or value < 1:
        raise InputError(f"{name} must be a positive integer, got {value!r}")
    return int(value)


# -- contact surfaces ---------------------------------------------------------------------------
def _contact_meshes(scene: _Scene, xs: np.ndarray) -> list[_ContactMesh | None]:
    """The hydroelastic contact surfaces of each knot's configuration (None where there are none).

    Uses the fallback query so that a pair Drake cannot represent hydroelastically (which the
    plant would report as point contact, or reject) never stops the viewer; the point pairs are
    not drawn.
    """
    if scene.plant.get_contact_model() == ContactModel.kPoint:
        return [None] * len(xs)
    meshes: list[_ContactMesh | None] = []
    for x in xs:
        scene.set_state(x)
        surfaces, _ = scene.query().ComputeContactSurfacesWithFallback(
            HydroelasticContactRepresentation.kTriangle
        )
        vertices, faces, pressure, offset = [], [], [], 0
        for surface in surfaces:
            mesh, field = surface.tri_mesh_W(), surface.tri_e_MN()
            n = mesh.num_vertices()
            if n == 0 or mesh.num_triangles() == 0:
                continue
            vertices.append(np.column_stack([mesh.vertex(i) for i in range(n)]))
            faces.append(
                offset + np.array([[t.vertex(j) for j in range(3)] for t in mesh.triangles()]).T
            )
            pressure.append(np.array([field.EvaluateAtVertex(i) for i in range(n)]))
            offset += n
        if not vertices:
            meshes.append(None)
            continue
        meshes.append(
            _ContactMesh(
                np.asfortranarray(np.hstack(vertices)),
                np.asfortranarray(np.hstack(faces), dtype=np.int32),
                np.concatenate(pressure),
            )
        )
    return meshes


def _draw_contact(meshcat: Meshcat, meshes: Sequence[_ContactMesh | None]) -> list[str | None]:
    """Uploads each knot's surface, hidden, under ``contact/k{index}``; returns the paths."""
    meshcat.Delete(CONTACT_PATH)
    peak = max((float(np.max(m.pressure)) for m in meshes if m is not None), default=0.0)
    norm = matplotlib.colors.Normalize(vmin=0.0, vmax=peak if peak > 0 else 1.0, clip=True)
    cmap = matplotlib.colormaps[PRESSURE_COLORMAP]
    paths: list[str | None] = []
    for k, mesh in enumerate(meshes):
        if mesh is None:
            paths.append(None)
            continue
        path = f"{CONTACT_PATH}/k{k}"
        rgb = np.asfortranarray(cmap(norm(mesh.pressure))[:, :3].T, dtype=float)
        meshcat.SetTriangleColorMesh(path, mesh.vertices, mesh.faces, rgb)
        # A surface lies inside the bodies it joins (inside both when both are compliant), so
        # opaque geometry such as a ground would hide it: draw it last, without depth testing.
        meshcat.SetProperty(f"{path}/<object>", "renderOrder", CONTACT_RENDER_ORDER)
        meshcat.SetProperty(f"{path}/<object>", "material.depthTest", False)
        meshcat.SetProperty(path, "visible", False)
        paths.append(path)
    return paths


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


# -- public API ---------------------------------------------------------------------------------
def record_html(
    dynamics: DrakeDynamics,
    xs,
    time_step: float,
    *,
    show_contact: bool = True,
    title: str = "",
) -> str:
    """A standalone HTML page that plays the trajectory; it opens offline.

    Args:
        dynamics: The system that produced ``xs`` (only its builder and config are used).
        xs: (N+1, nx) states at a spacing of ``time_step``.
        time_step: Seconds between knots; the animation has one frame per knot.
        show_contact: Draw each knot's hydroelastic contact surfaces, coloured by pressure.
        title: Page title (default: Drake's).

    Returns:
        The HTML text (a few MB: the viewer's JavaScript is embedded).
    """
    xs = _check_inputs(dynamics, xs, time_step)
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
    if show_contact:
        paths = _draw_contact(meshcat, _contact_meshes(scene, xs))
        _animate_contact(animation, meshcat, paths, frames)
    scene.visualizer.PublishRecording()
    page = meshcat.StaticHtml()
    if title:
        page = page.replace(
            "<title>Drake MeshCat</title>", f"<title>{html.escape(title)}</title>", 1
        )
    return page


def play_live(
    dynamics: DrakeDynamics,
    xs,
    time_step: float,
    *,
    meshcat: Meshcat | None = None,
    realtime_rate: float = 1.0,
    loops: int = 1,
    show_contact: bool = True,
) -> str:
    """Plays the trajectory in a running Meshcat, sleeping between knots; blocks until done.

    Args:
        dynamics: The system that produced ``xs``.
        xs: (N+1, nx) states at a spacing of ``time_step``.
        time_step: Seconds between knots.
        meshcat: Where to draw; by default a Meshcat started (once per process) on the first
            free port from 7000, which keeps serving after this returns.
        realtime_rate: Playback speed relative to real time (> 0).
        loops: How many times to play the trajectory (>= 1).
        show_contact: Draw the current knot's hydroelastic contact surfaces.

    Returns:
        The Meshcat URL to open in a browser.
    """
    global _live_meshcat
    xs = _check_inputs(dynamics, xs, time_step)
    if not (
        isinstance(realtime_rate, int | float | np.floating | np.integer)
        and np.isfinite(realtime_rate)
        and realtime_rate > 0
    ):
        raise InputError(f"realtime_rate must be a positive number, got {realtime_rate!r}")
    loops = _check_positive_int("loops", loops)
    if meshcat is None:
        if _live_meshcat is None:
            _live_meshcat = Meshcat()
        meshcat = _live_meshcat
    dt = float(time_step)
    scene = _build_scene(dynamics, meshcat=meshcat, publish_period=dt)
    if show_contact:
        paths = _draw_contact(meshcat, _contact_meshes(scene, xs))
    else:
        meshcat.Delete(CONTACT_PATH)
        paths = [None] * len(xs)
    # Drop bodies another system may have left under the same prefix.
    scene.visualizer.Delete()
    visible = None
    for _ in range(loops):
        start = time.perf_counter()
        for k, x in enumerate(xs):
            delay = start + k * dt / realtime_rate - time.perf_counter()
            if delay > 0:
                time.sleep(delay)
            scene.set_state(x, k * dt)
            scene.diagram.ForcedPublish(scene.context)
            if visible is not None and visible != paths[k]:
                meshcat.SetProperty(visible, "visible", False)
            if paths[k] is not None:
                meshcat.SetProperty(paths[k], "visible", True)
            visible = paths[k]
    return meshcat.web_url()


def snapshot_pngs(
    dynamics: DrakeDynamics,
    xs,
    knots: Sequence[int],
    *,
    width: int = 640,
    height: int = 480,
    camera: tuple[Sequence[float], Sequence[float]] | None = None,
) -> list[bytes]:
    """PNG images of chosen knots, rendered offscreen with Drake's VTK renderer.

    Args:
        dynamics: The system that produced ``xs``.
        xs: (N+1, nx) states.
        knots: Knot indices in [0, N] to render, in the order wanted.
        width, height: Image size in pixels.
        camera: ``(eye_xyz, target_xyz)`` in world coordinates, z up. By default an oblique
            view from the front-right (+x, -y) and above, framing where the moving bodies go
            over the whole trajectory (the same view for every knot).

    Returns:
        One PNG file's bytes per knot.

    Raises:
        InputError: On bad input, or if VTK rendering is unavailable on this machine.
    """
    xs = _check_inputs(dynamics, xs)
    width = _check_positive_int("width", width)
    height = _check_positive_int("height", height)
    if isinstance(knots, int | np.integer):
        raise InputError("knots must be a sequence of knot indices, e.g. [0, 10]")
    knot_list = list(knots)
    for k in knot_list:
        if isinstance(k, bool) or not isinstance(k, int | np.integer):
            raise InputError(f"knot indices must be integers, got {k!r}")
        if not 0 <= k < len(xs):
            raise InputError(f"knot {k} is out of range [0, {len(xs) - 1}]")
    if camera is not None:
        eye, target = _check_camera(camera)
    scene = _build_scene(dynamics, render=True)
    if camera is None:
        eye, target = _default_camera(scene, xs, width / height)
    distance = float(np.linalg.norm(target - eye))
    core = RenderCameraCore(
        _RENDERER,
        CameraInfo(width, height, CAMERA_FOV_Y),
        # The far plane reaches past large grounds behind the target.
        ClippingRange(min(0.01, 0.1 * distance), max(100.0, 10.0 * distance)),
        RigidTransform(),
    )
    color_camera = ColorRenderCamera(core, False)
    X_WC = _look_at(eye, target)
    world = scene.scene_graph.world_frame_id()
    pngs = []
    for k in knot_list:
        scene.set_state(xs[k])
        try:
            image = scene.query().RenderColorImage(color_camera, world, X_WC)
        except RuntimeError as exc:
            raise InputError(f"VTK rendering is unavailable here: {one_line(exc)}") from exc
        buffer = io.BytesIO()
        matplotlib.image.imsave(buffer, np.ascontiguousarray(image.data[:, :, :3]), format="png")
        pngs.append(buffer.getvalue())
    return pngs


# -- camera -------------------------------------------------------------------------------------
def _check_camera(camera) -> tuple[np.ndarray, np.ndarray]:
    try:
        eye, target = (np.asarray(p, dtype=float) for p in camera)
    except (TypeError, ValueError) as exc:
        raise InputError("camera must be (eye_xyz, target_xyz)") from exc
    if eye.shape != (3,) or target.shape != (3,):
        raise InputError("camera must be (eye_xyz, target_xyz), two 3-vectors")
    if not (np.all(np.isfinite(eye)) and np.all(np.isfinite(target))):
        raise InputError("camera eye and target must be finite")
    if np.linalg.norm(target - eye) < 1e-6:
        raise InputError("camera eye and target must differ")
    return eye, target


def _default_camera(scene: _Scene, xs: np.ndarray, aspect: float) -> tuple[np.ndarray, np.ndarray]:
    """Eye and target framing the origins and mass centres of the moving bodies over ``xs``."""
    plant, context = scene.plant, scene.plant_context
    welded = {body.index() for body in plant.GetBodiesWeldedTo(plant.world_body())}
    moving = [
        plant.get_body(BodyIndex(i))
        for i in range(plant.num_bodies())
        if BodyIndex(i) not in welded
    ]
    points = []
    for x in xs:
        scene.set_state(x)
        for body in moving:
            X_WB = plant.EvalBodyPoseInWorld(context, body)
            points.append(X_WB.translation())
            points.append(X_WB @ body.CalcCenterOfMassInBodyFrame(context))
    if not points:
        points = [np.zeros(3)]
    points = np.array(points)
    lower, upper = points.min(axis=0), points.max(axis=0)
    target = 0.5 * (lower + upper)
    # Body origins and mass centres sit inside the bodies; the margin covers their extent.
    radius = 0.5 * float(np.linalg.norm(upper - lower)) + 0.15
    half_fov = min(0.5 * CAMERA_FOV_Y, np.arctan(aspect * np.tan(0.5 * CAMERA_FOV_Y)))
    direction = np.array([1.0, -1.0, 0.8])
    eye = target + radius / np.sin(half_fov) * direction / np.linalg.norm(direction)
    return eye, target


def _look_at(eye: np.ndarray, target: np.ndarray) -> RigidTransform:
    """Pose of a Drake camera (looks along +z, image x right, y down) at ``eye``, z up."""
    forward = (target - eye) / np.linalg.norm(target - eye)
    up = np.array([0.0, 0.0, 1.0])
    if abs(forward @ up) > 0.999:  # looking straight up or down: any horizontal "up" works
        up = np.array([0.0, 1.0, 0.0])
    right = np.cross(forward, up)
    right /= np.linalg.norm(right)
    down = np.cross(forward, right)
    return RigidTransform(RotationMatrix(np.column_stack([right, down, forward])), eye)


# -- helpers ------------------------------------------------------------------------------------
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
