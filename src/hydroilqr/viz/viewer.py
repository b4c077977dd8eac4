"""Viewers for planned or executed trajectories: offline HTML, live Meshcat and PNG snapshots.

Viewers only consume a trajectory ``xs`` of shape (N+1, nx) (states x = [q; v] at a spacing of
``time_step`` seconds); they never run the solver. Each viewer rebuilds its own copy of the
system from ``dynamics.builder`` and ``dynamics.config``, so the solver's diagram is untouched.

* :func:`record_html` returns a standalone HTML page (Drake's Meshcat static export) with the
  trajectory as an animation, one frame per knot. The hydroelastic contact surfaces of every
  knot's configuration (SceneGraph's triangle representation, as for the plant's strict or
  fallback hydroelastic model; none under point contact) are drawn coloured by pressure,
  on top of the bodies that would hide them, and only the current knot's surface is visible.
  The surfaces are unlit and not tone-mapped, and split finely, so the screen shows the
  colormap's own colours; the page has a colour bar in Pa/kPa/MPa, the task's target as a red
  cross, and a camera framed on the moving geometry (:class:`CameraView`).
  Offline guarantee: the page inlines the three.js/Meshcat viewer, and every scene command is
  fetched from a ``data:`` URI; there is no ``<script src>`` or ``<link href>``, so it plays
  from a local file with no network. (Only the viewer's WebXR mode would fetch controller
  models from a CDN; normal viewing never enters it.)
* :func:`play_live` plays the trajectory in real time in a running Meshcat server (there the
  surfaces keep Drake's lit material: their colours are shaded).
* :func:`snapshot_pngs` renders chosen knots offscreen with Drake's VTK renderer to PNG bytes,
  with the contact surfaces, colour bar, target and time drawn over the rendering.

The viewers' copy of the system marks free spheres with three rings, so rolling shows.
"""

from __future__ import annotations

import atexit
import base64
import html
import io
import logging
import os
import re
import tempfile
import time
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass

import matplotlib
import matplotlib.colorbar
import matplotlib.colors
import matplotlib.image
import numpy as np
from pydrake.geometry import (
    Box,
    ClippingRange,
    ColorRenderCamera,
    Cylinder,
    GeometryInstance,
    HydroelasticContactRepresentation,
    IllustrationProperties,
    LightParameter,
    MakeRenderEngineVtk,
    Meshcat,
    MeshcatAnimation,
    MeshcatParams,
    MeshcatVisualizer,
    MeshcatVisualizerParams,
    PerceptionProperties,
    QueryObject,
    RenderCameraCore,
    RenderEngineVtkParams,
    RenderLabel,
    Rgba,
    Role,
    SceneGraph,
    Sphere,
    kHasRenderEngineVtk,
)
from pydrake.geometry import Mesh as MeshShape
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.multibody.plant import (
    ContactModel,
    MultibodyPlant,
)
from pydrake.systems.framework import Context, Diagram, DiagramBuilder
from pydrake.systems.sensors import CameraInfo

