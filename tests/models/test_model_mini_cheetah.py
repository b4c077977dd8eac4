"""Mini Cheetah model: structure vs. the yaml, gravity vs. independent kinematics, standing."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import yaml
from pydrake.geometry import Role
from pydrake.math import RigidTransform
from pydrake.multibody.parsing import Parser
from pydrake.multibody.plant import AddMultibodyPlant, MultibodyPlant, MultibodyPlantConfig
from pydrake.multibody.tree import JointActuatorIndex
from pydrake.systems.framework import DiagramBuilder

from hydroilqr.core.errors import InputError
from hydroilqr.model.statics import holding_torques
from hydroilqr.models import generate, generate_mini_cheetah
from hydroilqr.models.ground import add_ground
from hydroilqr.models.mini_cheetah import (
    FOOT_FRAMES,
    FOOT_RADIUS,
    MINI_CHEETAH_URDF,
    add_mini_cheetah,
    standing_state,
)

PARAMS_FILE = Path(generate_mini_cheetah.__file__).parent / "params" / "mini_cheetah_params.yaml"
GRAVITY = np.array([0.0, 0.0, -9.81])
DT = 0.005


@pytest.fixture(scope="module")
def params() -> dict:
    return yaml.safe_load(PARAMS_FILE.read_text())


def _moving_joints(params: dict) -> list[dict]:
    return [j for j in params["joints"] if j["type"] != "fixed"]


def _build(time_step: float = DT):
    builder = DiagramBuilder()
    plant, scene_graph = AddMultibodyPlant(
        MultibodyPlantConfig(
            time_step=time_step,
            contact_model="hydroelastic",
            discrete_contact_approximation="lagged",
            use_sampled_output_ports=False,
        ),
        builder,
    )
    instance = add_mini_cheetah(plant)
    add_ground(plant)
    plant.Finalize()
    diagram = builder.Build()
    return diagram, plant, scene_graph, instance


@pytest.fixture(scope="module")
def system():
    return _build()


def test_generated_urdf_is_up_to_date() -> None:
    assert MINI_CHEETAH_URDF.is_file()
    assert generate.main(["--check"]) == 0


def test_model_matches_yaml(system, params: dict) -> None:
    _, plant, _, instance = system
    assert (plant.num_positions(), plant.num_velocities(), plant.num_actuators()) == (19, 18, 12)
    base = plant.GetBodyByName("body")
    assert plant.GetFloatingBaseBodies() == {base.index()}
    assert base.floating_positions_start() == 0 and base.floating_velocities_start_in_v() == 0

    joints = _moving_joints(params)
    assert len(joints) == 12
    for i, spec in enumerate(joints):
        actuator = plant.get_joint_actuator(JointActuatorIndex(i))
        joint = actuator.joint()
        assert joint.name() == spec["name"]
        assert joint.type_name() == "revolute"
        np.testing.assert_array_equal(joint.revolute_axis(), spec["axis"])
        limit = spec["limit"]
        assert actuator.effort_limit() == limit["effort"]
        assert joint.position_lower_limits()[0] == limit["lower"]
        assert joint.position_upper_limits()[0] == limit["upper"]
        assert joint.velocity_upper_limits()[0] == limit["velocity"]
        assert joint.velocity_lower_limits()[0] == -limit["velocity"]

    context = plant.CreateDefaultContext()
    total = sum(link.get("mass", 0.0) for link in params["links"])
    assert plant.CalcTotalMass(context, [instance]) == pytest.approx(total, rel=1e-12)
    for link in params["links"]:
        if "mass" in link:
            body = plant.GetBodyByName(link["name"])
            assert body.default_mass() == link["mass"]
            np.testing.assert_allclose(body.default_com(), link["com"])


def test_contact_geometry_only_on_feet_and_body(system) -> None:
    _, plant, scene_graph, instance = system
    inspector = scene_graph.model_inspector()
    owners = {}
    for body_index in plant.GetBodyIndices(instance):
        body = plant.get_body(body_index)
        for geometry_id in plant.GetCollisionGeometriesForBody(body):
            owners[inspector.GetName(geometry_id)] = (body.name(), geometry_id)
    assert sorted(b for b, _ in owners.values()) == sorted(
        ["body", "shank_fl", "shank_fr", "shank_hl", "shank_hr"]
    )
    for name, (body_name, geometry_id) in owners.items():
        props = inspector.GetProximityProperties(geometry_id)
        # The compliance type itself is not bound in pydrake; only compliant geometry has a modulus.
        has_modulus = props.HasProperty("hydroelastic", "hydroelastic_modulus")
        assert props.HasProperty("hydroelastic", "compliance_type"), name
        assert props.GetProperty("material", "hunt_crossley_dissipation") == 0.0
        friction = props.GetProperty("material", "coulomb_friction")
        assert (friction.static_friction(), friction.dynamic_friction()) == (0.6, 0.5)
        if body_name == "body":
            assert has_modulus
            assert props.GetProperty("hydroelastic", "hydroelastic_modulus") == 1e4
        else:
            assert not has_modulus, name
            assert inspector.GetShape(geometry_id).radius() == FOOT_RADIUS
    # Feet and body never pair with each other; every one of them pairs with the ground.
    ids = [geometry_id for _, geometry_id in owners.values()]
    ground = next(
        g
        for g in inspector.GetAllGeometryIds(Role.kProximity)
        if inspector.GetFrameId(g) == inspector.world_frame_id()
    )
    for a in ids:
        assert not inspector.CollisionFiltered(a, ground)
        for b in ids:
            if a != b:
                assert inspector.CollisionFiltered(a, b)


def _rotation_rpy(rpy) -> np.ndarray:
    r, p, y = rpy
    cr, sr, cp, sp, cy, sy = np.cos(r), np.sin(r), np.cos(p), np.sin(p), np.cos(y), np.sin(y)
    Rx = np.array([[1, 0, 0], [0, cr, -sr], [0, sr, cr]])
    Ry = np.array([[cp, 0, sp], [0, 1, 0], [-sp, 0, cp]])
    Rz = np.array([[cy, -sy, 0], [sy, cy, 0], [0, 0, 1]])
    return Rz @ Ry @ Rx


def _rotation_axis_angle(axis, angle: float) -> np.ndarray:
    k = np.asarray(axis, dtype=float) / np.linalg.norm(axis)
    K = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    return np.eye(3) + np.sin(angle) * K + (1 - np.cos(angle)) * K @ K


def _rotation_quaternion(w: float, x: float, y: float, z: float) -> np.ndarray:
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
        ]
    )


def _reference_gravity_forces(params, quaternion, base_position, angles) -> dict:
    """Generalized gravity forces from the yaml alone (no Drake)."""
    links = {link["name"]: link for link in params["links"]}
    pose = {"body": (_rotation_quaternion(*quaternion), np.asarray(base_position, dtype=float))}
    axes = {}
    for joint in _moving_joints(params):
        R_p, p_p = pose[joint["parent"]]
        R_j = R_p @ _rotation_rpy(joint["origin_rpy"])
        o_j = p_p + R_p @ np.asarray(joint["origin_xyz"])
        axis = np.asarray(joint["axis"], dtype=float)
        pose[joint["child"]] = (R_j @ _rotation_axis_angle(axis, angles[joint["name"]]), o_j)
        axes[joint["name"]] = (joint["child"], R_j @ axis, o_j)
    children = {}
    for joint in _moving_joints(params):
        children.setdefault(joint["parent"], []).append(joint["child"])

    def subtree(name):
        yield name
        for child in children.get(name, []):
            yield from subtree(child)

    com = {n: pose[n][1] + pose[n][0] @ np.asarray(links[n]["com"]) for n in pose}
    weight = {n: links[n]["mass"] * GRAVITY for n in pose}
    p_base = pose["body"][1]
    forces = {
        "base_angular": sum(np.cross(com[n] - p_base, weight[n]) for n in pose),
        "base_linear": sum(weight.values()),
    }
    for name, (child, axis, origin) in axes.items():
        forces[name] = sum(weight[n] @ np.cross(axis, com[n] - origin) for n in subtree(child))
    return forces


def test_gravity_forces_match_independent_kinematics(system, params: dict) -> None:
    _, plant, _, _ = system
    rng = np.random.default_rng(7)
    quaternion = rng.normal(size=4)
    quaternion /= np.linalg.norm(quaternion)
    base_position = np.array([0.3, -0.2, 0.5])
    angles = {
        j["name"]: rng.uniform(j["limit"]["lower"], j["limit"]["upper"])
        for j in _moving_joints(params)
    }
    q = np.zeros(plant.num_positions())
    q[0:4], q[4:7] = quaternion, base_position
    for name, angle in angles.items():
        q[plant.GetJointByName(name).position_start()] = angle
    context = plant.CreateDefaultContext()
    plant.SetPositions(context, q)
    tau_g = plant.CalcGravityGeneralizedForces(context)

    expected = _reference_gravity_forces(params, quaternion, base_position, angles)
    np.testing.assert_allclose(tau_g[0:3], expected["base_angular"], atol=1e-10)
    np.testing.assert_allclose(tau_g[3:6], expected["base_linear"], atol=1e-10)
    for name in angles:
        v = plant.GetJointByName(name).velocity_start()
        assert tau_g[v] == pytest.approx(expected[name], abs=1e-10), name


def test_standing_state_puts_feet_at_ground(system) -> None:
    _, plant, _, _ = system
    x = standing_state(plant)
    assert x.shape == (37,)
    np.testing.assert_array_equal(x[:7], [1, 0, 0, 0, 0, 0, 0.29])
    np.testing.assert_array_equal(x[7:19], np.tile([0.0, -0.8, 1.6], 4))
    context = plant.CreateDefaultContext()
    plant.SetPositionsAndVelocities(context, x)
    heights = [
        plant.GetFrameByName(f).CalcPoseInWorld(context).translation()[2] for f in FOOT_FRAMES
    ]
    # Sphere bottoms about 9 mm deep: the equilibrium penetration of the paper's ground.
    np.testing.assert_allclose(heights, 0.0085, atol=5e-4)


def _simulate_standing(system, tau_scale: float, duration: float = 0.5):
    diagram, plant, _, _ = system
    root = diagram.CreateDefaultContext()
    context = plant.GetMyMutableContextFromRoot(root)
    x0 = standing_state(plant)
    plant.SetPositionsAndVelocities(context, x0)
    tau, forces = holding_torques(plant, context, FOOT_FRAMES)
    plant.get_actuation_input_port().FixValue(context, tau_scale * tau)
    for _ in range(round(duration / DT)):
        x = plant.EvalUniquePeriodicDiscreteUpdate(context).value().copy()
        plant.SetPositionsAndVelocities(context, x)
    return x0, plant.GetPositionsAndVelocities(context), tau, forces


def test_holding_torques_keep_robot_standing(system) -> None:
    x0, x, tau, forces = _simulate_standing(system, 1.0)
    weight = 8.252 * 9.81
    np.testing.assert_allclose(forces.sum(axis=0), [0, 0, weight], atol=1e-9)
    assert np.all(forces[:, 2] > 0)
    assert np.all(np.abs(tau) < 5.0)
    assert np.linalg.norm(x[4:7] - x0[4:7]) < 2e-3  # base position, m
    tilt = 2 * np.arccos(min(1.0, abs(float(x[:4] @ x0[:4]))))
    assert tilt < 0.01  # rad
    np.testing.assert_allclose(x[7:19], x0[7:19], atol=0.01)
    assert np.linalg.norm(x[19:]) < 0.05


def test_zero_torques_collapse(system) -> None:
    x0, x, _, _ = _simulate_standing(system, 0.0)
    assert x[6] < x0[6] - 0.1


def test_holding_torques_input_errors() -> None:
    plant = MultibodyPlant(0.0)
    Parser(plant).AddModels(str(MINI_CHEETAH_URDF))
    plant.WeldFrames(plant.world_frame(), plant.GetFrameByName("body"), RigidTransform())
    plant.Finalize()
    context = plant.CreateDefaultContext()
    with pytest.raises(InputError, match="floating base"):
        holding_torques(plant, context, FOOT_FRAMES)

    _, floating, _, _ = _build(0.0)
    context = floating.CreateDefaultContext()
    floating.SetPositionsAndVelocities(context, standing_state(floating))
    with pytest.raises(InputError, match="at least one contact frame"):
        holding_torques(floating, context, [])
    with pytest.raises(InputError, match="not found"):
        holding_torques(floating, context, ["no_such_frame"])
    with pytest.raises(InputError, match="cannot balance"):
        holding_torques(floating, context, FOOT_FRAMES[:1])


def test_halfspace_ground_has_the_box_pressure_field() -> None:
    """Foot forces on the default half space equal those on the paper's box (to mesh clipping)."""
    from hydroilqr.model.dynamics import DrakeDynamics, DynamicsConfig
    from hydroilqr.tasks.mini_cheetah.task import MiniCheetahBuilder

    forces = {}
    for shape in ("halfspace", "box"):
        dynamics = DrakeDynamics(MiniCheetahBuilder(ground=shape), DynamicsConfig(DT))
        x = standing_state(dynamics.plant)
        x[6] -= 0.004  # feet 4 mm into the ground: well inside the linear part of the field
        u = np.zeros(dynamics.nu)
        forces[shape] = np.array([f for *_, f in dynamics.contact_forces(x, u)])
    assert forces["box"].shape == (4, 3)
    np.testing.assert_allclose(forces["halfspace"], forces["box"], rtol=2e-3, atol=2e-2)
    assert np.all(forces["box"][:, 2] > 5.0)


