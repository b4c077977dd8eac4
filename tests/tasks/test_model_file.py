"""A user's own model and problem from a TOML spec: solve, contact with the ground, bad input."""

import json
import textwrap

import numpy as np
import pytest
from test_io_cli import run_cli

from hydroilqr.cli.common import _solve_result
from hydroilqr.core.errors import InputError
from hydroilqr.tasks.spec import problem_from_spec, read_spec

# One actuated link about y at 0.3 m height; its tip sphere (rigid, r = 0.05 m) is 0.5 m out, so
# q > ~0.5 rad swings the tip into the ground.
ARM_URDF = """<?xml version="1.0"?>
<robot name="pusher" xmlns:drake="http://drake.mit.edu">
  <link name="base"/>
  <link name="arm">
    <inertial><origin xyz="0.25 0 0"/><mass value="1.0"/>
      <inertia ixx="0.001" ixy="0" ixz="0" iyy="0.02" iyz="0" izz="0.02"/></inertial>
    <collision name="tip"><origin xyz="0.5 0 0"/><geometry><sphere radius="0.05"/></geometry>
      <drake:proximity_properties><drake:rigid_hydroelastic/>
        <drake:mesh_resolution_hint value="0.05"/><drake:mu_dynamic value="0.5"/>
        <drake:mu_static value="0.5"/></drake:proximity_properties></collision>
  </link>
  <joint name="shoulder" type="revolute"><parent link="base"/><child link="arm"/>
    <origin xyz="0 0 0.3"/><axis xyz="0 1 0"/>
    <limit lower="-3" upper="3" effort="20" velocity="10"/></joint>
  <transmission name="t"><type>transmission_interface/SimpleTransmission</type>
    <joint name="shoulder">
      <hardwareInterface>hardware_interface/EffortJointInterface</hardwareInterface></joint>
    <actuator name="shoulder_motor"><mechanicalReduction>1</mechanicalReduction></actuator>
  </transmission>
</robot>
"""


def write_spec(tmp_path, target=-0.6, extra="", model_extra=""):
    (tmp_path / "arm.urdf").write_text(ARM_URDF)
    spec = tmp_path / "problem.toml"
    spec.write_text(textwrap.dedent(f"""\
        [model]
        files = ["arm.urdf"]
        welds = [{{ frame = "base" }}]
        time_step = 0.01
        ground = {{ shape = "halfspace", modulus = 1e6, dissipation = 1.0 }}
        {model_extra}
        [problem]
        horizon = 30
        x0 = [0.0, 0.0]
        x_nom = [{target}, 0.0]
        Q = [1.0, 0.01]
        R = 0.001
        Qf = [100.0, 1.0]
        initial_guess = "gravity"
        {extra}
        """))
    return spec


def test_spec_solve_reaches_the_target_and_reloads(tmp_path, capsys):
    spec, out = write_spec(tmp_path), tmp_path / "run"
    code, stdout, _ = run_cli(capsys, "solve", "model", "--spec", str(spec), "-o", str(out))
    assert code == 0
    line = json.loads(stdout.strip().splitlines()[-1])
    assert line["status"].startswith("converged") and line["final_state_error"] < 1e-2
    example, problem, loaded = _solve_result(out)
    assert example.name == "model" and problem.horizon == 30
    # The rebuilt problem prices the saved trajectory exactly as the solve did.
    saved = loaded.result
    assert problem.cost(saved.xs, saved.us) == pytest.approx(saved.cost, rel=1e-12)
    # Played back with its own policy on the planning model and step, the plan repeats exactly.
    code, stdout, _ = run_cli(capsys, "playback", str(out), "--controller", "ilqr",
                              "--time-step", "0.01")
    assert code == 0
    played = json.loads(stdout.splitlines()[0])
    assert played["final_state_discrepancy"] < 1e-9
    # The task metrics of the replayed motion are the plan's own.
    assert played["task"]["final_state_error"] == pytest.approx(
        line["final_state_error"], abs=1e-9)


