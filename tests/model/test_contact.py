"""Hydroelastic properties for bare geometry, primitive bodies, the strict check, meshes."""

import numpy as np
import pytest
from pydrake.geometry import (
    AddRigidHydroelasticProperties,
    Box,
    HalfSpace,
    ProximityProperties,
    Sphere,
)
from pydrake.math import RigidTransform
from pydrake.multibody.parsing import PackageMap
from pydrake.multibody.plant import AddMultibodyPlant, MultibodyPlantConfig
from pydrake.multibody.tree import SpatialInertia
from pydrake.systems.framework import DiagramBuilder

from hydroilqr.core.errors import InputError
from hydroilqr.model.contact import (
    ContactProperties,
    add_hydroelastic_properties,
    add_primitive_body,
    check_hydroelastic,
    primitive_shape,
)
from hydroilqr.model.meshes import convert_mesh, prepare_model_file


def plant_and_scene_graph():
    config = MultibodyPlantConfig(time_step=0.01, contact_model="hydroelastic",
                                  use_sampled_output_ports=False)
    return AddMultibodyPlant(config, DiagramBuilder())


def props_of(plant, scene_graph, body_name):
    inspector = scene_graph.model_inspector()
    body = plant.GetBodyByName(body_name)
    return [inspector.GetProximityProperties(g) for g in plant.GetCollisionGeometriesForBody(body)]


def bare_scene(plant):
    """Two free bodies with plain (non-hydroelastic) collision geometry and a kept rigid one."""
    for name, shape in (("a", Sphere(0.1)), ("b", Box(0.2, 0.2, 0.2)), ("marker", Sphere(0.001))):
        body = plant.AddRigidBody(name, SpatialInertia.SolidSphereWithMass(1.0, 0.1))
        plant.RegisterCollisionGeometry(body, RigidTransform(), shape, name, ProximityProperties())
    kept = ProximityProperties()
    AddRigidHydroelasticProperties(0.05, kept)
    body = plant.AddRigidBody("kept", SpatialInertia.SolidSphereWithMass(1.0, 0.1))
    plant.RegisterCollisionGeometry(body, RigidTransform(), Sphere(0.1), "kept", kept)


def test_bare_geometry_gets_the_default_and_per_body_materials():
    plant, scene_graph = plant_and_scene_graph()
    bare_scene(plant)
    notes = add_hydroelastic_properties(
        plant, scene_graph, ContactProperties("rigid", mu_static=0.9, mu_dynamic=0.8),
        {"b": ContactProperties("compliant", modulus=3e5, dissipation=2.0)})
    (a,), (b,), (kept,) = (props_of(plant, scene_graph, n) for n in ("a", "b", "kept"))
    assert a.HasProperty("hydroelastic", "compliance_type")
    assert not a.HasProperty("hydroelastic", "hydroelastic_modulus")  # rigid
    assert a.GetProperty("hydroelastic", "resolution_hint") == 0.1  # the sphere's radius
    assert a.GetProperty("material", "coulomb_friction").static_friction() == 0.9
    assert b.GetProperty("hydroelastic", "hydroelastic_modulus") == 3e5
    assert b.GetProperty("material", "hunt_crossley_dissipation") == 2.0
    # A model file's own properties are kept.
    assert kept.GetProperty("hydroelastic", "resolution_hint") == 0.05
    assert not kept.HasProperty("material", "coulomb_friction")
    # The 1 mm marker sphere is taken out of contact, and said so.
    assert props_of(plant, scene_graph, "marker") == [None]
    assert len(notes) == 1 and "'marker'" in notes[0] and "removed from contact" in notes[0]
    plant.Finalize()
    # Nothing is left without properties; what remains, two rigid spheres that can touch, is a
    # pair strict hydroelastic contact cannot compute: refused when built, naming both.
    with pytest.raises(InputError, match="bodies 'a' and 'kept' are both rigid"):
        check_hydroelastic(plant, scene_graph)


def test_only_the_given_model_instances_change():
    plant, scene_graph = plant_and_scene_graph()
    bare_scene(plant)
    instance = plant.AddModelInstance("robot")
    body = plant.AddRigidBody("mine", instance, SpatialInertia.SolidSphereWithMass(1.0, 0.1))
    plant.RegisterCollisionGeometry(body, RigidTransform(), Sphere(0.1), "g", ProximityProperties())
    add_hydroelastic_properties(plant, scene_graph, model_instances=[instance])
    assert props_of(plant, scene_graph, "mine")[0].HasProperty("hydroelastic", "compliance_type")
    assert not props_of(plant, scene_graph, "a")[0].HasProperty("hydroelastic", "compliance_type")
    plant.Finalize()
    with pytest.raises(InputError, match=r"geometry 'a' of body 'a'.*and 2 more"):
        check_hydroelastic(plant, scene_graph)


