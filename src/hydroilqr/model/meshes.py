"""Model files as vendors ship them: mesh formats Drake cannot use for contact are converted.

Drake registers a collision mesh by its convex hull, which it computes from ``.obj``, ``.vtk``
and ``.gltf`` files only; an STL or DAE collision mesh in a URDF or SDF fails while parsing.
Before parsing, :func:`prepare_model_file` converts such meshes to ``.obj`` with trimesh
(``pip install trimesh``; DAE also needs ``pycollada``) into a cache directory and writes a copy
of the model file that refers to them; every other mesh reference and relative path of the copy
is made absolute so the copy can live beside the converted meshes. Visual meshes only matter to
the viewers: they are kept as Meshcat reads them, converted only where a viewer cannot read
them (colours kept), and dropped with a warning where they cannot be read at all. Files without
such meshes are used as they are.
"""

from __future__ import annotations

import hashlib
import os
import re
from pathlib import Path

import numpy as np
from pydrake.multibody.parsing import PackageMap

from hydroilqr.core.errors import InputError, one_line
from hydroilqr.storage.atomic import write_files_atomically

CONVERTED_EXTENSIONS = (".stl", ".dae", ".ply")
MESH_EXTENSIONS = (".obj", ".vtk", ".gltf", ".glb", *CONVERTED_EXTENSIONS)
# URDF: <mesh filename="..."/>; SDF: <uri>...</uri> inside <mesh>.
_FORMAT = b"obj with vertex normals, v1"
_VISUAL_FORMAT = b"gltf with embedded buffers, y-up, dae units and up axis, v2"
# A <visual> or <collision> element (URDF and SDF), so that each reference knows its role.
_ELEMENT = re.compile(r"<(visual|collision)\b[^>]*?(?<!/)>.*?</\1\s*>", re.DOTALL | re.IGNORECASE)
_REFERENCE = re.compile(r'(filename\s*=\s*")([^"]+)(")|(<uri>\s*)([^<]+?)(\s*</uri>)')


def cache_dir() -> Path:
    """Where converted meshes go: ``$HYDROILQR_CACHE`` or ``~/.cache/hydroilqr/meshes``."""
    root = os.environ.get("HYDROILQR_CACHE")
    return Path(root) if root else Path.home() / ".cache" / "hydroilqr" / "meshes"


def resolve_uri(uri: str, base: Path, package_map: PackageMap) -> Path:
    """The file a model's mesh reference names (``package://``, ``file://``, or a path relative
    to the model file's directory ``base``)."""
    if uri.startswith(("package://", "model://")):
        try:
            return Path(package_map.ResolveUrl(uri))
        except RuntimeError as exc:
            package, _, rest = uri.split("://", 1)[1].partition("/")
            if package_map.Contains(package):  # the package is there; the file is not
                raise InputError(f"mesh file not found: {Path(package_map.GetPath(package)) / rest}"
                                 f" ({uri!r}, in package {package!r})") from exc
            raise InputError(f"cannot resolve {uri!r}: add package {package!r} to [model] "
                             f"package_paths ({one_line(exc, 120)})") from exc
    if uri.startswith("file://"):
        return Path(uri[len("file://"):])
    return (base / uri).resolve()


def _atomic_write(path: Path, data: bytes) -> None:
    # Worker processes rebuild the same system at once: each writes its own temporary file and
    # renames it (io's one atomic writer), so a reader never sees a partial file.
    try:
        write_files_atomically({path: data})
    except (OSError, InputError) as exc:
        where = ("HYDROILQR_CACHE" if os.environ.get("HYDROILQR_CACHE")
                 else "the default cache ~/.cache/hydroilqr/meshes")
        reason = exc.strerror if isinstance(exc, OSError) and exc.strerror else one_line(exc)
        raise InputError(f"cannot write the converted-mesh cache {path.parent} ({where}): "
                         f"{reason}; point HYDROILQR_CACHE at a writable directory") from exc


