"""[[cost.frame]] in the TOML spec: a Kinova reach end to end, keys, errors, summaries."""

import json
import textwrap

import numpy as np
import pytest
from pydrake.math import RollPitchYaw
from test_io_cli import run_cli
from test_model_file import write_spec

from hydroilqr import FrameOrientationTerm, FramePositionTerm, TerminalCostSum
from hydroilqr.cli.common import _solve_result
from hydroilqr.core.errors import InputError
from hydroilqr.models.kinova import KINOVA_URDF
from hydroilqr.tasks.spec import EXAMPLE, dynamics_from_spec, problem_from_spec, read_spec

ARM_START = [0.0, 0.3, 0.0, 1.5, 0.0, 0.8, 0.0]
OFFSET = np.array([0.1, 0.15, -0.1])  # the reach, from where the end effector starts (m)


def toml(values) -> str:
    """A TOML array of numbers."""
    return json.dumps(np.asarray(values, dtype=float).tolist())


def kinova_spec(tmp_path, frame_table: str, horizon: int = 20) -> object:
    spec = tmp_path / "reach.toml"
    x0 = ARM_START + [0.0] * 7
    spec.write_text(textwrap.dedent("""\
        [model]
        files = ["{urdf}"]
        welds = [{{ frame = "base_link" }}]
        time_step = 0.05

        [problem]
        horizon = {horizon}
        x0 = {x0}
        Q = {Q}
        R = 0.01
        Qf = {Q}
        initial_guess = "gravity"

        """).format(urdf=KINOVA_URDF, horizon=horizon, x0=x0, Q=[0.0] * 7 + [0.1] * 7)
        + textwrap.dedent(frame_table))
    return spec


def start_pose(tmp_path):
    """World position and roll-pitch-yaw of the end effector at the start."""
    dynamics = dynamics_from_spec(read_spec(kinova_spec(tmp_path, "")))
    plant = dynamics.plant
    context = plant.CreateDefaultContext()
    plant.SetPositions(context, ARM_START)
    X = plant.GetFrameByName("end_effector_link").CalcPoseInWorld(context)
    return X.translation(), RollPitchYaw(X.rotation()).vector()


REACH = """\
    [[cost.frame]]
    name = "tool"
    frame = "end_effector_link"
    point = [0.0, 0.0, 0.05]
    target = {target}
    weight = 10.0
    terminal_weight = 1000.0
    rotation_target = {rpy}
    terminal_rotation_weight = 10.0
    """


def test_a_spec_reaches_a_point_with_the_arm(tmp_path, capsys):
    """The authored Kinova URDF welded to the world: the tool point 21 cm away in 1 s."""
    position, rpy = start_pose(tmp_path)
    tool = position + RollPitchYaw(rpy).ToRotationMatrix().matrix() @ [0, 0, 0.05]
    spec = kinova_spec(tmp_path, REACH.format(target=toml(tool + OFFSET), rpy=toml(rpy)))
    out = tmp_path / "run"
    code, stdout, _ = run_cli(capsys, "solve", "model", "--spec", str(spec), "-o", str(out))
    assert code == 0
    line = json.loads(stdout.strip().splitlines()[-1])
    errors = line["final_frame_errors"]
    assert line["status"].startswith("converged")
    assert errors["tool_position"] < 5e-3 and errors["tool_rotation"] < 0.05
    _, problem, loaded = _solve_result(out)
    assert isinstance(problem.terminal_cost, TerminalCostSum)
    assert problem.terminal_cost.names == ("terminal_state", "tool_position", "tool_rotation")
    assert problem.running_cost.names == ("state", "input", "tool_position")
    assert problem.running_cost["tool_position"].weight == pytest.approx(0.05 * 10.0)
    saved = loaded.result
    assert problem.cost(saved.xs, saved.us) == pytest.approx(saved.cost, rel=1e-12)
    # Playback follows the tool point: replayed on the planning step, it lands where planned.
    code, stdout, _ = run_cli(capsys, "playback", str(out), "--controller", "ilqr",
                              "--time-step", "0.05")
    assert code == 0
    played = json.loads(stdout.splitlines()[0])
    assert played["final_discrepancy"] < 1e-9
    target = problem.terminal_cost["tool_position"].target
    assert np.linalg.norm(np.array(played["final_position"]) - target) == pytest.approx(
        errors["tool_position"], abs=1e-9)


