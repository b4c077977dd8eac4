"""Small picklable test systems (module-level so worker processes can rebuild them)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from pydrake.geometry import (
    AddCompliantHydroelasticPropertiesForHalfSpace,
    AddContactMaterial,
    AddRigidHydroelasticProperties,
    Box,
    HalfSpace,
    ProximityProperties,
    Sphere,
)
from pydrake.math import RigidTransform
from pydrake.multibody.plant import CoulombFriction
from pydrake.multibody.tree import PrismaticJoint, RevoluteJoint, SpatialInertia


@dataclass(frozen=True)
class DoubleIntegrator:
    """A point mass on a frictionless rail, actuated: x_{k+1} = A x_k + B u_k exactly."""

    mass: float = 2.0
    axes: int = 1

    def __call__(self, plant, scene_graph) -> None:
        del scene_graph
        parent = plant.world_frame()
        for i in range(self.axes):
            inertia = SpatialInertia.SolidSphereWithMass(self.mass, 0.01)
            body = plant.AddRigidBody(f"mass{i}", inertia)
            axis = np.eye(3)[i]
            joint = plant.AddJoint(PrismaticJoint(f"slider{i}", parent, body.body_frame(), axis))
            plant.AddJointActuator(f"force{i}", joint)
            parent = body.body_frame()


def linear_matrices(mass: float, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """A, B of a single-axis DoubleIntegrator under Drake's semi-implicit Euler step."""
    A = np.array([[1.0, dt], [0.0, 1.0]])
    B = np.array([[dt * dt / mass], [dt / mass]])
    return A, B


@dataclass(frozen=True)
class FloatingBodyOnGround:
    """A free rigid box with an actuated pendulum, resting on a compliant ground."""

    ground_modulus: float = 1e6

    def __call__(self, plant, scene_graph) -> None:
        del scene_graph
        box = plant.AddRigidBody("box", SpatialInertia.SolidBoxWithMass(1.5, 0.3, 0.2, 0.1))
        props = ProximityProperties()
        AddRigidHydroelasticProperties(0.1, props)
        AddContactMaterial(friction=CoulombFriction(0.6, 0.5), properties=props)
        plant.RegisterCollisionGeometry(box, RigidTransform(), Box(0.3, 0.2, 0.1), "box", props)
        arm = plant.AddRigidBody("arm", SpatialInertia.SolidSphereWithMass(0.3, 0.05))
        plant.AddJoint(
            RevoluteJoint("hinge", box.body_frame(), arm.body_frame(), [0.0, 1.0, 0.0])
        )
        plant.AddJointActuator("hinge_motor", plant.GetJointByName("hinge"))
        ground = ProximityProperties()
        AddCompliantHydroelasticPropertiesForHalfSpace(1.0, self.ground_modulus, ground)
        AddContactMaterial(dissipation=2.0, friction=CoulombFriction(0.6, 0.5), properties=ground)
        plant.RegisterCollisionGeometry(plant.world_body(), RigidTransform(), HalfSpace(),
                                        "ground", ground)


@dataclass(frozen=True)
class NonHydroelasticPair:
    """A sphere without hydroelastic properties dropped on a rigid box: unsupported when strict
    (``rigid``: a rigid sphere, a pair strict hydroelastic contact cannot compute either)."""

    rigid: bool = False

    def __call__(self, plant, scene_graph) -> None:
        del scene_graph
        ball = plant.AddRigidBody("ball", SpatialInertia.SolidSphereWithMass(1.0, 0.1))
        plain = ProximityProperties()
        if self.rigid:
            AddRigidHydroelasticProperties(0.1, plain)
        AddContactMaterial(friction=CoulombFriction(0.5, 0.5), properties=plain)
        plant.RegisterCollisionGeometry(ball, RigidTransform(), Sphere(0.1), "ball", plain)
        rigid = ProximityProperties()
        AddRigidHydroelasticProperties(0.1, rigid)
        plant.RegisterCollisionGeometry(plant.world_body(), RigidTransform([0, 0, -0.5]),
                                        Box(2, 2, 1), "floor", rigid)
        joint = plant.AddJoint(PrismaticJoint("lift", plant.world_frame(), ball.body_frame(),
                                              [0.0, 0.0, 1.0]))
        plant.AddJointActuator("lift", joint)