def test_bad_calls_are_one_line_errors():
    plant, scene_graph = plant_and_scene_graph()
    bare_scene(plant)
    with pytest.raises(InputError, match="body 'nope'"):
        add_hydroelastic_properties(plant, scene_graph, bodies={"nope": ContactProperties()})
    plant.Finalize()
    with pytest.raises(InputError, match="not finalized"):
        add_hydroelastic_properties(plant, scene_graph)


@pytest.mark.parametrize(("kwargs", "word"), [
    ({"compliance": "squishy"}, "compliance"),
    ({"compliance": True}, "compliance"),
    ({"modulus": 0.0}, "modulus"),
    ({"modulus": "1e6"}, "modulus"),
    ({"resolution_hint": -1.0}, "resolution_hint"),
    ({"dissipation": float("nan")}, "dissipation"),
    ({"mu_static": 0.2, "mu_dynamic": 0.5}, "mu_dynamic <= mu_static"),
    ({"mu_dynamic": True}, "mu_dynamic"),
    ({"slab_thickness": 0}, "slab_thickness"),
])
def test_contact_properties_are_checked(kwargs, word):
    with pytest.raises(InputError, match=word):
        ContactProperties(**kwargs)


def test_a_compliant_half_space_gets_a_slab():
    props = ContactProperties(slab_thickness=0.3).proximity_properties(HalfSpace())
    assert props.GetProperty("hydroelastic", "slab_thickness") == 0.3


@pytest.mark.parametrize(("shape", "size", "word"), [
    ("cone", [1.0], "shape"),
    ("box", [1.0, 1.0], "3 positive numbers"),
    ("sphere", [-1.0], "1 positive"),
    ("cylinder", ["a", 1.0], "2 positive"),
    ("box", [1.0, True, 1.0], "3 positive"),
])
def test_primitive_shapes_are_checked(shape, size, word):
    with pytest.raises(InputError, match=word):
        primitive_shape(shape, size)


def test_primitive_bodies_welded_or_free():
    plant, _ = plant_and_scene_graph()
    contact = ContactProperties("rigid")
    add_primitive_body(plant, "wall", primitive_shape("box", [0.1, 1, 1]),
                       RigidTransform([1.0, 0, 0]), contact)
    cylinder = add_primitive_body(plant, "can", primitive_shape("cylinder", [0.05, 0.2]),
                                  RigidTransform([0, 0, 0.1]), contact, mass=0.4)
    with pytest.raises(InputError, match="already in the model"):
        add_primitive_body(plant, "can", Sphere(0.1), RigidTransform(), contact)
    with pytest.raises(InputError, match="mass"):
        add_primitive_body(plant, "ball", Sphere(0.1), RigidTransform(), contact, mass=-1.0)
    plant.Finalize()
    assert plant.num_positions() == 7  # the wall is welded, the can free
    context = plant.CreateDefaultContext()
    inertia = cylinder.CalcSpatialInertiaInBodyFrame(context)
    assert inertia.get_mass() == 0.4
    r, length = 0.05, 0.2
    assert np.allclose(np.diag(inertia.CalcRotationalInertia().CopyToFullMatrix3()),
                       [0.4 * (3 * r * r + length * length) / 12] * 2 + [0.4 * r * r / 2])
    assert np.allclose(plant.GetPositions(context)[4:], [0, 0, 0.1])  # its default pose


STL_URDF = """<?xml version="1.0"?>
<robot name="r"><link name="a">
  <inertial><mass value="1"/><inertia ixx="0.01" iyy="0.01" izz="0.01" ixy="0" ixz="0" iyz="0"/>
  </inertial>
  <visual><geometry><mesh filename="package://my_pkg/meshes/cube.stl"/></geometry></visual>
  <collision><geometry><mesh filename="package://my_pkg/meshes/cube.stl"/></geometry></collision>
  <collision><geometry><mesh filename="../meshes/cube.obj"/></geometry></collision>
</link></robot>
"""


