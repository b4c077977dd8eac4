"""Signed-distance gradients against central differences on the state manifold, for every
kind of joint whose v is not q-dot (issue 24, bug 6: d/dv was used as d/dq; the
contact-seeking stage prices these gradients)."""

from dataclasses import dataclass

import numpy as np
import pytest
from pydrake.geometry import (
    AddCompliantHydroelasticProperties,
    AddRigidHydroelasticProperties,
    Box,
    ProximityProperties,
    Sphere,
)
from pydrake.math import RigidTransform
from pydrake.multibody.parsing import Parser
from pydrake.multibody.tree import PrismaticJoint, RpyFloatingJoint, SpatialInertia

from hydroilqr import DrakeDynamics, DynamicsConfig
from hydroilqr.model.contact import ContactProperties, add_hydroelastic_properties

# A link 1 m up with a sphere off its origin (so rotations move it), jointed to the world by
# JOINT (SDF: a ball joint becomes Drake's ball_rpy joint).
SDF = """<?xml version="1.0"?><sdf version="1.7"><model name="m">
<link name="link"><pose>0 0 1 0 0 0</pose><inertial><mass>1</mass><inertia><ixx>0.01</ixx>
  <iyy>0.01</iyy><izz>0.01</izz><ixy>0</ixy><ixz>0</ixz><iyz>0</iyz></inertia></inertial>
  <collision name="tip"><pose>0.3 0.1 -0.2 0 0 0</pose>
    <geometry><sphere><radius>0.05</radius></sphere></geometry></collision></link>
JOINT
</model></sdf>"""
JOINTS = {
    "ball": '<joint name="j" type="ball"><parent>world</parent><child>link</child></joint>',
    "universal": '<joint name="j" type="universal"><parent>world</parent><child>link</child>'
                 '<axis><xyz>1 0 0</xyz></axis><axis2><xyz>0 1 0</xyz></axis2></joint>',
}


@dataclass(frozen=True)
class Jointed:
    """The link on one joint (rpy_floating, ball, universal or a free quaternion body), a
    block welded to the world and an actuated slider (the dynamics need an input)."""

    kind: str

    def __call__(self, plant, scene_graph) -> None:
        rigid = ProximityProperties()
        AddRigidHydroelasticProperties(0.05, rigid)
        if self.kind in JOINTS:
            Parser(plant).AddModelsFromString(SDF.replace("JOINT", JOINTS[self.kind]), "sdf")
            add_hydroelastic_properties(plant, scene_graph, ContactProperties("rigid"))
        else:
            instance = plant.AddModelInstance("m")
            body = plant.AddRigidBody("link", instance,
                                      SpatialInertia.SolidSphereWithMass(1.0, 0.1))
            if self.kind == "rpy":
                plant.AddJoint(RpyFloatingJoint("j", plant.world_frame(), body.body_frame()))
            plant.RegisterCollisionGeometry(body, RigidTransform([0.3, 0.1, -0.2]),
                                            Sphere(0.05), "tip", rigid)
        slider = plant.AddRigidBody("slider", plant.AddModelInstance("slider"),
                                    SpatialInertia.SolidSphereWithMass(1.0, 0.1))
        plant.AddJointActuator("push", plant.AddJoint(PrismaticJoint(
            "s", plant.world_frame(), slider.body_frame(), [1.0, 0.0, 0.0])))
        compliant = ProximityProperties()
        AddCompliantHydroelasticProperties(0.1, 1e6, compliant)
        plant.RegisterCollisionGeometry(plant.world_body(), RigidTransform([0.6, 0.0, 0.4]),
                                        Box(0.2, 0.2, 0.2), "block", compliant)


def block_distance(dynamics, x, gradients=False):
    (pair,) = [p for p in dynamics.signed_distances(x, gradients)
               if "world/block" in (p.body_a, p.body_b)]
    return pair


@pytest.mark.parametrize(("kind", "joint"), [("rpy", "rpy_floating"), ("ball", "ball_rpy"),
                                             ("universal", "universal"),
                                             ("quaternion", "quaternion_floating")])
def test_distance_gradients_match_differences_on_the_manifold(rng, kind, joint):
    dyn = DrakeDynamics(Jointed(kind), DynamicsConfig(0.01))
    space = dyn.state_space
    types = [dyn.plant.get_joint(i).type_name() for i in dyn.plant.GetJointIndices()]
    assert joint in types
    h = 1e-6
    for _ in range(3):  # generic states: away from the symmetric pose
        x = dyn.default_state()
        x[: space.nq] += rng.normal(0.0, 0.3, size=space.nq)
        x = space.normalize(x)
        pair = block_distance(dyn, x, gradients=True)
        assert 0.05 < pair.distance < 2.0
        differences = np.zeros(space.ndx)
        for i in range(space.nv):  # the velocity half of dx moves no geometry
            e = np.zeros(space.ndx)
            e[i] = h
            differences[i] = (block_distance(dyn, space.integrate(x, e)).distance
                              - block_distance(dyn, space.integrate(x, -e)).distance) / (2 * h)
        assert np.abs(differences).max() > 0.05  # the joint does move the sphere
        np.testing.assert_allclose(pair.gradient, differences, atol=1e-6)
