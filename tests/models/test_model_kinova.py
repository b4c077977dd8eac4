"""Kinova Gen3 + Robotiq 2F-85 model against its parameter files.

The reference values come straight from the yaml copies in ``hydroilqr/models/params``, and the
gravity check uses a forward-kinematics written here in numpy, so a mistake in the generator or
in how Drake reads the URDF shows up as a mismatch.
"""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest
import yaml
from pydrake.geometry import (
    AddCompliantHydroelasticProperties,
    AddContactMaterial,
    HydroelasticContactRepresentation,
    ProximityProperties,
    Sphere,
)
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.multibody.parsing import Parser
from pydrake.multibody.plant import (
    AddMultibodyPlant,
    CoulombFriction,
    MultibodyPlant,
    MultibodyPlantConfig,
)
from pydrake.multibody.tree import RevoluteJoint, SpatialInertia
from pydrake.systems.framework import DiagramBuilder

import hydroilqr.models
from hydroilqr.core.errors import InputError
from hydroilqr.models import generate
from hydroilqr.models.kinova import (
    ARM_JOINTS,
    GRIPPER_BASE_LINK,
    KINOVA_URDF,
    add_arm_model,
    add_kinova_gen3,
)

PARAMS = Path(hydroilqr.models.__file__).parent / "params"
GRAVITY = np.array([0.0, 0.0, -9.81])
# The weld of the gripper to end_effector_link is a modelling choice, not a yaml fact (see the
# comment above gripper_base_joint in the URDF): no tilt, yaw pi/2 as in the paper's code.
GRIPPER_WELD_RPY = (0.0, 0.0, np.pi / 2)
HOME = np.zeros(7)
GENERIC = np.array([0.3, -0.7, 1.1, 1.9, -0.4, 0.8, 2.5])
PUSH = np.array([0.0, np.pi / 4 + 0.13, np.pi, 4.4 - 2 * np.pi, 0.0, 1.2, np.pi / 2])
# Links fold onto each other here (half_arm_1 against the wrist and gripper).
FOLDED = np.array([0.0, 0.0, 0.0, 2.6, 0.0, 2.2, 0.0])


def _load(name: str) -> dict:
    return yaml.safe_load((PARAMS / name).read_text())


@pytest.fixture(scope="module")
def arm() -> dict:
    return _load("kinova_gen3_params.yaml")


@pytest.fixture(scope="module")
def gripper() -> dict:
    return _load("robotiq_2f85_static_params.yaml")


def _build(urdf_text: str | None = None, ball: bool = False):
    """Plant (+ scene graph) as the paper's arm experiment steps it, optionally with a ball."""
    builder = DiagramBuilder()
    config = MultibodyPlantConfig(
        time_step=0.01,
        contact_model="hydroelastic",
        discrete_contact_approximation="lagged",
        use_sampled_output_ports=False,
    )
    plant, scene_graph = AddMultibodyPlant(config, builder)
    if urdf_text is None:
        instance = add_kinova_gen3(plant)
    else:
        (instance,) = Parser(plant).AddModelsFromString(urdf_text, "urdf")
        plant.WeldFrames(plant.world_frame(), plant.GetFrameByName("base_link", instance))
    if ball:
        body = plant.AddRigidBody(
            "ball", plant.AddModelInstance("ball"), SpatialInertia.SolidSphereWithMass(0.258, 0.1)
        )
        props = ProximityProperties()
        AddCompliantHydroelasticProperties(0.05, 5e6, props)
        AddContactMaterial(5.0, None, CoulombFriction(0.3, 0.2), props)
        plant.RegisterCollisionGeometry(body, RigidTransform(), Sphere(0.1), "ball", props)
    plant.Finalize()
    diagram = builder.Build()
    context = diagram.CreateDefaultContext()
    return plant, scene_graph, diagram, context, instance


@pytest.fixture(scope="module")
def model():
    return _build()


# ---------------------------------------------------------------------------------------------
# Independent kinematics from the yaml (numpy only)


def _rpy(rpy) -> np.ndarray:
    r, p, y = rpy
    rx = np.array([[1, 0, 0], [0, np.cos(r), -np.sin(r)], [0, np.sin(r), np.cos(r)]])
    ry = np.array([[np.cos(p), 0, np.sin(p)], [0, 1, 0], [-np.sin(p), 0, np.cos(p)]])
    rz = np.array([[np.cos(y), -np.sin(y), 0], [np.sin(y), np.cos(y), 0], [0, 0, 1]])
    return rz @ ry @ rx


