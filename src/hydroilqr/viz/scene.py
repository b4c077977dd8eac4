"""The viewers' own copy of a system, and the checks on the trajectory they are given.

Viewers only consume a trajectory ``xs`` of shape (N+1, nx) (states x = [q; v] at a spacing of
``time_step`` seconds); they never run the solver. Each viewer rebuilds its own copy of the
system from ``dynamics.builder`` and ``dynamics.config`` (:func:`_build_scene`), so the solver's
diagram is untouched. The copy is for viewing only: it marks free spheres with three rings, so
rolling shows, and for snapshots adds Drake's VTK renderer and a ground out to the horizon.
"""

from __future__ import annotations

import atexit
import os
import tempfile
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from pydrake.geometry import (
    Box,
    GeometryInstance,
    IllustrationProperties,
    LightParameter,
    MakeRenderEngineVtk,
    Meshcat,
    MeshcatVisualizer,
    MeshcatVisualizerParams,
    PerceptionProperties,
    QueryObject,
    RenderEngineVtkParams,
    RenderLabel,
    Rgba,
    SceneGraph,
    Sphere,
    kHasRenderEngineVtk,
)
from pydrake.geometry import Mesh as MeshShape
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.multibody.plant import MultibodyPlant
from pydrake.systems.framework import Context, Diagram, DiagramBuilder

from hydroilqr.core.errors import InputError, one_line
from hydroilqr.model.dynamics import DrakeDynamics, build_plant

#: Meshcat path of the bodies drawn by the MeshcatVisualizer.
BODIES_PATH = "visualizer"
#: Colour of the task's target marker (the page's cross, the snapshots' ring and cross).
TARGET_RGBA = (0.85, 0.05, 0.1, 1.0)
#: Snapshot sky (the renderer's clear colour) and the wide ground drawn up to the horizon.
SKY_RGB = (0.78, 0.86, 0.95)
HORIZON_GROUND_RGBA = (0.62, 0.64, 0.58, 1.0)
HORIZON_GROUND_SIZE = 400.0
#: Colours of the three rings marking a free sphere (so rolling shows).
RING_RGBA = ((0.1, 0.2, 0.75, 1.0), (0.75, 0.1, 0.1, 1.0), (0.15, 0.15, 0.15, 1.0))

_RENDERER = "hydroilqr_vtk"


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