def test_unknown_ground_shape_is_an_input_error() -> None:
    from hydroilqr.tasks.mini_cheetah.task import MiniCheetahBuilder

    with pytest.raises(InputError, match="ground shape"):
        MiniCheetahBuilder(ground="sphere")


def test_halfspace_ground_still_catches_the_compliant_body() -> None:
    """A falling robot's compliant body lands on the box part of the half-space ground."""
    from hydroilqr.model.dynamics import DrakeDynamics, DynamicsConfig
    from hydroilqr.tasks.mini_cheetah.task import MiniCheetahBuilder

    dynamics = DrakeDynamics(MiniCheetahBuilder(ground="halfspace"), DynamicsConfig(DT))
    x = standing_state(dynamics.plant, base_height=0.04)
    pairs = {(a, b) for a, b, *_ in dynamics.contact_forces(x, np.zeros(dynamics.nu))}
    assert ("body", "world") in pairs or ("world", "body") in pairs


def _robot_properties(dynamics):
    """{body name: (modulus or None, resolution hint, (mu_dynamic, mu_static))}."""
    plant, inspector = dynamics.plant, dynamics.scene_graph.model_inspector()
    model = plant.GetModelInstanceByName("mini_cheetah")
    found = {}
    for index in plant.GetBodyIndices(model):
        body = plant.get_body(index)
        for geometry in plant.GetCollisionGeometriesForBody(body):
            props = inspector.GetProximityProperties(geometry)
            friction = props.GetProperty("material", "coulomb_friction")
            modulus = (props.GetProperty("hydroelastic", "hydroelastic_modulus")
                       if props.HasProperty("hydroelastic", "hydroelastic_modulus") else None)
            found[body.name()] = (modulus, props.GetProperty("hydroelastic", "resolution_hint"),
                                  (friction.dynamic_friction(), friction.static_friction()))
    return found


