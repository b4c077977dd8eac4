"""A user's own model and problem from a TOML spec: solve, contact with the ground, bad input."""

import json
import textwrap

import numpy as np
import pytest
from test_io_cli import run_cli

from hydroilqr.cli import _solve_result
from hydroilqr.errors import InputError
from hydroilqr.examples.model_file import problem_from_spec, read_spec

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

    result = ILQR(SolverOptions(max_iterations=15, derivative_method="forward")).solve(problem, us0)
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