def test_the_ground_stops_the_arm(tmp_path):
    problem, us0 = problem_from_spec(read_spec(write_spec(tmp_path, target=1.2)))
    # Gravity compensation holds the start; the target is 0.7 rad past where the tip meets the
    # ground, so a plan pressing towards it must end against the ground, not through it.
    assert np.allclose(us0, -9.81 * 0.25)  # 1 kg at 0.25 m: the holding torque
    from hydroilqr import ILQR, SolverOptions

    # The damped solver: on Drake 1.58 the paper's undamped member finds a cheaper plan (30.4 vs
    # 34.5) that presses the rigid tip 5.4 cm into the compliant ground.
    options = SolverOptions(max_iterations=15, derivative_method="forward", strategy="single")
    result = ILQR(options).solve(problem, us0)
    q_final = result.xs[-1, 0]
    tip_height = 0.3 - 0.5 * np.sin(q_final)
    assert 0.5 < q_final < 0.8 and tip_height > 0.0  # sunk less than the tip radius
    assert result.cost < result.initial_cost


def test_describe_lists_the_layout(tmp_path, capsys):
    code, stdout, _ = run_cli(capsys, "solve", "model", "--spec", str(write_spec(tmp_path)),
                              "--describe")
    assert code == 0
    info = json.loads(stdout)
    assert (info["nx"], info["ndx"], info["nu"]) == (2, 2, 1)
    assert info["inputs"] == ["shoulder_motor"]


@pytest.mark.parametrize(
    ("kwargs", "words"),
    [
        ({"extra": "frobnicate = 1"}, ["unknown key", "frobnicate", "[problem]"]),
        ({"model_extra": "colour = 'red'"}, ["unknown key", "colour", "[model]"]),
        ({"extra": "u_nom = 'tilted'"}, ["u_nom", "tilted"]),
        ({"target": "0.1, 0.2"}, ["x_nom"]),
        ({"extra": "initial_guess = [[1.0]]"}, ["initial_guess"]),
    ],
)
def test_bad_specs_are_one_line_errors(tmp_path, capsys, kwargs, words):
    if "initial_guess" in kwargs.get("extra", ""):
        spec = write_spec(tmp_path)
        spec.write_text(spec.read_text().replace('initial_guess = "gravity"', kwargs["extra"]))
    else:
        spec = write_spec(tmp_path, **kwargs)
    out = tmp_path / "out"
    code, _, err = run_cli(capsys, "solve", "model", "--spec", str(spec), "-o", str(out))
    assert code == 2 and len(err.strip().splitlines()) == 1 and "Traceback" not in err
    for word in words:
        assert word in err
    assert not out.exists()


@pytest.mark.parametrize(("old", "new", "word"), [
    ("horizon = 30", "horizon = 'long'", "horizon"),
    ("horizon = 30", "horizon = 2.5", "horizon"),
    ("time_step = 0.01", "time_step = -0.01", "time_step"),
])
def test_bad_numbers_are_one_line_errors(tmp_path, capsys, old, new, word):
    spec = write_spec(tmp_path)
    spec.write_text(spec.read_text().replace(old, new))
    code, _, err = run_cli(capsys, "solve", "model", "--spec", str(spec), "-o", str(tmp_path / "o"))
    assert code == 2 and word in err and len(err.strip().splitlines()) == 1


def test_missing_files_are_input_errors(tmp_path):
    with pytest.raises(InputError, match="problem spec not found"):
        read_spec(tmp_path / "nope.toml")
    spec = write_spec(tmp_path)
    (tmp_path / "arm.urdf").unlink()
    with pytest.raises(InputError, match="model file not found"):
        problem_from_spec(read_spec(spec))
    spec.write_text("[model\nfiles = 1")
    with pytest.raises(InputError, match=r"problem\.toml"):
        read_spec(spec)


