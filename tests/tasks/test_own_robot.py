"""The "your own robot" guide's examples, solved from their unmodified vendor-style files."""

import json
from pathlib import Path

import numpy as np
import pytest
from test_io_cli import run_cli

from hydroilqr.tasks.spec import dynamics_from_spec, read_spec

EXAMPLES = Path(__file__).resolve().parents[2] / "examples" / "own_robot"


@pytest.fixture(autouse=True)
def mesh_cache(tmp_path, monkeypatch):
    # Converted meshes go to a fresh cache: the conversion itself is exercised every run.
    monkeypatch.setenv("HYDROILQR_CACHE", str(tmp_path / "cache"))


def test_the_pusher_pushes_the_box_against_the_wall(tmp_path, capsys):
    out = tmp_path / "push"
    code, stdout, err = run_cli(capsys, "solve", "model", "--spec",
                                str(EXAMPLES / "push_box.toml"), "-o", str(out),
                                "--option", "max_iterations=8")
    assert code == 0, err
    line = json.loads(stdout.strip().splitlines()[-1])
    assert line["cost"] < 0.2  # from 28.4 at the initial guess
    xs = np.load(out / "result.npz")["xs"]
    box_q, box_xyz = xs[-1, 2:6], xs[-1, 6:9]
    # The box was pushed 0.2 m, to rest against the wall's face (its centre 5 cm before it).
    assert box_xyz[0] == pytest.approx(0.70, abs=5e-3)
    assert abs(box_xyz[1]) < 5e-3 and box_xyz[2] == pytest.approx(0.05, abs=2e-3)
    assert 2 * np.degrees(np.arccos(min(1.0, abs(box_q[0])))) < 2.0  # barely turned
    assert xs[0, 6] == pytest.approx(0.5)
    assert (tmp_path / "cache").is_dir()  # the STL meshes were converted there


def test_the_three_joint_arm_reaches_over_the_table(tmp_path, capsys):
    out = tmp_path / "reach"
    code, stdout, err = run_cli(capsys, "solve", "model", "--spec", str(EXAMPLES / "reach.toml"),
                                "-o", str(out))
    assert code == 0, err
    line = json.loads(stdout.strip().splitlines()[-1])
    assert line["status"] == "converged" and line["max_input_over_limit"] <= 1.0
    xs = np.load(out / "result.npz")["xs"]
    assert np.max(np.abs(xs[-1, 3:])) < 0.1  # the arm has come to rest
    errors = line["final_frame_errors"]
    assert errors["gripper_position"] < 3e-3 and errors["gripper_rotation"] < 1e-2
    # The end effector (URDF frame) ends 6 cm above the table top at x = 0.5 m, pointing down.
    plant = dynamics_from_spec(read_spec(EXAMPLES / "reach.toml")).plant
    context = plant.CreateDefaultContext()
    plant.SetPositionsAndVelocities(context, xs[-1])
    pose = plant.GetFrameByName("end_effector").CalcPoseInWorld(context)
    assert np.allclose(pose.translation(), [0.5, 0.0, 0.36], atol=3e-3)
    assert pose.rotation().matrix()[2, 0] == pytest.approx(-1.0, abs=1e-4)
