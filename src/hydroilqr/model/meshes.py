"""Model files as vendors ship them: mesh formats Drake cannot use for contact are converted.

Drake registers a collision mesh by its convex hull, which it computes from ``.obj``, ``.vtk``
and ``.gltf`` files only; an STL or DAE mesh in a URDF or SDF fails while parsing. Before parsing,
:func:`prepare_model_file` converts such meshes to ``.obj`` with trimesh (``pip install trimesh``;
DAE also needs ``pycollada``) into a cache directory and writes a copy of the model file that
refers to them; every other mesh reference and relative path of the copy is made absolute so the
copy can live beside the converted meshes. Files without such meshes are used as they are.
"""

from __future__ import annotations

import hashlib
import os
import re
from pathlib import Path

from pydrake.multibody.parsing import PackageMap

from hydroilqr.core.errors import InputError, one_line
from hydroilqr.storage.atomic import write_files_atomically

CONVERTED_EXTENSIONS = (".stl", ".dae", ".ply")
MESH_EXTENSIONS = (".obj", ".vtk", ".gltf", ".glb", *CONVERTED_EXTENSIONS)
# URDF: <mesh filename="..."/>; SDF: <uri>...</uri> inside <mesh>.
_FORMAT = b"obj with vertex normals, v1"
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


def prepare_model_file(path: str | Path, package_map: PackageMap,
                       directory: Path | None = None) -> str:
    """The model file to parse: ``path`` itself, or a copy whose STL/DAE meshes are converted.

    Args:
        path: A URDF or SDF file.
        package_map: Resolves ``package://`` references (the parser's).
        directory: Cache directory (default :func:`cache_dir`).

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

    def replace(match: re.Match) -> str:
        groups = match.groups()
        before, uri, after = groups[0:3] if groups[1] is not None else groups[3:6]
        uri = uri.strip()
        if not uri.lower().endswith(MESH_EXTENSIONS):
            # Other relative references (an SDF <include>) must still resolve from the copy.
            if "://" in uri or Path(uri).is_absolute():
                return match.group(0)
            return f"{before}{(base / uri).resolve()}{after}"
        file = resolve_uri(uri, base, package_map)
        if file.suffix.lower() in CONVERTED_EXTENSIONS:
            file = convert_mesh(file, directory)
        return f"{before}{file}{after}"

    rewritten = _REFERENCE.sub(replace, text)
    digest = hashlib.sha256(rewritten.encode()).hexdigest()[:16]
    target = (directory or cache_dir()) / f"{path.stem}-{digest}{path.suffix}"
    if not target.is_file():
        _atomic_write(target, rewritten.encode())
    return str(target)
