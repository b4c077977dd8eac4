"""The hydroelastic contact surfaces the viewers draw, coloured by pressure.

Each knot's surfaces come from SceneGraph's triangle representation (as for the plant's strict
or fallback hydroelastic model; none under point contact), merged into one mesh. The colour
scale runs from 0 to the highest pressure over the trajectory; meshes are split finely so the
drawn colours are the colormap's own (:func:`refine_for_colour`). :func:`_draw_contact`
uploads them to a Meshcat, one hidden mesh per knot, drawn on top of the bodies.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import matplotlib
import matplotlib.colors
import numpy as np
from pydrake.geometry import HydroelasticContactRepresentation, Meshcat
from pydrake.multibody.plant import ContactModel

from hydroilqr.viz.scene import _Scene

#: Meshcat path (under /drake) holding one contact-surface mesh per knot, ``contact/k{index}``.
CONTACT_PATH = "contact"
#: Three.js render order of the contact surfaces: after every body (whose order is 0).
CONTACT_RENDER_ORDER = 1000.0
#: Matplotlib colormap for the contact pressure, normalized to [0, max over the trajectory].
PRESSURE_COLORMAP = "viridis"


@dataclass(frozen=True)
class _ContactMesh:
    """All contact surfaces of one configuration merged into one world-frame triangle mesh."""

    vertices: np.ndarray  # (3, V)
    faces: np.ndarray  # (3, F) int32
    pressure: np.ndarray  # (V,) Pa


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


def pressure_unit(peak: float) -> tuple[str, float]:
    """(unit, Pa per unit) that labels pressures up to ``peak`` Pa readably."""
    return ("MPa", 1e6) if peak >= 1e6 else ("kPa", 1e3) if peak >= 1e3 else ("Pa", 1.0)


#: Largest pressure change, as a fraction of the scale, across one drawn triangle's edge.
PRESSURE_STEP = 1.0 / 16.0
_MAX_SUBDIVISION = 8
#: Most triangles a knot's refined surface may have: a surface of many faces already resolves
#: its field, and each knot's surface is stored in the page (a walking quadruped's 200 faces
#: refined 64-fold cost 0.5 MB per knot).
FACE_BUDGET = 1024


def refine_for_colour(mesh: _ContactMesh, peak: float,
                      max_faces: int | None = FACE_BUDGET) -> _ContactMesh:
    """``mesh`` with its triangles split evenly so the pressure changes little across each.

    The pressure is linear over each triangle, but colours blended between two vertices are
    not on the colormap (purple to yellow passes through grey); split finely enough, every
    drawn colour is the colormap's at the pressure there. Each triangle becomes n^2, n at most
    what keeps the mesh within ``max_faces`` triangles (None: no limit).
    """
    faces = mesh.faces.T
    p = mesh.pressure[faces]  # (F, 3)
    jump = float(np.max(np.abs(p - np.roll(p, 1, axis=1)))) if len(p) else 0.0
    n = int(np.clip(np.ceil(jump / (PRESSURE_STEP * peak)), 1, _MAX_SUBDIVISION))
    if max_faces is not None and len(faces):
        n = max(1, min(n, int(np.sqrt(max_faces / len(faces)))))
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