from hydroilqr.core.errors import InputError, one_line, positive_int
from hydroilqr.model.dynamics import DrakeDynamics, build_plant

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
#: Vertical field of view of Meshcat's default camera, rad.
MESHCAT_FOV_Y = np.deg2rad(75.0)
#: Aspect ratio the HTML camera frames for (a 1280 x 800 window; narrower ones crop the sides).
HTML_ASPECT = 1.6
#: Fraction of the image height/width the framed scene may fill.
FRAME_FILL = 0.9
#: Named views: (azimuth, elevation) in degrees, the eye's direction from the scene's centre
#: (azimuth about +z from +x toward +y). ``side`` looks along +y at the x-z plane.
CAMERA_VIEWS = {
    "side": (-90.0, 8.0),
    "front": (0.0, 12.0),
    "top": (-90.0, 89.0),
    "iso": (-45.0, 18.0),
}
#: Meshcat path of the task's target marker.
TARGET_PATH = "target"
TARGET_RGBA = (0.85, 0.05, 0.1, 1.0)
#: Snapshot sky (the renderer's clear colour) and the wide ground drawn up to the horizon.
SKY_RGB = (0.78, 0.86, 0.95)
HORIZON_GROUND_RGBA = (0.62, 0.64, 0.58, 1.0)
HORIZON_GROUND_SIZE = 400.0
#: Colours of the three rings marking a free sphere (so rolling shows).
RING_RGBA = ((0.1, 0.2, 0.75, 1.0), (0.75, 0.1, 0.1, 1.0), (0.15, 0.15, 0.15, 1.0))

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
class CameraView:
    """A camera direction about the scene's centre and, optionally, a distance.

    Attributes:
        azimuth: Degrees; the eye's direction from the target in the ground plane, from +x
            toward +y (-90: the eye on -y, looking along +y).
        elevation: Degrees above the ground plane, in (-90, 90).
        distance: Eye-target distance in m; None frames the scene's extent.
    """

    azimuth: float = CAMERA_VIEWS["iso"][0]
    elevation: float = CAMERA_VIEWS["iso"][1]
    distance: float | None = None

    def __post_init__(self) -> None:
        if not (np.isfinite(self.azimuth) and -90.0 < self.elevation < 90.0):
            raise InputError(f"camera elevation must be in (-90, 90) degrees, got {self.elevation}")
        if self.distance is not None and not (np.isfinite(self.distance) and self.distance > 0):
            raise InputError(f"camera distance must be a positive number of m, got {self.distance}")

    @classmethod
    def parse(cls, spec: str | CameraView) -> CameraView:
        """A view from a name (side, front, top, iso) or ``azimuth,elevation[,distance]``."""
        if isinstance(spec, CameraView):
            return spec
        if not isinstance(spec, str):
            raise InputError(f"camera must be a view name or 'azimuth,elevation[,distance]', "
                             f"got {spec!r}")
        text = spec.strip().lower()
        if text in CAMERA_VIEWS:
            return cls(*CAMERA_VIEWS[text])
        try:
            numbers = [float(t) for t in text.split(",")]
        except ValueError:
            numbers = []
        if len(numbers) not in (2, 3) or not all(np.isfinite(numbers)):
            raise InputError(f"camera must be one of {', '.join(CAMERA_VIEWS)} or "
                             f"'azimuth,elevation[,distance]' (degrees, m), got {spec!r}")
        return cls(*numbers)

    def direction(self) -> np.ndarray:
        """Unit vector from the target toward the eye."""
        az, el = np.deg2rad(self.azimuth), np.deg2rad(self.elevation)
        return np.array([np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el)])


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
    horizon_z: float | None = None,
) -> _Scene:
    """Rebuilds ``dynamics``'s plant in a new diagram, with a Meshcat visualizer or a renderer.

    The copy is for viewing only: free spheres get rings (so rolling shows) and, with
    ``horizon_z``, a wide ground at that height is drawn for the renderer.
    """
    builder = DiagramBuilder()

    def add_renderer(plant, scene_graph) -> None:
        if not kHasRenderEngineVtk:
            raise InputError("snapshots need Drake's VTK renderer, which this build lacks")
        try:
            # Before the builder runs, so every perception geometry reaches the renderer.
            # A sun from above (grounds seen at a grazing angle would be dark under the
            # default headlight alone) plus a weaker headlight.
            lights = [LightParameter(type="directional", frame="world", direction=[0.3, 0.2, -1.0],
                                     intensity=0.85),
                      LightParameter(type="directional", frame="camera", direction=[0, 0, 1],
                                     intensity=0.35)]
            params = RenderEngineVtkParams(default_clear_color=list(SKY_RGB), lights=lights,
                                           cast_shadows=True)
            scene_graph.AddRenderer(_RENDERER, MakeRenderEngineVtk(params))
        except RuntimeError as exc:
            raise InputError(f"VTK rendering is unavailable here: {one_line(exc)}") from exc

    plant, scene_graph = build_plant(dynamics.builder, dynamics.config, builder,
                                     before_models=add_renderer if render else None)
    _mark_free_spheres(plant, scene_graph)
    if horizon_z is not None:
        _add_horizon_ground(plant, scene_graph, horizon_z)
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