# The same arm as vendors ship it: no Drake tags, no transmission, its tip a package:// mesh.
BARE_URDF = """<?xml version="1.0"?>
<robot name="pusher">
  <link name="base"/>
  <link name="arm">
    <inertial><origin xyz="0.25 0 0"/><mass value="1.0"/>
      <inertia ixx="0.001" ixy="0" ixz="0" iyy="0.02" iyz="0" izz="0.02"/></inertial>
    <collision name="tip"><origin xyz="0.5 0 0"/><geometry><sphere radius="0.05"/></geometry>
      </collision>
    <collision name="knob"><origin xyz="0.2 0 0"/>
      <geometry><mesh filename="package://arm_description/knob.obj"/></geometry></collision>
  </link>
  <joint name="shoulder" type="revolute"><parent link="base"/><child link="arm"/>
    <origin xyz="0 0 0.3"/><axis xyz="0 1 0"/>
    <limit lower="-3" upper="3" effort="20" velocity="10"/></joint>
</robot>
"""
CUBE_OBJ = "".join(f"v {x} {y} {z}\n" for x in (-0.02, 0.02) for y in (-0.02, 0.02)
                   for z in (-0.02, 0.02)) + "".join(
    f"f {a} {b} {c}\n" for a, b, c in ((1, 3, 2), (2, 3, 4), (5, 6, 7), (6, 8, 7), (1, 2, 5),
                                       (2, 6, 5), (3, 7, 4), (4, 7, 8), (1, 5, 3), (3, 5, 7),
                                       (2, 4, 6), (4, 8, 6)))
BARE_MODEL = """\
[model]
files = ["arm_description/arm.urdf"]
package_paths = { arm_description = "arm_description" }
welds = [{ frame = "base" }]
ground = { shape = "halfspace" }
"""
BARE_ACTUATED = BARE_MODEL + """\
[[model.actuators]]
joint = "shoulder"
effort = 5.0
"""


def write_bare(tmp_path, model=BARE_ACTUATED, rest="[contact]\ncompliance = 'rigid'\n",
               package_xml="arm_description"):
    package = tmp_path / "arm_description"
    package.mkdir(exist_ok=True)
    (package / "arm.urdf").write_text(BARE_URDF)
    (package / "knob.obj").write_text(CUBE_OBJ)
    if package_xml:
        (package / "package.xml").write_text(
            f"<package format='3'><name>{package_xml}</name></package>")
    spec = tmp_path / "bare.toml"
    spec.write_text(model + rest + textwrap.dedent("""
        [problem]
        horizon = 5
        x0 = [0.0, 0.0]
        Q = [1.0, 0.01]
        Qf = [100.0, 1.0]
        initial_guess = "gravity"
        """))
    return spec


def geometry_props(dynamics, name):
    inspector = dynamics.scene_graph.model_inspector()
    for geometry in inspector.GetAllGeometryIds():
        if inspector.GetName(geometry).endswith(name) and inspector.GetProximityProperties(
                geometry) is not None:
            return inspector.GetProximityProperties(geometry)
    raise KeyError(name)


def test_bare_files_get_contact_and_actuators_from_the_spec(tmp_path):
    rest = textwrap.dedent("""\
        [contact]
        compliance = "rigid"
        resolution_hint = 0.02
        dissipation = 3.0
        mu_static = 0.7
        mu_dynamic = 0.6
        [[contact.bodies]]
        body = "arm"
        compliance = "compliant"
        modulus = 2e5
        """)
    problem, _ = problem_from_spec(read_spec(write_bare(tmp_path, rest=rest)))
    dynamics = problem.dynamics
    assert dynamics.nu == 1 and dynamics.u_upper.tolist() == [5.0]
    assert dynamics.describe()["actuator_names"] == ["shoulder_actuator"]
    tip = geometry_props(dynamics, "tip")
    assert tip.GetProperty("hydroelastic", "hydroelastic_modulus") == 2e5  # the arm's override
    assert tip.GetProperty("hydroelastic", "resolution_hint") == 0.02      # the rest: [contact]
    assert tip.GetProperty("material", "hunt_crossley_dissipation") == 3.0
    friction = tip.GetProperty("material", "coulomb_friction")
    assert (friction.static_friction(), friction.dynamic_friction()) == (0.7, 0.6)
    assert geometry_props(dynamics, "knob").HasProperty("hydroelastic", "compliance_type")
    # The arm swings into the ground under gravity, and the ground holds it (tip above z = -r).
    xs = dynamics.rollout(problem.x0, np.zeros((60, 1)))
    assert np.all(0.3 - 0.5 * np.sin(xs[:, 0]) > -0.05)


def test_gravity_and_ground_height(tmp_path):
    model = BARE_ACTUATED.replace('ground = { shape = "halfspace" }',
                                  'ground = { shape = "halfspace", z = 0.1 }\n'
                                  'gravity = [0, 0, -1.62]')
    problem, us0 = problem_from_spec(read_spec(write_bare(tmp_path, model=model)))
    assert np.allclose(us0, -1.62 * 0.25)  # the Moon's holding torque
    inspector = problem.dynamics.scene_graph.model_inspector()
    ground = next(g for g in inspector.GetAllGeometryIds() if inspector.GetName(g) == "ground")
    assert inspector.GetPoseInFrame(ground).translation()[2] == 0.1