def test_contact_properties_replace_the_urdfs_and_act() -> None:
    """Body modulus, foot mesh and robot friction: the defaults are the URDF's; changed ones
    replace them, and the friction reaches the contact forces."""
    from hydroilqr.model.dynamics import DrakeDynamics, DynamicsConfig
    from hydroilqr.tasks.mini_cheetah.task import MiniCheetahBuilder

    default = DrakeDynamics(MiniCheetahBuilder(), DynamicsConfig(DT))
    props = _robot_properties(default)
    assert props["body"][0] == 1e4 and props["body"][2] == (0.5, 0.6)
    assert {props[f"shank_{leg}"][1] for leg in ("fl", "fr", "hl", "hr")} == {FOOT_RADIUS}
    changed = DrakeDynamics(MiniCheetahBuilder(body_modulus=2e5, foot_resolution_hint=0.03,
                                               robot_friction=(0.9, 1.0), mu_dynamic=0.9,
                                               mu_static=1.0), DynamicsConfig(DT))
    props = _robot_properties(changed)
    assert props["body"][0] == 2e5 and props["shank_fl"][1] == 0.03
    assert {p[2] for p in props.values()} == {(0.9, 1.0)}
    # Feet 4 mm in, sliding forward: more friction per unit normal force with the ground's
    # friction raised, and more again with the feet's too (Drake combines the two).
    ground_only = DrakeDynamics(MiniCheetahBuilder(mu_dynamic=0.9, mu_static=1.0),
                                DynamicsConfig(DT))
    ratios = []
    for dynamics in (default, ground_only, changed):
        x = standing_state(dynamics.plant)
        x[6] -= 0.004
        x[dynamics.state_space.nq + 3] = 0.5  # base sliding at 0.5 m/s
        f = np.array([f for *_, f in dynamics.contact_forces(x, np.zeros(dynamics.nu))])
        ratios.append(np.abs(f[:, 0]).sum() / f[:, 2].sum())
    assert ratios[0] < ratios[1] < 0.7 * ratios[2]


