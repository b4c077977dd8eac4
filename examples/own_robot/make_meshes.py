"""Writes the example robots' mesh files (run once; the meshes are committed).

Vendors ship meshes exported from CAD, mostly binary STL, sometimes OBJ; these stand in for them:
low-poly links (a few dozen triangles keep contact cheap) with their origin at the joint.
Needs trimesh (``pip install trimesh``).
"""

from pathlib import Path

import numpy as np
import trimesh

HERE = Path(__file__).parent


def link(length: float, width: float, height: float, sections: int = 12) -> trimesh.Trimesh:
    """A slab with rounded ends from the joint (x = 0) to the next joint (x = length)."""
    mesh = trimesh.creation.capsule(height=length, radius=0.5 * width, count=[sections, 4])
    mesh.apply_transform(trimesh.transformations.rotation_matrix(np.pi / 2, [0, 1, 0]))
    mesh.apply_scale([1.0, 1.0, height / width])
    mesh.apply_translation([0.5 * length, 0.0, 0.0])
    return mesh


def write(mesh: trimesh.Trimesh, path: Path) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    if path.suffix == ".obj":  # with normals: Drake's renderers need them
        path.write_text(trimesh.exchange.obj.export_obj(mesh, include_normals=True))
    else:
        mesh.export(path)
    print(path.relative_to(HERE), len(mesh.faces), "faces")


def main() -> None:
    pusher = HERE / "planar_pusher_description" / "meshes"
    write(trimesh.creation.cylinder(radius=0.06, height=0.1, sections=16), pusher / "base.stl")
    write(link(0.5, 0.04, 0.04), pusher / "upper_arm.stl")
    write(link(0.45, 0.04, 0.04), pusher / "forearm.stl")
    write(trimesh.creation.icosphere(subdivisions=1, radius=0.02), pusher / "fingertip.obj")
    arm = HERE / "reacher3_description" / "meshes"
    write(trimesh.creation.cylinder(radius=0.08, height=0.1, sections=16), arm / "base_link.stl")
    write(link(0.4, 0.06, 0.06), arm / "link1.stl")
    write(link(0.35, 0.05, 0.05), arm / "link2.stl")
    write(link(0.15, 0.04, 0.04), arm / "link3.stl")
    write(trimesh.creation.box((0.03, 0.06, 0.02)), arm / "gripper.stl")


if __name__ == "__main__":
    main()