def test_ground_below_the_origin(tmp_path):
    # A height, not a size: a negative z (a table top above a floor at -0.2 m) is valid.
    model = BARE_ACTUATED.replace('ground = { shape = "halfspace" }',
                                  'ground = { shape = "halfspace", z = -0.2 }')
    problem, _ = problem_from_spec(read_spec(write_bare(tmp_path, model=model)))
    inspector = problem.dynamics.scene_graph.model_inspector()
    ground = next(g for g in inspector.GetAllGeometryIds() if inspector.GetName(g) == "ground")
    assert inspector.GetPoseInFrame(ground).translation()[2] == -0.2


def test_extra_bodies_welded_and_free(tmp_path):
    rest = textwrap.dedent("""\
        [[model.bodies]]
        name = "wall"
        shape = "box"
        size = [0.1, 1.0, 1.0]
        xyz = [0.8, 0, 0.5]
        [[model.bodies]]
        name = "ball"
        shape = "sphere"
        size = [0.05]
        xyz = [0.3, 0, 0.05]
        rpy = [0, 0, 0.5]
        mass = 0.2
        contact = { compliance = "compliant", modulus = 1e5 }
        [contact]
        compliance = "rigid"
        [[contact.bodies]]
        body = "wall"
        dissipation = 4.0
        [[contact.exclude]]       # the rigid arm and the rigid wall: refused if they can touch
        bodies = ["arm", "wall"]
        """)
    spec = read_spec(write_bare(tmp_path, rest=rest))
    from hydroilqr.tasks.spec import dynamics_from_spec

    dynamics = dynamics_from_spec(spec)
    assert dynamics.nx == 2 + 13  # the arm and the free ball; the wall is welded
    names = dynamics.describe()["position_names"]
    assert names[-3:] == ["ball_x", "ball_y", "ball_z"]
    assert geometry_props(dynamics, "ball").GetProperty("hydroelastic",
                                                          "hydroelastic_modulus") == 1e5
    wall = geometry_props(dynamics, "wall")
    assert not wall.HasProperty("hydroelastic", "hydroelastic_modulus")  # [contact]: rigid
    assert wall.GetProperty("material", "hunt_crossley_dissipation") == 4.0  # its override
    inertia = dynamics.plant.GetBodyByName("ball").default_spatial_inertia()
    assert inertia.get_mass() == 0.2
    x = dynamics.plant.GetPositions(dynamics.plant.CreateDefaultContext())
    assert np.allclose(x[-3:], [0.3, 0, 0.05])


