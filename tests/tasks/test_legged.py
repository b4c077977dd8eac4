"""Vendor quadrupeds as shipped (example-robot-data's Go1 and Solo12) from the specs in
examples/legged: loading, contact selection, static balance, a short stand, a short mpc run and
the --describe estimate. Short horizons keep them to seconds each."""

import json
import re
import sys
from importlib import metadata
from pathlib import Path

import numpy as np
import pytest
from test_io_cli import run_cli

from hydroilqr.core.errors import InputError
from hydroilqr.ilqr.options import SolverOptions
from hydroilqr.ilqr.solver import ILQR
from hydroilqr.model.statics import gravity_compensation_input, static_balance_input
from hydroilqr.tasks.spec import dynamics_from_spec, problem_from_spec, read_spec
from hydroilqr.tasks.spec.estimate import contact_pair_costs
from hydroilqr.tasks.spec.mpc import SpecWindows
from hydroilqr.tasks.spec.problem import check_start

try:
    ERD = Path(metadata.distribution("example-robot-data").locate_file(
        "cmeel.prefix/share/example-robot-data"))
except metadata.PackageNotFoundError:  # the dev extra installs it
    ERD = None
pytestmark = pytest.mark.skipif(ERD is None, reason="pip install example-robot-data")

EXAMPLES = Path(__file__).resolve().parents[2] / "examples" / "legged"


def edited(tmp_path, name, changes: dict[str, str]) -> Path:
    """A copy of an example spec with ``key = value`` lines replaced (paths stay valid: the
    example names its files through package:// URLs)."""
    text = (EXAMPLES / name).read_text()
    for key, value in changes.items():
        text, n = re.subn(rf"^{re.escape(key)} = .*$", f"{key} = {value}", text, flags=re.M)
        assert n == 1, key
    path = tmp_path / name
    path.write_text(text)
    return path


def test_go1_as_shipped_builds_without_pycollada(monkeypatch):
    # Its visual meshes are DAE; every collision shape is a primitive.
    monkeypatch.setitem(sys.modules, "collada", None)
    dynamics = dynamics_from_spec(read_spec(EXAMPLES / "go1_stand.toml"))
    plant = dynamics.plant
    assert dynamics.nu == 12 and dynamics.u_upper.tolist() == [23.7, 23.7, 35.55] * 4
    assert plant.GetVisualGeometriesForBody(plant.GetBodyByName("trunk"))  # its DAE, kept
    inspector = dynamics.scene_graph.model_inspector()
    pairs = {tuple(sorted(plant.GetBodyFromFrameId(inspector.GetFrameId(g)).name()
                          for g in pair)) for pair in inspector.GetCollisionCandidates()}
    # Contact selection: the four feet against the ground, nothing else.
    assert pairs == {(foot, "world") for foot in ("FL_foot", "FR_foot", "RL_foot", "RR_foot")}


def test_go1_static_balance_loads_the_feet():
    problem, us0 = problem_from_spec(read_spec(EXAMPLES / "go1_stand.toml"), horizon=5)
    plant, x0 = problem.dynamics.plant, problem.x0
    u = static_balance_input(problem.dynamics, x0)
    assert np.array_equal(us0[0], u)
    # Each foot is under its hip, so a quarter of the weight acts on the calf at the knee's
    # horizontal distance from the foot, 0.213 sin(0.8) m.
    weight = plant.CalcTotalMass(plant.CreateDefaultContext()) * 9.81
    calf = u[2::3]
    assert np.allclose(calf, weight / 4 * 0.213 * np.sin(0.8), rtol=0.1)
    # Gravity compensation alone leaves the feet unloaded (the issue's -0.2 N m).
    assert np.all(np.abs(gravity_compensation_input(plant, x0)[2::3]) < 0.5)


def test_go1_holds_its_standing_posture():
    problem, us0 = problem_from_spec(read_spec(EXAMPLES / "go1_stand.toml"), horizon=10)
    dynamics, x0 = problem.dynamics, problem.x0
    # Without torques the legs fold: the base drops more than 2 cm in 0.1 s.
    fallen = dynamics.rollout(x0, np.zeros_like(us0))
    assert x0[6] - fallen[:, 6].min() > 0.02
    with ILQR(SolverOptions(max_iterations=4)) as solver:
        result = solver.solve(problem, us0)
    xs = result.xs
    assert np.max(np.abs(xs[:, 6] - x0[6])) < 0.02  # base height within 2 cm
    assert np.max(np.abs(xs[:, 7:19] - x0[7:19])) < 0.1  # every joint within 0.1 rad


SOLO_AS_SHIPPED = """
[model]
files = ["package://example-robot-data/robots/solo_description/robots/solo12.urdf"]
srdf = ["package://example-robot-data/robots/solo_description/srdf/solo.srdf"]
package_paths = {{ example-robot-data = "{erd}" }}
time_step = 0.01
ground = {{ shape = "box" }}
[[model.actuators]]
joint = "*"
effort = 2.7
[contact]
compliance = "compliant"
[problem]
x0 = [1, 0, 0, 0, 0, 0, 0.238, 0, 0.8, -1.6, 0, 0.8, -1.6, 0, -0.8, 1.6, 0, -0.8, 1.6,
      0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0]
Q = 1
Qf = 1
"""