def convert_mesh(source: Path, directory: Path | None = None) -> Path:
    """``source`` (STL, DAE, PLY) as a Wavefront ``.obj`` in the cache, named by its content hash.

    Raises:
        InputError: The file is missing or unreadable, or trimesh is not installed.
    """
    if not source.is_file():
        raise InputError(f"mesh file not found: {source}")
    data = source.read_bytes()
    # The export format is part of the key: a changed format never reuses an old file.
    digest = hashlib.sha256(_FORMAT + data).hexdigest()[:16]
    target = (directory or cache_dir()) / f"{source.stem}-{digest}.obj"
    if target.is_file():
        return target
    try:
        import trimesh
    except ImportError as exc:
        raise InputError(f"{source.name}: Drake cannot use {source.suffix} meshes for contact; "
                         "install trimesh (pip install trimesh) or convert it to .obj") from exc
    try:
        mesh = trimesh.load(source, force="mesh")
        # Normals: Drake's renderers (hydroilqr view) refuse an OBJ without them.
        text = trimesh.exchange.obj.export_obj(mesh, include_normals=True,
                                               include_color=False, include_texture=False)
    except Exception as exc:  # trimesh raises many kinds for bad or unsupported files
        if isinstance(exc, ImportError) and source.suffix.lower() != ".dae":
            # trimesh reaches for optional modules (charset_normalizer) on files it cannot parse
            raise InputError(f"cannot convert mesh {source}: it is not a readable "
                             f"{source.suffix[1:].upper()} file (convert it to .obj)") from exc
        raise InputError(f"cannot convert mesh {source}: {one_line(exc, 150)} (convert it to "
                         ".obj, or install pycollada for .dae)") from exc
    if len(mesh.faces) == 0:
        raise InputError(f"mesh {source} has no triangles")
    _atomic_write(target, text.encode())
    return target


def convert_visual(source: Path, directory: Path | None = None) -> Path:
    """``source`` (DAE, STL, PLY) as a glTF file in the cache, its materials and colours kept
    (Drake's renderer reads .obj and .gltf; an OBJ export would drop the materials).

    Raises:
        InputError: The file is missing or unreadable, or trimesh (pycollada for .dae) is
            not installed.
    """
    if not source.is_file():
        raise InputError(f"mesh file not found: {source}")
    data = source.read_bytes()
    digest = hashlib.sha256(_VISUAL_FORMAT + data).hexdigest()[:16]
    target = (directory or cache_dir()) / f"{source.stem}-{digest}.gltf"
    if target.is_file():
        return target
    try:
        import trimesh
    except ImportError as exc:
        raise InputError("install trimesh (pip install trimesh)") from exc
    try:
        scene = trimesh.load(source, force="scene")
        # Into the model's frame (a DAE's unit and up axis, which trimesh reads but leaves
        # unapplied), then from Drake's z up to glTF's y up (Drake turns glTF back on loading).
        scene.apply_transform(_Z_UP_TO_Y_UP @ _dae_frame(data) if source.suffix.lower() ==
                              ".dae" else _Z_UP_TO_Y_UP)
        files = trimesh.exchange.gltf.export_gltf(scene, embed_buffers=True)
    except Exception as exc:  # trimesh raises many kinds for bad or unsupported files
        hint = " (pip install pycollada)" if source.suffix.lower() == ".dae" else ""
        raise InputError(f"{one_line(exc, 120)}{hint}") from exc
    _atomic_write(target, files["model.gltf"])
    return target


#: x, y, z -> x, z, -y: Drake's z-up frame to glTF's y-up one.
_Z_UP_TO_Y_UP = np.array([[1.0, 0, 0, 0], [0, 0, 1, 0], [0, -1, 0, 0], [0, 0, 0, 1]])
#: A DAE's up axis to z up (COLLADA's default is Y_UP).
_UP_AXES = {"Z_UP": np.eye(4), "Y_UP": _Z_UP_TO_Y_UP.T,
            "X_UP": np.array([[0.0, 0, -1, 0], [0, 1, 0, 0], [1, 0, 0, 0], [0, 0, 0, 1]])}


def _dae_frame(data: bytes) -> np.ndarray:
    """(4, 4) from a DAE's raw coordinates to the model's: its unit and up axis."""
    head = data[:4096].decode("utf-8", "replace")
    up = re.search(r"<up_axis>\s*([XYZ]_UP)\s*</up_axis>", head)
    unit = re.search(r"<unit\b[^>]*\bmeter\s*=\s*\"([0-9.eE+-]+)\"", head)
    scale = np.diag([float(unit.group(1))] * 3 + [1.0]) if unit else np.eye(4)
    return _UP_AXES[up.group(1) if up else "Y_UP"] @ scale