def _about(axis, angle: float) -> np.ndarray:
    k = np.asarray(axis, dtype=float) / np.linalg.norm(axis)
    kx = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    return np.eye(3) + np.sin(angle) * kx + (1 - np.cos(angle)) * kx @ kx


def _all_joints(arm: dict, gripper: dict) -> list[dict]:
    weld = {
        "name": "gripper_weld",
        "type": "fixed",
        "parent": "end_effector_link",
        "child": gripper["links"][0]["name"],
        "origin_xyz": [0.0, 0.0, 0.0],
        "origin_rpy": list(GRIPPER_WELD_RPY),
    }
    return [*arm["joints"], weld, *gripper["joints"]]


def _yaml_gravity_forces(arm: dict, gripper: dict, q: np.ndarray) -> np.ndarray:
    """tau_g = sum_links J_com^T m g, with revolute Jacobian columns a_j x (p_com - o_j)."""
    joints = _all_joints(arm, gripper)
    angle = dict(zip(ARM_JOINTS, q, strict=True))
    pose = {"base_link": (np.eye(3), np.zeros(3))}
    axis_at = {}  # moving joint -> (world axis, world point on the axis)
    parent_joint = {}
    pending = list(joints)
    while pending:  # parents before children, whatever the yaml order
        joint = next(j for j in pending if j["parent"] in pose)
        pending.remove(joint)
        R_p, p_p = pose[joint["parent"]]
        R_j = R_p @ _rpy(joint["origin_rpy"])
        o_j = p_p + R_p @ np.asarray(joint["origin_xyz"])
        if joint["type"] != "fixed":
            axis_at[joint["name"]] = (R_j @ np.asarray(joint["axis"]), o_j)
            R_j = R_j @ _about(joint["axis"], angle[joint["name"]])
        pose[joint["child"]] = (R_j, o_j)
        parent_joint[joint["child"]] = joint
    tau = np.zeros(len(ARM_JOINTS))
    for link in [*arm["links"], *gripper["links"]]:
        if "mass" not in link:
            continue
        R, p = pose[link["name"]]
        p_com = p + R @ np.asarray(link["com"])
        name = link["name"]
        while name in parent_joint:
            joint = parent_joint[name]
            if joint["name"] in axis_at:
                a, o = axis_at[joint["name"]]
                tau[ARM_JOINTS.index(joint["name"])] += np.cross(a, p_com - o) @ (
                    link["mass"] * GRAVITY
                )
            name = joint["parent"]
    return tau


# ---------------------------------------------------------------------------------------------


def test_generated_urdf_is_up_to_date():
    assert generate.outputs()[KINOVA_URDF] == KINOVA_URDF.read_text(), (
        "rerun python -m hydroilqr.models.generate"
    )


def test_joints_actuators_and_limits_match_yaml(model, arm):
    plant, *_ = model
    moving = [j for j in arm["joints"] if j["type"] != "fixed"]
    assert [j["name"] for j in moving] == list(ARM_JOINTS)
    assert plant.num_positions() == plant.num_velocities() == 7
    assert plant.num_actuators() == 7
    for i, spec in enumerate(moving):
        joint = plant.GetJointByName(spec["name"])
        assert isinstance(joint, RevoluteJoint)
        assert joint.position_start() == i
        np.testing.assert_array_equal(joint.revolute_axis(), spec["axis"])
        X_PF = joint.frame_on_parent().GetFixedPoseInBodyFrame()
        np.testing.assert_allclose(X_PF.translation(), spec["origin_xyz"], atol=1e-15)
        np.testing.assert_allclose(X_PF.rotation().matrix(), _rpy(spec["origin_rpy"]), atol=1e-14)
        limit = spec["limit"]
        if spec["type"] == "continuous":
            lower, upper = -np.inf, np.inf
        else:
            lower, upper = limit["lower"], limit["upper"]
        assert joint.position_lower_limits()[0] == lower
        assert joint.position_upper_limits()[0] == upper
        assert joint.velocity_lower_limits()[0] == -limit["velocity"]
        assert joint.velocity_upper_limits()[0] == limit["velocity"]
        actuator = plant.get_joint_actuator(plant.GetJointActuatorIndices()[i])
        assert actuator.joint().name() == spec["name"]
        assert actuator.effort_limit() == limit["effort"]