def _visual_roles(rgba: Sequence[float], illustration: bool = True):
    """(role properties) giving a viewer-only geometry the colour ``rgba``."""
    props = []
    if illustration:
        illustration_props = IllustrationProperties()
        illustration_props.AddProperty("phong", "diffuse", Rgba(*rgba))
        props.append(illustration_props)
    perception = PerceptionProperties()
    perception.AddProperty("phong", "diffuse", Rgba(*rgba))
    perception.AddProperty("label", "id", RenderLabel.kDontCare)
    props.append(perception)
    return props


def _register_visual(plant: MultibodyPlant, scene_graph: SceneGraph, frame_id, X_FG: RigidTransform,
                     shape, name: str, rgba: Sequence[float], illustration: bool = True) -> None:
    source = plant.get_source_id()
    geometry = scene_graph.RegisterGeometry(source, frame_id, GeometryInstance(X_FG, shape, name))
    for props in _visual_roles(rgba, illustration):
        scene_graph.AssignRole(source, geometry, props)


def _mark_free_spheres(plant: MultibodyPlant, scene_graph: SceneGraph) -> None:
    """Three orthogonal rings on every sphere of a floating body, so its rotation is visible."""
    inspector = scene_graph.model_inspector()
    for index in plant.GetFloatingBaseBodies():
        body = plant.get_body(index)
        frame = plant.GetBodyFrameIdOrThrow(index)
        for geometry in plant.GetVisualGeometriesForBody(body):
            shape = inspector.GetShape(geometry)
            if not isinstance(shape, Sphere):
                continue
            X_BG = inspector.GetPoseInFrame(geometry)
            ring = MeshShape(_ring_obj(), shape.radius())
            turns = (RotationMatrix(), RotationMatrix.MakeXRotation(np.pi / 2),
                     RotationMatrix.MakeYRotation(np.pi / 2))
            for i, (turn, rgba) in enumerate(zip(turns, RING_RGBA, strict=True)):
                _register_visual(plant, scene_graph, frame, X_BG @ RigidTransform(turn),
                                 ring, f"{inspector.GetName(geometry)}_ring{i}", rgba)


def _add_horizon_ground(plant: MultibodyPlant, scene_graph: SceneGraph, z: float) -> None:
    """A wide, thin ground (renderer only) with its top at ``z``: it reaches the horizon."""
    thickness = 0.01
    _register_visual(plant, scene_graph, scene_graph.world_frame_id(),
                     RigidTransform([0.0, 0.0, z - 0.5 * thickness]),
                     Box(HORIZON_GROUND_SIZE, HORIZON_GROUND_SIZE, thickness), "horizon_ground",
                     HORIZON_GROUND_RGBA, illustration=False)


_RING_FILE: list[str] = []


