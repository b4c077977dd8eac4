"""Visual meshes are never converted for contact; unreadable ones leave the viewer with one
warning line (their colours: tests/tasks/test_legged.py, on a vendor's DAE)."""

import sys

import pytest
from pydrake.multibody.parsing import PackageMap, Parser
from pydrake.multibody.plant import AddMultibodyPlantSceneGraph
from pydrake.systems.framework import DiagramBuilder

from hydroilqr.core.errors import HydroIlqrWarning, InputError
from hydroilqr.model.meshes import prepare_model_file

trimesh = pytest.importorskip("trimesh")

URDF = """<?xml version="1.0"?>
<robot name="r"><link name="a">
  <inertial><mass value="1"/><inertia ixx="0.01" iyy="0.01" izz="0.01" ixy="0" ixz="0" iyz="0"/>
  </inertial>
  <visual name="shell"><geometry><mesh filename="meshes/shell.dae"/></geometry></visual>
  <visual><geometry><mesh filename="meshes/cover.stl"/></geometry>
    <material name="red"><color rgba="1 0 0 1"/></material></visual>
  <visual><geometry><mesh filename="meshes/gone.obj"/></geometry></visual>
  <collision><geometry><box size="0.1 0.1 0.1"/></geometry></collision>
</link></robot>
"""


def write_model(tmp_path):
    (tmp_path / "meshes").mkdir()
    box = trimesh.creation.box((0.1, 0.1, 0.1))
    box.export(tmp_path / "meshes" / "cover.stl")
    # Not a mesh DAE readers would accept: what matters is that nothing reads it for contact.
    (tmp_path / "meshes" / "shell.dae").write_text("<COLLADA/>")
    (tmp_path / "r.urdf").write_text(URDF)
    return tmp_path / "r.urdf"


def test_visuals_are_kept_for_meshcat_without_pycollada(tmp_path, monkeypatch):
    monkeypatch.setitem(sys.modules, "collada", None)  # as if pycollada were not installed
    urdf = write_model(tmp_path)
    with pytest.warns(HydroIlqrWarning) as caught:
        prepared = prepare_model_file(urdf, PackageMap.MakeEmpty(), tmp_path / "cache")
    text = open(prepared).read()
    assert str(tmp_path / "meshes" / "shell.dae") in text  # Meshcat reads DAE as it is
    assert "cover.stl" not in text and text.count(".obj") == 1  # the STL visual became OBJ
    assert 'rgba="1 0 0 1"' in text  # ... and keeps the file's colour for it
    assert "gone.obj" not in text  # a missing file is dropped from the copy ...
    (message,) = [str(w.message) for w in caught]  # ... with one line
    assert "gone.obj" in message and "\n" not in message and "not drawn" in message
    plant, _ = AddMultibodyPlantSceneGraph(DiagramBuilder(), 0.01)
    Parser(plant).AddModels(prepared)
    assert len(plant.GetVisualGeometriesForBody(plant.GetBodyByName("a"))) == 2


def test_for_the_renderer_an_unreadable_dae_is_dropped_with_one_warning(tmp_path, monkeypatch):
    monkeypatch.setitem(sys.modules, "collada", None)
    urdf = write_model(tmp_path)
    (tmp_path / "meshes" / "gone.obj").write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n")
    with pytest.warns(HydroIlqrWarning) as caught:
        prepared = prepare_model_file(urdf, PackageMap.MakeEmpty(), tmp_path / "cache",
                                      renderer=True)
    text = open(prepared).read()
    assert "shell.dae" not in text and 'name="shell"' not in text
    (message,) = [str(w.message) for w in caught]
    assert "shell.dae" in message and "pycollada" in message


def test_a_collision_dae_still_needs_pycollada(tmp_path, monkeypatch):
    monkeypatch.setitem(sys.modules, "collada", None)
    (tmp_path / "m.dae").write_text("<COLLADA/>")
    (tmp_path / "c.urdf").write_text(
        '<robot name="c"><link name="a"><collision><geometry><mesh filename="m.dae"/>'
        "</geometry></collision></link></robot>")
    with pytest.raises(InputError, match=r"m\.dae"):
        prepare_model_file(tmp_path / "c.urdf", PackageMap.MakeEmpty(), tmp_path / "cache")