def test_inertials_and_total_mass_match_yaml(model, arm, gripper):
    plant, _, _, context, instance = model
    links = [link for link in [*arm["links"], *gripper["links"]] if "mass" in link]
    total = sum(link["mass"] for link in links)
    plant_context = plant.GetMyContextFromRoot(context)
    assert plant.CalcTotalMass(plant_context, [instance]) == pytest.approx(total, rel=1e-14)
    for link in links:
        body = plant.GetBodyByName(link["name"], instance)
        m, c, i = link["mass"], np.asarray(link["com"]), link["inertia"]
        I_cm = np.array(
            [
                [i["ixx"], i["ixy"], i["ixz"]],
                [i["ixy"], i["iyy"], i["iyz"]],
                [i["ixz"], i["iyz"], i["izz"]],
            ]
        )
        I_origin = I_cm + m * (c @ c * np.eye(3) - np.outer(c, c))  # parallel-axis theorem
        assert body.default_mass() == m
        np.testing.assert_allclose(body.default_com(), c, atol=1e-15)
        np.testing.assert_allclose(
            body.default_rotational_inertia().CopyToFullMatrix3(), I_origin, rtol=0, atol=1e-12
        )


@pytest.mark.parametrize(
    ("q", "max_torque"), [(HOME, 2e-3), (GENERIC, 5.0)], ids=["home", "generic"]
)
def test_gravity_forces_match_independent_kinematics(model, arm, gripper, q, max_torque):
    plant, _, _, context, instance = model
    plant_context = plant.GetMyContextFromRoot(context)
    plant.SetPositions(plant_context, instance, q)
    expected = _yaml_gravity_forces(arm, gripper, q)
    actual = plant.CalcGravityGeneralizedForces(plant_context)
    np.testing.assert_allclose(actual, expected, rtol=1e-9, atol=1e-12)
    # Home is upright, so only the links' millimetre COM offsets load it; the generic pose
    # loads the shoulder and elbow by several N m.
    assert np.max(np.abs(expected)) > max_torque


def test_capsules_follow_the_yaml_fits(model, arm):
    plant, scene_graph, *_ = model
    inspector = scene_graph.model_inspector()
    capsules = 0
    for link in arm["links"]:
        fit = link.get("collision", [{}])[0].get("capsule_fit")
        geometries = plant.GetCollisionGeometriesForBody(plant.GetBodyByName(link["name"]))
        shapes = [inspector.GetShape(g) for g in geometries]
        if fit is None or type(shapes[0]).__name__ != "Capsule":
            continue
        capsules += 1
        (geometry,) = geometries
        X_BG = inspector.GetPoseInFrame(geometry)
        axis = np.asarray(fit["axis"]) / np.linalg.norm(fit["axis"])
        assert abs(X_BG.rotation().col(2) @ axis) == pytest.approx(1.0, abs=1e-9)
        np.testing.assert_allclose(X_BG.translation(), fit["center"], atol=1e-12)
        assert shapes[0].radius() == fit["radius"]
        assert shapes[0].length() == fit["length"]
    assert capsules == 7


def test_gripper_points_out_of_the_wrist(model):
    plant, _, _, context, instance = model
    plant_context = plant.GetMyContextFromRoot(context)
    plant.SetPositions(plant_context, instance, GENERIC)
    X_WB = plant.GetFrameByName("bracelet_with_vision_link").CalcPoseInWorld(plant_context)
    X_WG = plant.GetFrameByName(GRIPPER_BASE_LINK).CalcPoseInWorld(plant_context)
    outward = X_WG.translation() - X_WB.translation()
    outward /= np.linalg.norm(outward)
    assert X_WG.rotation().col(2) @ outward == pytest.approx(1.0, abs=1e-9)
    X_EG = plant.GetFrameByName(GRIPPER_BASE_LINK).CalcPose(
        plant_context, plant.GetFrameByName("end_effector_link")
    )
    np.testing.assert_allclose(
        X_EG.rotation().matrix(), RotationMatrix.MakeZRotation(np.pi / 2).matrix(), atol=1e-12
    )