def _ring_obj() -> str:
    """Path of a unit-radius torus (tube 3.5 % of the radius) about z as an OBJ file."""
    if _RING_FILE and os.path.exists(_RING_FILE[0]):
        return _RING_FILE[0]
    major, minor, n, m = 1.0, 0.035, 64, 8
    lines = []
    for i in range(n):
        a = 2 * np.pi * i / n
        for j in range(m):
            b = 2 * np.pi * j / m
            r = major + minor * np.cos(b)
            lines.append(f"v {r * np.cos(a):.6f} {r * np.sin(a):.6f} {minor * np.sin(b):.6f}")
            lines.append(f"vn {np.cos(b) * np.cos(a):.6f} {np.cos(b) * np.sin(a):.6f} "
                         f"{np.sin(b):.6f}")
    for i in range(n):
        for j in range(m):
            v00 = i * m + j + 1
            v10 = ((i + 1) % n) * m + j + 1
            v01 = i * m + (j + 1) % m + 1
            v11 = ((i + 1) % n) * m + (j + 1) % m + 1
            lines.append(f"f {v00}//{v00} {v10}//{v10} {v11}//{v11}")
            lines.append(f"f {v00}//{v00} {v11}//{v11} {v01}//{v01}")
    handle, path = tempfile.mkstemp(prefix="hydroilqr_ring_", suffix=".obj")
    with os.fdopen(handle, "w") as f:
        f.write("\n".join(lines) + "\n")
    _RING_FILE[:] = [path]
    atexit.register(lambda: os.path.exists(path) and os.remove(path))
    return path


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


def _check_point(name: str, point) -> np.ndarray | None:
    """``point`` as a finite (3,) array, or None."""
    if point is None:
        return None
    try:
        arr = np.asarray(point, dtype=float)
    except (TypeError, ValueError) as exc:
        raise InputError(f"{name} must be a 3-vector, got {point!r}") from exc
    if arr.shape != (3,) or not np.all(np.isfinite(arr)):
        raise InputError(f"{name} must be a finite 3-vector, got {point!r}")
    return arr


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


def pressure_peak(meshes: Sequence[_ContactMesh | None]) -> float:
    """The colour scale's top: the highest vertex pressure over all knots, Pa (1 if none)."""
    peak = max((float(np.max(m.pressure)) for m in meshes if m is not None), default=0.0)
    return peak if peak > 0 else 1.0


def pressure_colours(pressure: np.ndarray, peak: float) -> np.ndarray:
    """(V, 3) sRGB colours in [0, 1] of the pressures (Pa) on the scale [0, ``peak``]."""
    norm = matplotlib.colors.Normalize(vmin=0.0, vmax=peak, clip=True)
    return matplotlib.colormaps[PRESSURE_COLORMAP](norm(pressure))[:, :3]


#: Largest pressure change, as a fraction of the scale, across one drawn triangle's edge.
PRESSURE_STEP = 1.0 / 16.0
_MAX_SUBDIVISION = 8


def refine_for_colour(mesh: _ContactMesh, peak: float) -> _ContactMesh:
    """``mesh`` with its triangles split evenly so the pressure changes little across each.

    The pressure is linear over each triangle, but colours blended between two vertices are
    not on the colormap (purple to yellow passes through grey); split finely enough, every
    drawn colour is the colormap's at the pressure there.
    """
    faces = mesh.faces.T
    p = mesh.pressure[faces]  # (F, 3)
    jump = float(np.max(np.abs(p - np.roll(p, 1, axis=1)))) if len(p) else 0.0
    n = int(np.clip(np.ceil(jump / (PRESSURE_STEP * peak)), 1, _MAX_SUBDIVISION))
    if n == 1:
        return mesh
    # Barycentric grid of level n, and the n^2 small triangles on it.
    grid = [(i, j) for i in range(n + 1) for j in range(n + 1 - i)]
    index = {ij: k for k, ij in enumerate(grid)}
    small = [(index[i, j], index[i + 1, j], index[i, j + 1])
             for i in range(n) for j in range(n - i)]
    small += [(index[i + 1, j], index[i + 1, j + 1], index[i, j + 1])
              for i in range(n) for j in range(n - i - 1)]
    ij = np.array(grid, dtype=float) / n
    bary = np.column_stack([1.0 - ij.sum(axis=1), ij[:, 0], ij[:, 1]])  # (G, 3)
    corners = mesh.vertices.T[faces]  # (F, 3, 3)
    vertices = np.einsum("gc,fcx->fgx", bary, corners).reshape(-1, 3)
    pressure = (p @ bary.T).reshape(-1)
    offsets = (np.arange(len(faces)) * len(grid))[:, None, None]
    new_faces = (offsets + np.array(small)[None]).reshape(-1, 3)
    return _ContactMesh(np.asfortranarray(vertices.T), np.asfortranarray(new_faces.T,
                                                                         dtype=np.int32),
                        pressure)