@pytest.mark.parametrize(("model", "rest", "words"), [
    (BARE_ACTUATED, "", ["geometry 'pusher::tip' of body 'arm'", "model instance 'pusher'",
                         "[contact]", "add_hydroelastic_properties"]),
    (BARE_MODEL, None, ["no actuated joints", "[[model.actuators]]", "shoulder"]),
    (BARE_MODEL + "[[model.actuators]]\njoint = 'elbow'\n", None, ["'elbow'", "shoulder"]),
    (BARE_MODEL + "[[model.actuators]]\neffort = 1\n", None, ["needs a joint"]),
    (BARE_MODEL + "[[model.actuators]]\njoint = 'shoulder'\neffort = -1\n", None, ["effort"]),
    (BARE_MODEL + "[[model.actuators]]\njoint = 'shoulder'\ngear = 2\n", None, ["gear"]),
    (BARE_ACTUATED, "[contact]\ncompliance = 'soft'\n", ["compliance", "soft"]),
    (BARE_ACTUATED, "[contact]\nmodulus = -1\n", ["modulus"]),
    (BARE_ACTUATED, "[contact]\nstiffness = 1\n", ["stiffness", "[contact]"]),
    (BARE_ACTUATED, "[contact]\nmarker_size = 'big'\n", ["marker_size"]),
    (BARE_ACTUATED, "[[contact.bodies]]\nbody = 'hand'\n", ["'hand'", "not in the model"]),
    (BARE_ACTUATED, "[[contact.bodies]]\nmodulus = 1e5\n", ["needs a body"]),
    (BARE_ACTUATED, "[[contact.bodies]]\nbody = 'arm'\ncolour = 1\n", ["colour"]),
    (BARE_ACTUATED, "[[model.bodies]]\nname = 'b'\nshape = 'cone'\nsize = [1]\n", ["cone"]),
    (BARE_ACTUATED, "[[model.bodies]]\nname = 'b'\nshape = 'box'\nsize = [1]\n", ["size"]),
    (BARE_ACTUATED, "[[model.bodies]]\nshape = 'box'\nsize = [1, 1, 1]\n", ["needs name"]),
    (BARE_ACTUATED, "[[model.bodies]]\nname = 'b'\nshape = 'box'\nsize = [1, 1, 1]\n"
                    "mass = 'heavy'\n", ["mass"]),
    (BARE_ACTUATED, "[[model.bodies]]\nname = 'b'\nshape = 'box'\nsize = [1, 1, 1]\n"
                    "colour = 'red'\n", ["colour", "model.bodies"]),
    (BARE_ACTUATED, "[[model.bodies]]\nname = 'arm'\nshape = 'box'\nsize = [1, 1, 1]\n",
     ["'arm'", "already"]),
    (BARE_ACTUATED, "[[model.bodies]]\nname = 'b'\nshape = 'box'\nsize = [1, 1, 1]\n"
                    "contact = { hardness = 1 }\n", ["hardness"]),
    (BARE_ACTUATED.replace('"halfspace"', '"halfspace", z = "low"'), None, ["ground z"]),
    (BARE_ACTUATED.replace("[[model.actuators]]", "gravity = [0, -9.81]\n[[model.actuators]]"),
     None, ["[model] gravity", "length 3"]),
    (BARE_ACTUATED.replace('{ arm_description = "arm_description" }',
                           '{ arm_pkg = "arm_description" }'), None,
     ["package.xml", "'arm_description'", "'arm_pkg'", "package_paths"]),
    (BARE_ACTUATED.replace('{ arm_description = "arm_description" }', '["nowhere"]'),
     None, ["package directory not found", "nowhere"]),
    (BARE_ACTUATED.replace('{ arm_description = "arm_description" }', "3"),
     None, ["package_paths"]),
    (BARE_ACTUATED.replace('package_paths = { arm_description = "arm_description" }\n', ""),
     None, ["package://arm_description", "package_paths"]),
])
def test_bad_own_robot_specs_are_one_line_errors(tmp_path, capsys, model, rest, words):
    spec = write_bare(tmp_path, model=model,
                      rest="[contact]\ncompliance = 'rigid'\n" if rest is None else rest)
    out = tmp_path / "out"
    code, _, err = run_cli(capsys, "solve", "model", "--spec", str(spec), "-o", str(out))
    assert code == 2 and len(err.strip().splitlines()) == 1 and "Traceback" not in err, err
    for word in words:
        assert word in err, err
    assert not out.exists()


def test_package_paths_as_a_list_use_the_package_xml_names(tmp_path):
    model = BARE_ACTUATED.replace('{ arm_description = "arm_description" }', '["arm_description"]')
    problem, _ = problem_from_spec(read_spec(write_bare(tmp_path, model=model)))
    assert problem.dynamics.nu == 1
    spec = write_bare(tmp_path, model=model, package_xml=None)
    (tmp_path / "arm_description" / "package.xml").unlink()
    with pytest.raises(InputError, match=r"no package\.xml; name the package: package_paths = \{ "):
        problem_from_spec(read_spec(spec))


@pytest.mark.parametrize("value", ['"false"', "0", "1"])
def test_torque_limits_must_be_a_boolean(tmp_path, value):
    spec = write_spec(tmp_path, extra=f"torque_limits = {value}")
    with pytest.raises(InputError, match="torque_limits must be true or false"):
        problem_from_spec(read_spec(spec))


def test_a_model_file_that_actuates_a_joint_cannot_actuate_it_again(tmp_path):
    spec = write_spec(tmp_path, model_extra="[[model.actuators]]\njoint = 'shoulder'")
    with pytest.raises(InputError, match="already actuated"):
        problem_from_spec(read_spec(spec))