def test_self_contact_is_filtered(model):
    _, scene_graph, *_ = model
    assert scene_graph.model_inspector().GetCollisionCandidates() == set()
    # Without the filter group the same pose interpenetrates, and strict hydroelastic contact
    # refuses the rigid-rigid pairs: the filter is what makes the folded pose steppable.
    unfiltered_text = re.sub(
        r"<drake:collision_filter_group.*?</drake:collision_filter_group>",
        "",
        KINOVA_URDF.read_text(),
        flags=re.S,
    )
    for text in (None, unfiltered_text):
        plant, _, _diagram, context, instance = _build(text)
        plant_context = plant.GetMyContextFromRoot(context)
        plant.SetPositions(plant_context, instance, FOLDED)
        plant.get_actuation_input_port().FixValue(plant_context, np.zeros(7))
        if text is None:
            state = plant.EvalUniquePeriodicDiscreteUpdate(plant_context).value()
            assert np.all(np.isfinite(state))
        else:
            with pytest.raises(RuntimeError, match="rigid"):
                plant.EvalUniquePeriodicDiscreteUpdate(plant_context)


@pytest.mark.parametrize(
    "geometry",
    [
        "forearm_link_capsule",
        "spherical_wrist_1_link_capsule",
        "spherical_wrist_2_link_capsule",
        "bracelet_with_vision_link_capsule",
        "robotiq_arg2f_base_link_box",
        "left_outer_finger_box",
        "right_outer_finger_box",
    ],
)
def test_ball_touching_a_link_gets_a_contact_surface(geometry):
    plant, scene_graph, _diagram, context, instance = _build(ball=True)
    plant_context = plant.GetMyContextFromRoot(context)
    sg_context = scene_graph.GetMyContextFromRoot(context)
    ball = plant.GetModelInstanceByName("ball")
    plant.SetPositions(plant_context, instance, PUSH)
    plant.SetPositions(plant_context, ball, [1, 0, 0, 0, 5.0, 5.0, 5.0])
    inspector = scene_graph.model_inspector()
    (target,) = [
        g for g in inspector.GetAllGeometryIds() if inspector.GetName(g).endswith("::" + geometry)
    ]
    # Approach from outside the arm (in front of it, and from either side for the fingers).
    probe = {"left_outer_finger_box": [0.5, -1.0, 0.3], "right_outer_finger_box": [0.5, 1.0, 0.3]}
    query = scene_graph.get_query_output_port().Eval(sg_context)
    (hit,) = [
        d
        for d in query.ComputeSignedDistanceToPoint(probe.get(geometry, [1.5, 0.0, 0.3]), 10.0)
        if d.id_G == target
    ]
    p_WN = query.GetPoseInWorld(target) @ hit.p_GN
    center = p_WN + np.ravel(hit.grad_W) * 0.095  # 5 mm into the ball
    plant.SetPositions(plant_context, ball, [1, 0, 0, 0, *center])
    query = scene_graph.get_query_output_port().Eval(sg_context)
    surfaces = query.ComputeContactSurfaces(HydroelasticContactRepresentation.kPolygon)
    touching = {s.id_M() for s in surfaces} | {s.id_N() for s in surfaces}
    assert target in touching
    plant.get_actuation_input_port().FixValue(plant_context, np.zeros(7))
    state = plant.EvalUniquePeriodicDiscreteUpdate(plant_context).value()
    assert np.all(np.isfinite(state))


def test_add_kinova_gen3_welds_the_base_at_the_given_pose():
    plant = MultibodyPlant(0.0)
    X_WBase = RigidTransform([0.1, -0.2, 0.015])
    instance = add_kinova_gen3(plant, X_WBase)
    plant.Finalize()
    context = plant.CreateDefaultContext()
    X = plant.GetFrameByName("base_link", instance).CalcPoseInWorld(context)
    assert X.IsExactlyEqualTo(X_WBase)
    assert plant.num_positions() == 7


def test_add_arm_model_rejects_bad_input(tmp_path):
    with pytest.raises(InputError, match="not found") as missing:
        add_arm_model(MultibodyPlant(0.0), tmp_path / "nope.urdf", "base_link")
    assert "\n" not in str(missing.value)
    with pytest.raises(InputError, match="no_such_link"):
        add_arm_model(MultibodyPlant(0.0), KINOVA_URDF, "no_such_link")
    broken = tmp_path / "broken.urdf"
    broken.write_text("<robot name='x'><link name='a'>\n</robot>")
    with pytest.raises(InputError, match="could not parse") as bad:
        add_arm_model(MultibodyPlant(0.0), broken, "a")
    assert "\n" not in str(bad.value)