def test_solo12_as_shipped_names_its_overlaps_and_its_dearest_pairs(tmp_path):
    spec = tmp_path / "solo.toml"
    # The package folder as a plain directory: its package.xml says example_robot_descriptions.
    spec.write_text(SOLO_AS_SHIPPED.format(erd=ERD))
    spec = read_spec(spec)
    dynamics = dynamics_from_spec(spec)
    x0 = np.array(spec["problem"]["x0"], dtype=float)
    with pytest.raises(InputError) as err:
        check_start(dynamics, x0)  # what problem_from_spec runs first
    text = str(err.value)
    match = re.search(r"bodies '(\w+)' and '(\w+)' overlap by ([\d.]+) mm at x0", text)
    assert match and {match[1], match[2]} & {"base_link"} and 3.0 <= float(match[3]) <= 5.0
    assert "[[contact.exclude]]" in text and "contact = false" in text
    rows = contact_pair_costs(dynamics, x0, np.zeros(dynamics.nu))
    first = rows[0]
    assert first["kinds"] == ["compliant", "compliant"] and first["shapes"] == ["mesh", "mesh"]
    assert first["faces_at_x0"] > 100  # about 160 µs each in autodiff
    assert "[[contact.exclude]]" in first["cheaper"] and 'shape = "sphere"' in first["cheaper"]


def test_solo12_describe_estimates_the_iteration(capsys):
    code, out, _ = run_cli(capsys, "solve", "model", "--spec",
                           str(EXAMPLES / "solo12_stand.toml"), "--describe", "--workers", "2")
    assert code == 0
    estimate = json.loads(out)["cost_estimate"]
    jac = estimate["jacobian_seconds_per_knot"]
    assert jac > 0 and estimate["horizon"] == 50 and estimate["workers"] == 2
    assert estimate["estimated_seconds_per_iteration"] == pytest.approx(50 * jac / 2, rel=1e-2)
    pairs = estimate["dearest_contact_pairs"]
    assert len(pairs) == 4 and all(p["bodies"][1] == "world" and p["faces_at_x0"] > 0
                                   for p in pairs)  # feet only, each touching the ground


def test_solo12_walks_a_few_resolves_in_mpc_model(tmp_path, capsys):
    spec = edited(tmp_path, "solo12_walk.toml", {"window": "10", "resolves": "3",
                                                 "iterations": "2"})
    windows = SpecWindows(read_spec(spec))
    # The nominal base advances at the ramped target speed: 0.3 (t - ramp / 2) after the ramp.
    k = 100
    x = windows.nominal(k)
    nq = windows.dynamics.state_space.nq
    assert x[4] == pytest.approx(windows.x0[4] + 0.3 * (k * 0.005 - 0.2))
    assert x[nq + 3] == pytest.approx(0.3)
    names = [t.name for t in windows.window_problem(0, windows.x0).running_cost.terms]
    assert [n for n in names if n.endswith("_gait_prior")] == [
        f"{f}_gait_prior" for f in ("FL_FOOT", "FR_FOOT", "HL_FOOT", "HR_FOOT")]
    out = tmp_path / "run"
    code, stdout, err = run_cli(capsys, "mpc", "model", "--spec", str(spec), "-o", str(out),
                                "--no-progress", "--workers", "1")
    assert code == 0, err
    line = json.loads(stdout.strip().splitlines()[-1])
    assert line["resolves"] == 3 and line["v_des"] == 0.3 and line["upright"]
    meta = json.loads((out / "mpc.json").read_text())
    assert meta["config"]["window"] == 10 and meta["config"]["max_iterations"] == 2
    assert set(meta["summary"]["duty_factor"]) == {"FL_FOOT", "FR_FOOT", "HL_FOOT", "HR_FOOT"}
    assert (out / "gait.png").is_file() and (out / "velocity.png").is_file()


def test_a_vendor_dae_keeps_its_colours_when_converted(tmp_path):
    pytest.importorskip("collada")
    from hydroilqr.model.meshes import convert_visual

    trimesh = pytest.importorskip("trimesh")
    dae = ERD / "robots/panda_description/meshes/visual/link0.dae"  # Z_UP, metres
    gltf = convert_visual(dae, tmp_path)
    colours = {tuple(m["pbrMetallicRoughness"]["baseColorFactor"])
               for m in json.loads(gltf.read_text())["materials"]}
    assert len(colours) >= 2  # not the whole link in one colour
    # glTF is y up (Drake turns it to z up when loading): the link keeps its place and pose.
    raw = trimesh.load(dae, force="scene").bounds
    x, y, z = trimesh.load(gltf, force="scene").bounds.T
    np.testing.assert_allclose(np.sort(np.column_stack([x, -z, y]), axis=0), raw, atol=1e-6)