def prepare_model_file(path: str | Path, package_map: PackageMap,
                       directory: Path | None = None, renderer: bool = False) -> str:
    """The model file to parse: ``path`` itself, or a copy whose meshes are made readable.

    Collision meshes in STL, DAE or PLY are converted to OBJ for contact (an error if that
    fails: contact cannot do without them). Visual meshes are never converted for contact:
    Meshcat reads .obj, .gltf and .dae as they are (a DAE keeps its colours); STL and PLY
    visuals become OBJ (coloured by the file's ``<material>``), and with ``renderer`` (Drake's
    VTK renderer, which reads no DAE) a DAE visual becomes glTF with its materials. A visual
    mesh that cannot be read is dropped from the copy with one warning line per model file.

    Args:
        path: A URDF or SDF file.
        package_map: Resolves ``package://`` references (the parser's).
        directory: Cache directory (default :func:`cache_dir`).
        renderer: The plant's scene graph has a renderer (snapshots): DAE visuals to glTF.

    Returns:
        The path to hand to Drake's parser.
    """
    path = Path(path)
    try:
        text = path.read_bytes().decode("utf-8")
    except UnicodeDecodeError as exc:
        raise InputError(f"model file {path} is not UTF-8 text (URDF and SDF must be): "
                         f"{exc.reason} at byte {exc.start}") from exc
    if not any(ext in text.lower() for ext in CONVERTED_EXTENSIONS):
        return str(path)
    base = path.parent
    dropped: list[tuple[str, str]] = []

    def reference(match: re.Match, kind: str) -> str:
        groups = match.groups()
        before, uri, after = groups[0:3] if groups[1] is not None else groups[3:6]
        uri = uri.strip()
        if not uri.lower().endswith(MESH_EXTENSIONS):
            # Other relative references (an SDF <include>) must still resolve from the copy.
            if "://" in uri or Path(uri).is_absolute():
                return match.group(0)
            return f"{before}{(base / uri).resolve()}{after}"
        if kind == "visual":
            return f"{before}{_visual_file(uri, base, package_map, directory, renderer)}{after}"
        file = resolve_uri(uri, base, package_map)
        if file.suffix.lower() in CONVERTED_EXTENSIONS:
            file = convert_mesh(file, directory)
        return f"{before}{file}{after}"

    def element(match: re.Match) -> str:
        kind = match.group(1).lower()
        try:
            return _REFERENCE.sub(lambda m: reference(m, kind), match.group(0))
        except _Unreadable as exc:
            dropped.append(exc.args)
            return ""

    def outside(chunk: str) -> str:
        return _REFERENCE.sub(lambda m: reference(m, "other"), chunk)

    pieces, last = [], 0
    for match in _ELEMENT.finditer(text):
        pieces += [outside(text[last:match.start()]), element(match)]
        last = match.end()
    rewritten = "".join([*pieces, outside(text[last:])])
    if dropped:
        _warn_dropped(path, dropped)
    digest = hashlib.sha256(rewritten.encode()).hexdigest()[:16]
    target = (directory or cache_dir()) / f"{path.stem}-{digest}{path.suffix}"
    if not target.is_file():
        _atomic_write(target, rewritten.encode())
    return str(target)


class _Unreadable(Exception):
    """A visual mesh that cannot be shown: args (file name, why)."""


def _visual_file(uri: str, base: Path, package_map: PackageMap, directory: Path | None,
                 renderer: bool) -> Path:
    """The file a visual mesh reference should name in the copy (raises _Unreadable)."""
    try:
        file = resolve_uri(uri, base, package_map)
    except InputError as exc:
        raise _Unreadable(uri.rsplit("/", 1)[-1], one_line(exc, 120)) from exc
    suffix = file.suffix.lower()
    if not file.is_file():
        raise _Unreadable(file.name, "file not found")
    try:
        if suffix in (".stl", ".ply"):
            return convert_mesh(file, directory)
        if suffix == ".dae" and renderer:
            return convert_visual(file, directory)
    except InputError as exc:
        raise _Unreadable(file.name, str(exc).removeprefix(f"{file.name}: ")) from exc
    return file


def _warn_dropped(path: Path, dropped: list[tuple[str, str]]) -> None:
    """One warning line for the visual meshes of ``path`` left out (once per process; worker
    processes, which rebuild the same system, stay quiet)."""
    import multiprocessing
    import warnings

    from hydroilqr.core.errors import HydroIlqrWarning

    if multiprocessing.parent_process() is not None:
        return
    names = sorted({name for name, _ in dropped})
    reasons = sorted({why for _, why in dropped})
    shown = ", ".join(names[:4]) + (f" and {len(names) - 4} more" if len(names) > 4 else "")
    warnings.warn(f"{path.name}: {len(names)} visual mesh(es) cannot be read and are not drawn "
                  f"({shown}): {'; '.join(reasons)}", HydroIlqrWarning, stacklevel=3)