def test_rotation_targets_are_rpy_or_quaternions_and_targets_may_be_per_knot(tmp_path):
    rpy = [0.3, -0.2, 1.0]
    quaternion = RollPitchYaw(rpy).ToQuaternion().wxyz()
    per_knot = np.linspace([0.3, 0.0, 0.5], [0.4, 0.2, 0.3], 11).tolist()
    table = """\
        [[cost.frame]]
        frame = "end_effector_link"
        target = {target}
        weight = 1.0
        rotation_target = {rotation}
        terminal_rotation_weight = 2.0
        """
    terms = []
    for rotation in (rpy, quaternion):
        frames = table.format(target=toml(per_knot), rotation=toml(rotation))
        spec = kinova_spec(tmp_path, frames, horizon=10)
        problem, _ = problem_from_spec(read_spec(spec))
        terms.append(problem.terminal_cost["end_effector_link_rotation"])
        position = problem.running_cost["end_effector_link_position"]
        assert isinstance(position, FramePositionTerm) and position.knots == 11
    assert all(isinstance(t, FrameOrientationTerm) for t in terms)
    np.testing.assert_allclose(terms[0].target, terms[1].target, atol=1e-15)


@pytest.mark.parametrize(("table", "words"), [
    ('frame = "hand"\ntarget = [0, 0, 0]\nweight = 1.0', ["unknown frame 'hand'", "frames:",
                                                          "end_effector_link", "base_link"]),
    ('frame = "end_effector_link"\ntarget = [0, 0]\nweight = 1.0', ["target", "shape"]),
    ('frame = "end_effector_link"\ntarget = [0, 0, 0]\nweight = -1.0',
     ["weight", "negative"]),
    ('frame = "end_effector_link"\ntarget = [[0, 0, 0], [1, 1, 1]]\nweight = 1.0',
     ["N + 1 = 21", "got 2"]),
    ('frame = "end_effector_link"\nrotation_target = [1, 0, 0, 0, 0]\nrotation_weight = 1.0',
     ["rotation_target", "roll-pitch-yaw", "quaternion"]),
    ('frame = "end_effector_link"\ntarget = [0, 0, 0]', ["neither weight nor terminal_weight"]),
    ('frame = "end_effector_link"\npoint = [0, 0, 0]\nweight = 1.0', ["target or a rotation"]),
    ('frame = "end_effector_link"\ntarget = [0, 0, 0]\nwieght = 1.0', ["unknown key", "wieght"]),
    ('target = [0, 0, 0]\nweight = 1.0', ["needs a frame"]),
    ('frame = "end_effector_link"\nrotation_target = [0, 0, 0, 0]\nrotation_weight = 1.0',
     ["rotation_target", "zero"]),
])
def test_bad_frame_costs_are_one_line_errors(tmp_path, capsys, table, words):
    spec = kinova_spec(tmp_path, "[[cost.frame]]\n" + table + "\n")
    out = tmp_path / "out"
    code, _, err = run_cli(capsys, "solve", "model", "--spec", str(spec), "-o", str(out))
    assert code == 2 and len(err.strip().splitlines()) == 1 and "Traceback" not in err
    for word in words:
        assert word in err
    assert not out.exists()


def test_describe_lists_the_frames(tmp_path, capsys):
    code, stdout, _ = run_cli(capsys, "solve", "model", "--spec", str(kinova_spec(tmp_path, "")),
                              "--describe")
    assert code == 0
    frames = json.loads(stdout)["frames"]
    assert "end_effector_link" in frames and "base_link" in frames
    assert not any(f.endswith("_parent") for f in frames)


def test_two_entries_on_one_frame_need_names(tmp_path):
    entry = '[[cost.frame]]\nframe = "end_effector_link"\ntarget = [0, 0, 0]\nweight = 1.0\n'
    with pytest.raises(InputError, match="two cost terms are named 'end_effector_link_position'"):
        problem_from_spec(read_spec(kinova_spec(tmp_path, entry + entry)))
    named = entry + entry.replace("weight", 'name = "second"\nweight')
    problem, _ = problem_from_spec(read_spec(kinova_spec(tmp_path, named)))
    assert problem.running_cost.names[-2:] == ("end_effector_link_position", "second_position")


def test_final_state_error_counts_only_what_the_terminal_cost_weights(tmp_path):
    spec = write_spec(tmp_path, target=-0.6)
    spec.write_text(spec.read_text().replace("Qf = [100.0, 1.0]", "Qf = [100.0, 0.0]"))
    problem, us0 = problem_from_spec(read_spec(spec))
    xs = np.zeros((problem.horizon + 1, 2))
    xs[-1] = [-0.5, 3.0]  # 0.1 rad short, moving fast: the velocity is not the terminal cost's
    summary = EXAMPLE.summarize(problem, xs, us0)
    assert summary["final_state_error"] == pytest.approx(0.1)
    assert "final_frame_errors" not in summary