def _srgb_to_linear(c: np.ndarray) -> np.ndarray:
    return np.where(c <= 0.04045, c / 12.92, ((c + 0.055) / 1.055) ** 2.4)


def _draw_contact(meshcat: Meshcat, meshes: Sequence[_ContactMesh | None]) -> list[str | None]:
    """Uploads each knot's surface, hidden, under ``contact/k{index}``; returns the paths."""
    meshcat.Delete(CONTACT_PATH)
    peak = pressure_peak(meshes)
    paths: list[str | None] = []
    for k, mesh in enumerate(meshes):
        if mesh is None:
            paths.append(None)
            continue
        path = f"{CONTACT_PATH}/k{k}"
        mesh = refine_for_colour(mesh, peak)
        # three.js takes vertex colours as linear and encodes its output as sRGB.
        rgb = _srgb_to_linear(pressure_colours(mesh.pressure, peak))
        meshcat.SetTriangleColorMesh(path, mesh.vertices, mesh.faces,
                                     np.asfortranarray(rgb.T, dtype=float))
        # A surface lies inside the bodies it joins (inside both when both are compliant), so
        # opaque geometry such as a ground would hide it: draw it without depth testing, and
        # in the transparent pass after every (possibly translucent) body, which would tint it.
        # Drake tints the vertex colours light grey; white leaves them as given (set first:
        # Meshcat's colour property also resets the transparency).
        meshcat.SetProperty(f"{path}/<object>", "color", [1.0, 1.0, 1.0, 1.0])
        meshcat.SetProperty(f"{path}/<object>", "renderOrder", CONTACT_RENDER_ORDER)
        meshcat.SetProperty(f"{path}/<object>", "material.depthTest", False)
        meshcat.SetProperty(f"{path}/<object>", "material.transparent", True)
        # Meshcat tone-maps (ACES filmic) what it draws, which shifts the colormap's hues.
        meshcat.SetProperty(f"{path}/<object>", "material.toneMapped", False)
        meshcat.SetProperty(f"{path}/<object>", "material.needsUpdate", True)
        meshcat.SetProperty(path, "visible", False)
        paths.append(path)
    return paths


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


# -- public API ---------------------------------------------------------------------------------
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
    page = _unlit_contact(meshcat.StaticHtml())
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


def pressure_unit(peak: float) -> tuple[str, float]:
    """(unit, Pa per unit) that labels pressures up to ``peak`` Pa readably."""
    return ("MPa", 1e6) if peak >= 1e6 else ("kPa", 1e3) if peak >= 1e3 else ("Pa", 1.0)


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
    loops = positive_int("loops", loops)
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


def _project(X_WC: RigidTransform, points_W: np.ndarray, width: int, height: int):
    """Pixel coordinates (n, 2) and depths (n,) of world points (3, n) in a snapshot camera."""
    p_C = X_WC.inverse().multiply(points_W)
    focal = 0.5 * height / np.tan(0.5 * CAMERA_FOV_Y)
    depth = p_C[2]
    with np.errstate(divide="ignore", invalid="ignore"):
        uv = np.column_stack([0.5 * width + focal * p_C[0] / depth,
                              0.5 * height + focal * p_C[1] / depth])
    return uv, depth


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


