"""A model file's own contact tags survive add_hydroelastic_properties (issue 24, bug 5): the
spec's [contact] fills in what a file leaves out, it never replaces what the file states."""

import pytest
from pydrake.multibody.parsing import Parser
from pydrake.multibody.plant import AddMultibodyPlant, MultibodyPlantConfig
from pydrake.systems.framework import DiagramBuilder

from hydroilqr.model.contact import ContactProperties, add_hydroelastic_properties

URDF = """<?xml version="1.0"?>
<robot name="r" xmlns:drake="http://drake.mit.edu">
  <link name="a">
    <inertial><mass value="1"/><inertia ixx="1" ixy="0" ixz="0" iyy="1" iyz="0" izz="1"/>
      </inertial>
    <collision name="tagged"><geometry><sphere radius="0.05"/></geometry>
      <drake:proximity_properties><drake:mu_dynamic value="0.05"/>
        <drake:mu_static value="0.07"/><drake:hunt_crossley_dissipation value="3.5"/>
        <drake:hydroelastic_modulus value="2e5"/></drake:proximity_properties></collision>
    <collision name="bare"><origin xyz="0.4 0 0"/><geometry><sphere radius="0.05"/>
      </geometry></collision>
    <collision name="rigid"><origin xyz="0.8 0 0"/><geometry><sphere radius="0.05"/></geometry>
      <drake:proximity_properties><drake:rigid_hydroelastic/>
        <drake:mesh_resolution_hint value="0.02"/><drake:mu_dynamic value="0.3"/>
        <drake:mu_static value="0.3"/></drake:proximity_properties></collision>
  </link>
</robot>"""
SDF = """<?xml version="1.0"?><sdf version="1.7"><model name="s"><link name="b">
  <collision name="sdf_mu"><geometry><sphere><radius>0.05</radius></sphere></geometry>
    <surface><friction><ode><mu>0.05</mu><mu2>0.05</mu2></ode></friction></surface></collision>
</link></model></sdf>"""


def properties():
    config = MultibodyPlantConfig(time_step=0.01, contact_model="hydroelastic",
                                  use_sampled_output_ports=False)
    plant, scene_graph = AddMultibodyPlant(config, DiagramBuilder())
    Parser(plant).AddModelsFromString(URDF, "urdf")
    Parser(plant).AddModelsFromString(SDF, "sdf")
    add_hydroelastic_properties(plant, scene_graph, ContactProperties(
        "compliant", modulus=1e6, dissipation=1.0, mu_static=0.6, mu_dynamic=0.5))
    inspector = scene_graph.model_inspector()
    return {inspector.GetName(g).split("::")[-1]: inspector.GetProximityProperties(g)
            for body in ("a", "b") for g in plant.GetCollisionGeometriesForBody(
                plant.GetBodyByName(body))}


def friction(props):
    f = props.GetProperty("material", "coulomb_friction")
    return f.static_friction(), f.dynamic_friction()


def test_the_files_friction_dissipation_and_modulus_are_kept():
    props = properties()
    tagged = props["tagged"]
    assert tagged.HasProperty("hydroelastic", "compliance_type")  # what the file lacked
    assert friction(tagged) == (0.07, 0.05)  # was replaced by [contact]'s 0.6, 0.5
    assert tagged.GetProperty("material", "hunt_crossley_dissipation") == 3.5
    assert tagged.GetProperty("hydroelastic", "hydroelastic_modulus") == 2e5
    assert friction(props["sdf_mu"]) == (0.05, 0.05)  # an SDF's <mu>: 0.05 stays 0.05
    rigid = props["rigid"]  # complete hydroelastic tags: untouched
    assert not rigid.HasProperty("hydroelastic", "hydroelastic_modulus")
    assert rigid.GetProperty("hydroelastic", "resolution_hint") == 0.02
    assert friction(rigid) == (0.3, 0.3)
    assert not rigid.HasProperty("material", "hunt_crossley_dissipation")


def test_untagged_geometry_takes_the_material():
    bare = properties()["bare"]
    # Drake's parser gives it friction (1, 1): not the file's statement, so [contact]'s.
    assert friction(bare) == pytest.approx((0.6, 0.5))
    assert bare.GetProperty("material", "hunt_crossley_dissipation") == 1.0
    assert bare.GetProperty("hydroelastic", "hydroelastic_modulus") == 1e6