def write_package(tmp_path):
    trimesh = pytest.importorskip("trimesh")
    (tmp_path / "meshes").mkdir()
    (tmp_path / "urdf").mkdir()
    trimesh.creation.box((0.2, 0.2, 0.2)).export(tmp_path / "meshes" / "cube.stl")
    trimesh.creation.box((0.1, 0.1, 0.1)).export(tmp_path / "meshes" / "cube.obj")
    (tmp_path / "urdf" / "r.urdf").write_text(STL_URDF)
    package_map = PackageMap.MakeEmpty()
    package_map.Add("my_pkg", str(tmp_path))
    return tmp_path / "urdf" / "r.urdf", package_map


def test_stl_meshes_are_converted_and_references_made_absolute(tmp_path):
    urdf, package_map = write_package(tmp_path)
    prepared = prepare_model_file(urdf, package_map, tmp_path / "cache")
    text = open(prepared).read()
    assert prepared != str(urdf) and "package://" not in text and ".stl" not in text
    assert str(tmp_path / "meshes" / "cube.obj") in text  # a kept .obj, now absolute
    # The copy parses and its converted mesh takes hydroelastic properties.
    from pydrake.multibody.parsing import Parser

    plant, scene_graph = plant_and_scene_graph()
    Parser(plant).AddModels(prepared)
    add_hydroelastic_properties(plant, scene_graph, ContactProperties("rigid"))
    plant.Finalize()
    # Converting again reuses the cached files.
    assert prepare_model_file(urdf, package_map, tmp_path / "cache") == prepared
    assert len(list((tmp_path / "cache").glob("*.obj"))) == 1


def test_mesh_conversion_errors_name_the_fix(tmp_path, monkeypatch):
    urdf, _ = write_package(tmp_path)
    with pytest.raises(InputError, match=r"add package 'my_pkg' to \[model\] package_paths"):
        prepare_model_file(urdf, PackageMap.MakeEmpty(), tmp_path / "cache")
    with pytest.raises(InputError, match="mesh file not found"):
        convert_mesh(tmp_path / "none.stl", tmp_path / "cache")
    (tmp_path / "bad.stl").write_bytes(b"solid nonsense\nnot a facet\n")
    with pytest.raises(InputError, match=r"bad\.stl"):
        convert_mesh(tmp_path / "bad.stl", tmp_path / "cache")
    import sys

    monkeypatch.setitem(sys.modules, "trimesh", None)  # as if not installed
    with pytest.raises(InputError, match="pip install trimesh"):
        convert_mesh(tmp_path / "meshes" / "cube.stl", tmp_path / "cache2")


def test_sdf_mesh_uris_are_converted_too(tmp_path):
    trimesh = pytest.importorskip("trimesh")
    (tmp_path / "meshes").mkdir()
    trimesh.creation.box((0.2, 0.2, 0.2)).export(tmp_path / "meshes" / "block.STL")
    sdf = tmp_path / "block.sdf"
    sdf.write_text("""<?xml version="1.0"?>
<sdf version="1.7"><model name="block"><link name="block">
  <inertial><mass>1</mass><inertia><ixx>0.01</ixx><iyy>0.01</iyy><izz>0.01</izz></inertia>
  </inertial>
  <collision name="c"><geometry><mesh><uri> meshes/block.STL </uri><scale>2 2 2</scale></mesh>
  </geometry></collision>
</link><include><uri>parts/lid.sdf</uri></include></model></sdf>
""")
    (tmp_path / "parts").mkdir()
    (tmp_path / "parts" / "lid.sdf").write_text(
        '<?xml version="1.0"?><sdf version="1.7"><model name="lid"><link name="lid"/></model>'
        "</sdf>")
    prepared = prepare_model_file(sdf, PackageMap.MakeEmpty(), tmp_path / "cache")
    text = open(prepared).read()
    assert ".STL" not in text and "<scale>2 2 2</scale>" in text
    assert f"<uri>{tmp_path / 'parts' / 'lid.sdf'}</uri>" in text  # still found from the cache
    from pydrake.multibody.parsing import Parser

    plant, scene_graph = plant_and_scene_graph()
    Parser(plant).AddModels(prepared)
    add_hydroelastic_properties(plant, scene_graph, ContactProperties("rigid"))
    inspector = scene_graph.model_inspector()
    (geometry,) = plant.GetCollisionGeometriesForBody(plant.GetBodyByName("block"))
    assert inspector.GetShape(geometry).scale3().tolist() == [2.0, 2.0, 2.0]
    assert plant.HasBodyNamed("lid")  # the included file was found