def _scene_spheres(scene: _Scene, xs: np.ndarray, max_knots: int = 60) -> np.ndarray:
    """(n, 4) bounding spheres (centre xyz, radius) of the moving geometry over ``xs``.

    The corners (radius 0) of the oriented bounding boxes of every drawn geometry not fixed
    to the world frame (bodies welded to the world, such as an
    arm's base, count: they are part of the robot) at up to ``max_knots`` knots spread over xs.
    """
    query = scene.query()
    inspector = query.inspector()
    world = scene.scene_graph.world_frame_id()
    geometries = []
    for geometry in inspector.GetAllGeometryIds(Role.kIllustration):
        if inspector.GetFrameId(geometry) == world:
            continue
        obb = inspector.GetObbInGeometryFrame(geometry)
        if obb is not None:
            signs = np.array(np.meshgrid([-1, 1], [-1, 1], [-1, 1])).reshape(3, -1).T
            corners = obb.pose().multiply((signs * obb.half_width()).T)  # (3, 8) in G
            geometries.append((geometry, corners))
    knots = np.unique(np.linspace(0, len(xs) - 1, min(len(xs), max_knots)).round().astype(int))
    spheres = []
    for k in knots:
        scene.set_state(xs[k])
        query = scene.query()
        for geometry, corners in geometries:
            spheres.extend(query.GetPoseInWorld(geometry).multiply(corners).T)
    spheres = np.array(spheres) if spheres else np.zeros((1, 3))
    return np.column_stack([spheres, np.zeros(len(spheres))])


def _following_frame(scene: _Scene, xs: np.ndarray, knots: Sequence[int], view: CameraView,
                     aspect: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Eye and target framing the moving bodies about their horizontal centre at any one of
    ``knots``, and per knot the (len(knots), 3) shift (x, y of that centre, z 0) to add to both.
    """
    per_knot = [_scene_spheres(scene, xs[k : k + 1]) for k in knots]
    shifts = np.zeros((len(per_knot), 3))
    for i, spheres in enumerate(per_knot):
        shifts[i, :2] = 0.5 * (spheres[:, :2].min(axis=0) + spheres[:, :2].max(axis=0))
    relative = np.vstack([spheres - np.append(shift, 0.0)
                          for spheres, shift in zip(per_knot, shifts, strict=True)])
    eye, target = _frame(relative, view, CAMERA_FOV_Y, aspect)
    return eye, target, shifts


def _frame(spheres: np.ndarray, view: CameraView, fov_y: float, aspect: float,
           extra_points: Sequence[Sequence[float]] = ()) -> tuple[np.ndarray, np.ndarray]:
    """Eye and target looking from ``view`` so that every sphere fits in the image.

    The target is the centre of the spheres' bounding box; the eye is as close as possible with
    each sphere inside the frustum shrunk to ``FRAME_FILL`` of the image height and width.
    """
    if len(extra_points):
        points = np.asarray(extra_points, dtype=float).reshape(-1, 3)
        spheres = np.vstack([spheres, np.column_stack([points, np.full(len(points), 0.02)])])
    centres, radii = spheres[:, :3], spheres[:, 3]
    target = 0.5 * ((centres - radii[:, None]).min(axis=0) + (centres + radii[:, None]).max(axis=0))
    back = view.direction()
    if view.distance is not None:
        return target + view.distance * back, target
    R = _look_at(target + back, target).rotation().matrix()  # columns: right, down, forward
    rel = (centres - target) @ R  # camera-frame offsets at unit distance along -back
    distance = 0.0
    for half_angle, axis in ((0.5 * fov_y, 1),
                             (np.arctan(aspect * np.tan(0.5 * fov_y)), 0)):
        tan = FRAME_FILL * np.tan(half_angle)
        # |offset| + r / cos(half angle) <= tan * depth, depth = distance + forward offset.
        need = (np.abs(rel[:, axis]) + radii / np.cos(half_angle)) / tan - rel[:, 2]
        distance = max(distance, float(need.max()))
    distance = max(distance, float((radii - rel[:, 2]).max()) + 0.05)
    return target + distance * back, target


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