@pytest.mark.parametrize(("field", "value", "message"), [
    ("body_modulus", -1.0, "body modulus"), ("body_modulus", float("inf"), "body modulus"),
    ("foot_resolution_hint", 0.0, "foot resolution hint"),
    ("robot_friction", (0.7, 0.5), "robot friction"), ("robot_friction", 0.5, "robot friction"),
    ("robot_friction", (True, 1.0), "robot friction")])
def test_bad_contact_properties_are_input_errors(field, value, message) -> None:
    from hydroilqr.tasks.mini_cheetah.task import MiniCheetahBuilder

    with pytest.raises(InputError, match=message):
        MiniCheetahBuilder(**{field: value})


def test_body_clearance_is_the_lowest_box_corner() -> None:
    from hydroilqr.model.dynamics import DrakeDynamics, DynamicsConfig
    from hydroilqr.tasks.mini_cheetah.gait import body_clearance
    from hydroilqr.tasks.mini_cheetah.task import MiniCheetahBuilder

    dynamics = DrakeDynamics(MiniCheetahBuilder(), DynamicsConfig(DT))
    x = standing_state(dynamics.plant, base_height=0.29)
    low = standing_state(dynamics.plant, base_height=0.03)
    # The URDF's body box is 0.1 m tall about the body origin.
    assert body_clearance(dynamics, x[None]) == pytest.approx(0.24)
    assert body_clearance(dynamics, np.stack([x, low])) == pytest.approx(-0.02)
