"""Hostile values in a TOML spec (issue 24): each is a one-line error naming the key, exit 2,
nothing written; never an internal error, a Drake abort or a silently converted value."""

import textwrap

import pytest
from test_io_cli import run_cli
from test_model_file import BARE_ACTUATED, write_bare, write_spec

from hydroilqr.core.errors import InputError

FRAME_ENTRY = """
[[cost.frame]]
frame = "arm"
target = {target}
terminal_weight = 1.0
"""


def run_spec(capsys, tmp_path, spec):
    out = tmp_path / "out"
    code, _, err = run_cli(capsys, "solve", "model", "--spec", str(spec), "--max-iterations",
                           "1", "--workers", "1", "-o", str(out))
    return code, err, out


def assert_refused(capsys, tmp_path, spec, words):
    code, err, out = run_spec(capsys, tmp_path, spec)
    assert code == 2, err
    assert len(err.strip().splitlines()) == 1 and "Traceback" not in err, err
    assert err.startswith("hydroilqr: error:"), err
    for word in words:
        assert word in err, err
    assert not out.exists()


def replaced(spec, old, new):
    text = spec.read_text()
    assert old in text
    spec.write_text(text.replace(old, new))
    return spec


# Item 4: strings and booleans inside numeric arrays were read as their values (True as 1.0,
# "0.01" as 0.01) and the run exited 0.
@pytest.mark.parametrize(("old", "new", "words"), [
    ("x0 = [0.0, 0.0]", "x0 = [true, 0.0]", ["x0", "True"]),
    ("R = 0.001", 'R = "0.01"', ["R", "'0.01'"]),
    ("Q = [1.0, 0.01]", "Q = [1.0, false]", ["Q", "False"]),
    ("Qf = [100.0, 1.0]", 'Qf = [100.0, "1"]', ["Qf", "'1'"]),
    ("x_nom = [-0.6, 0.0]", 'x_nom = ["-0.6", 0.0]', ["x_nom"]),
    ('initial_guess = "gravity"', "initial_guess = [true]", ["initial_guess", "True"]),
    ('initial_guess = "gravity"', 'u_nom = ["1"]', ["u_nom"]),
    ('welds = [{ frame = "base" }]', 'welds = [{ frame = "base", xyz = ["0", 0, 0] }]',
     ["weld xyz"]),
    ("time_step = 0.01", "time_step = 0.01\ngravity = [0, true, -9.81]", ["gravity"]),
])
def test_strings_and_booleans_in_numeric_arrays_are_refused(tmp_path, capsys, old, new, words):
    assert_refused(capsys, tmp_path, replaced(write_spec(tmp_path), old, new), words)


@pytest.mark.parametrize("target", ['["0.4", 0.0, 0.3]', "[0.4, true, 0.3]",
                                    '[[0.4, 0.0, 0.3], [0.4, 0.0, "x"]]'])
def test_a_frame_target_must_be_numbers(tmp_path, capsys, target):
    spec = write_spec(tmp_path, extra="")
    spec.write_text(spec.read_text() + FRAME_ENTRY.format(target=target))
    assert_refused(capsys, tmp_path, spec, ["[[cost.frame]] arm", "target"])


def test_a_body_size_must_be_numbers(tmp_path, capsys):
    rest = textwrap.dedent("""\
        [[model.bodies]]
        name = "box"
        shape = "box"
        size = ["0.4", 0.6, 0.3]
        [contact]
        compliance = "rigid"
        """)
    assert_refused(capsys, tmp_path, write_bare(tmp_path, rest=rest), ["size", "'0.4'"])


def test_real_array_refuses_what_numpy_would_convert():
    from hydroilqr.core.errors import real_array

    assert real_array("a", [1, 2.5]).tolist() == [1.0, 2.5]
    for bad, word in ((True, "True"), ("1", "'1'"), ([1.0, None], "None"),
                      ([[1.0], ["2"]], "'2'"), (["a", 1], "'a'")):
        with pytest.raises(InputError, match=f"a must be numeric, got {word}"):
            real_array("a", bad)
    import numpy as np

    with pytest.raises(InputError, match="array of bool"):
        real_array("a", np.array([True, False]))
    with pytest.raises(InputError, match="nested more than"):
        real_array("a", [[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[1.0]]]]]]]]]]]]]]]]]]]]]]]]]]]]]]]]])
    with pytest.raises(InputError, match="regular array"):
        real_array("a", [[1.0], [1.0, 2.0]])


# Item 3 (part): a TOML array nested 5000 deep was a RecursionError inside tomllib.
def test_deeply_nested_toml_is_an_input_error(tmp_path, capsys):
    deep = "[" * 5000 + "1" + "]" * 5000
    spec = replaced(write_spec(tmp_path), "x0 = [0.0, 0.0]", f"x0 = {deep}")
    assert_refused(capsys, tmp_path, spec, ["nested too deeply"])
    middle = "[" * 40 + "0.0" + "]" * 40
    spec = replaced(write_spec(tmp_path), "x0 = [0.0, 0.0]", f"x0 = {middle}")
    assert_refused(capsys, tmp_path, spec, ["x0", "nested more than"])


# Item 10 (part): a spec that is a directory said "not found".
def test_a_spec_that_is_a_directory_says_so(tmp_path, capsys):
    (tmp_path / "spec.toml").mkdir()
    assert_refused(capsys, tmp_path, tmp_path / "spec.toml", ["is a directory"])


# Item 3: user input that was an "internal error" (exit 1).
def test_a_model_file_that_is_not_utf8_is_refused(tmp_path, capsys):
    spec = write_spec(tmp_path)
    (tmp_path / "arm.urdf").write_bytes(bytes(range(256)) * 3)
    assert_refused(capsys, tmp_path, spec, ["arm.urdf", "not UTF-8"])
    latin = '<?xml version="1.0" encoding="latin-1"?><robot name="\xe9"><link name="a"/></robot>'
    (tmp_path / "arm.urdf").write_bytes(latin.encode("latin-1"))
    assert_refused(capsys, tmp_path, spec, ["arm.urdf", "not UTF-8"])


def test_a_weld_that_closes_a_loop_is_refused(tmp_path, capsys):
    spec = replaced(write_spec(tmp_path), 'welds = [{ frame = "base" }]',
                    'welds = [{ frame = "base" }, { frame = "arm" }]')
    assert_refused(capsys, tmp_path, spec, ["weld frame 'arm'", "loop", "'shoulder'"])


@pytest.mark.parametrize("horizon", ["1000000000000", "1e12"])
def test_a_horizon_that_cannot_fit_says_its_size(tmp_path, capsys, horizon):
    spec = replaced(write_spec(tmp_path), "horizon = 30", f"horizon = {horizon}")
    assert_refused(capsys, tmp_path, spec, ["horizon 1000000000000 needs about", "TB",
                                            "memory"])


# Item 13 (part): a weld of a frame the file welds already gave Drake's raw AddJoint() error.
def test_a_weld_the_file_already_makes_names_its_joint(tmp_path, capsys):
    spec = write_spec(tmp_path)
    urdf = tmp_path / "arm.urdf"
    urdf.write_text(urdf.read_text().replace(
        '<link name="base"/>', '<link name="world"/><link name="base"/><joint name="world_joint" '
        'type="fixed"><parent link="world"/><child link="base"/></joint>'))
    assert_refused(capsys, tmp_path, spec, ["weld frame 'base'", "already joins",
                                            "'world_joint'", "[model] welds"])


# Item 1: huge friction aborted inside Drake (sap_hunt_crossley_constraint.cc, friction >= 0.0
# failed: 2 a b / (a + b) overflows), exit 1 with no "hydroilqr:" prefix.
@pytest.mark.parametrize(("ground", "words"), [
    ("mu_static = 1e308, mu_dynamic = 1e308", ["[model] ground mu_dynamic", "at most 100"]),
    ("modulus = 1e300", ["[model] ground modulus", "at most 1e+15 Pa"]),
    ("dissipation = 1e300", ["[model] ground dissipation", "at most 10000 s/m"]),
])
def test_huge_ground_material_numbers_are_refused(tmp_path, capsys, ground, words):
    spec = replaced(write_spec(tmp_path), 'ground = { shape = "halfspace", modulus = 1e6, '
                    'dissipation = 1.0 }', f'ground = {{ shape = "halfspace", {ground} }}')
    assert_refused(capsys, tmp_path, spec, words)


@pytest.mark.parametrize("material", ["mu_static = 1e308\nmu_dynamic = 1e308",
                                      "modulus = 1e300", "resolution_hint = 1e300"])
def test_huge_contact_material_numbers_are_refused(tmp_path, capsys, material):
    rest = f"[contact]\ncompliance = 'compliant'\n{material}\n"
    assert_refused(capsys, tmp_path, write_bare(tmp_path, rest=rest), ["at most"])


# Item 9 (part): terminal_weight = 1e300 gave numpy overflow warnings; weights are capped as Q.
@pytest.mark.parametrize("key", ["weight", "terminal_weight"])
def test_frame_weights_are_capped_as_q_is(tmp_path, capsys, key):
    spec = write_spec(tmp_path)
    spec.write_text(spec.read_text() + "\n[[cost.frame]]\nframe = \"arm\"\ntarget = [0.5, 0, 0.3]"
                    f"\n{key} = 1e300\n")
    assert_refused(capsys, tmp_path, spec, ["[[cost.frame]] arm", key, "at most 1e+150"])


def test_a_cost_of_zero_plots_without_a_warning(tmp_path, capsys):
    spec = write_spec(tmp_path)
    for old, new in (("Q = [1.0, 0.01]", "Q = [0.0, 0.0]"), ("Qf = [100.0, 1.0]", "Qf = [0, 0]"),
                     ("R = 0.001", "R = 0.0")):
        replaced(spec, old, new)
    code, err, out = run_spec(capsys, tmp_path, spec)
    assert code == 0 and (out / "convergence.png").is_file()
    assert all(line.startswith("hydroilqr: ") for line in err.strip().splitlines()), err
    import warnings

    from hydroilqr.storage.results import load_result
    from hydroilqr.viz.plots import convergence_png

    result = load_result(out).result
    assert result.cost == 0.0
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        assert convergence_png({"default": result}).startswith(b"\x89PNG")
    assert [str(w.message) for w in caught] == []


# Item 10: misleading messages.
BARE_NO_GROUND = BARE_ACTUATED.replace('ground = { shape = "halfspace" }\n', "")
FREE_BOX = """[[model.bodies]]
name = "b"
shape = "box"
size = {size}
xyz = [0.5, 0, 0.3]
{more}
"""


def test_a_joint_actuated_twice_by_the_spec_says_so(tmp_path, capsys):
    rest = "[[model.actuators]]\njoint = 'shoulder'\n[contact]\ncompliance = 'rigid'\n"
    assert_refused(capsys, tmp_path, write_bare(tmp_path, rest=rest),
                   ["joint 'shoulder' is actuated twice"])


def test_a_missing_mesh_in_a_declared_package_is_not_a_missing_package(tmp_path, capsys):
    spec = write_bare(tmp_path)
    urdf = tmp_path / "arm_description" / "arm.urdf"
    urdf.write_text(urdf.read_text().replace("knob.obj", "missing.stl"))
    code, err, _ = run_spec(capsys, tmp_path, spec)
    assert code == 2 and "mesh file not found" in err and "missing.stl" in err, err
    assert "add package" not in err and "package_paths" not in err


def test_a_corrupt_stl_is_not_a_missing_module(tmp_path, capsys):
    spec = write_bare(tmp_path)
    urdf = tmp_path / "arm_description" / "arm.urdf"
    urdf.write_text(urdf.read_text().replace("knob.obj", "knob.stl"))
    (tmp_path / "arm_description" / "knob.stl").write_bytes(b"solid x \x00\xff\xfe" * 30)
    code, err, _ = run_spec(capsys, tmp_path, spec)
    assert code == 2 and "knob.stl" in err and len(err.strip().splitlines()) == 1, err
    assert "No module named" not in err and "charset_normalizer" not in err


def test_a_huge_time_step_names_the_time_step(tmp_path, capsys):
    spec = replaced(write_spec(tmp_path), "time_step = 0.01", "time_step = 1e300")
    code, err, _ = run_spec(capsys, tmp_path, spec)
    assert code == 2 and "time_step must be at most 1 s" in err and "Q entries" not in err


def test_two_rigid_geometries_in_contact_are_named(tmp_path, capsys):
    rest = FREE_BOX.format(size="[0.1, 0.1, 0.1]", more="") + "[contact]\ncompliance = 'rigid'\n"
    spec = write_bare(tmp_path, model=BARE_NO_GROUND, rest=rest)
    code, err, _ = run_spec(capsys, tmp_path, spec)
    assert code == 2 and len(err.strip().splitlines()) == 1, err
    # Found when the system is built, named by body with the spec keys that fix it.
    for word in ("bodies 'arm' and 'b'", "both rigid", "compliance = \"compliant\"",
                 "[[contact.exclude]]"):
        assert word in err, err
    assert "with id" not in err and "fallback" not in err and not err.strip().endswith("...")


def test_a_body_size_prints_as_numbers_and_names_the_body(tmp_path, capsys):
    for size, words in (("[0, 1, 1]", ["[[model.bodies]] 'b'", "got [0.0, 1.0, 1.0]"]),
                        ("[1e300, 1, 1]", ["[[model.bodies]] 'b'", "at most 1000 m"])):
        rest = FREE_BOX.format(size=size, more="mass = 1.0") + "[contact]\ncompliance = 'rigid'\n"
        code, err, _ = run_spec(capsys, tmp_path, write_bare(tmp_path, rest=rest))
        assert code == 2 and "np.float64" not in err and "inertia" not in err.lower(), err
        for word in words:
            assert word in err, err


def test_a_bad_mesh_cache_says_it_is_the_cache(tmp_path, capsys, monkeypatch):
    monkeypatch.setenv("HYDROILQR_CACHE", str(tmp_path / "cache-file"))
    (tmp_path / "cache-file").write_text("a file, not a directory")
    spec = write_bare(tmp_path)
    urdf = tmp_path / "arm_description" / "arm.urdf"
    urdf.write_text(urdf.read_text().replace("knob.obj", "knob.stl"))
    import trimesh

    trimesh.creation.box((0.04, 0.04, 0.04)).export(tmp_path / "arm_description" / "knob.stl")
    code, err, _ = run_spec(capsys, tmp_path, spec)
    assert code == 2 and "HYDROILQR_CACHE" in err and "cache" in err, err


def test_seek_contact_with_a_pair_without_a_distance_says_why(tmp_path, capsys):
    rest = FREE_BOX.format(size="[0.1, 0.1, 0.1]", more="mass = 1.0").replace(
        "[0.5, 0, 0.3]", "[0.2, 0, 0.05]") + "[contact]\ncompliance = 'rigid'\n" + (
        "[[contact.bodies]]\nbody = 'arm'\ncompliance = 'compliant'\n")
    spec = write_bare(tmp_path, rest=rest)
    replaced(spec, "x0 = [0.0, 0.0]", "x0 = [0, 0, 1, 0, 0, 0, 0.2, 0, 0.05, 0, 0, 0, 0, 0, 0]")
    replaced(replaced(spec, "Q = [1.0, 0.01]", "Q = 1.0"), "Qf = [100.0, 1.0]", "Qf = 1.0")
    # The box rests on the ground only at its edge: no static balance to start from.
    replaced(spec, 'initial_guess = "gravity"', 'initial_guess = "zero"')
    code, _, err = run_cli(capsys, "solve", "model", "--spec", str(spec), "--seek-contact",
                           "b,world", "-o", str(tmp_path / "out"))
    assert code == 2 and len(err.strip().splitlines()) == 1, err
    # The half space's box twin (world/ground_box) pairs with compliant geometry only.
    assert "no signed distance for b-world/ground" in err, err
    assert "pairs that have one: arm-b" in err, err
    assert "bodies with geometry" not in err


# Item 13: names that said something else.
def test_the_solve_line_names_solve_time_as_result_json_does(tmp_path, capsys):
    import json

    spec = write_spec(tmp_path)
    code, stdout, err = run_cli(capsys, "solve", "model", "--spec", str(spec),
                                "--max-iterations", "1", "--workers", "1", "-o",
                                str(tmp_path / "out"))
    assert code == 0, err
    line = json.loads(stdout.strip().splitlines()[-1])
    saved = json.loads((tmp_path / "out" / "result.json").read_text())
    assert "solve_time_s" not in line
    assert line["solve_time"] == pytest.approx(saved["solve_time"], abs=1e-3)


def test_every_summary_key_of_a_spec_run_is_documented(tmp_path):
    from pathlib import Path

    from hydroilqr.tasks.spec import EXAMPLE, problem_from_spec, read_spec

    spec = write_spec(tmp_path)
    spec.write_text(spec.read_text() + FRAME_ENTRY.format(target="[0.5, 0.0, 0.3]"))
    problem, us = problem_from_spec(read_spec(spec))
    summary = EXAMPLE.summarize(problem, problem.dynamics.rollout(problem.x0, us), us)
    docs = (Path(__file__).resolve().parents[2] / "docs" / "own_robot.md").read_text()
    section = " ".join(docs.split("### The summary", 1)[1].split("\n## ", 1)[0].split())
    assert set(summary) == {"final_state_error", "final_frame_errors", "max_input_over_limit"}
    for key in summary:
        assert f"`{key}`" in section, key
    assert "|u| / effort limit" in section  # a ratio, not an excess


def test_drake_messages_name_the_users_file_not_the_converted_copy(tmp_path, capsys):
    import trimesh

    spec = write_bare(tmp_path)
    urdf = tmp_path / "arm_description" / "arm.urdf"
    urdf.write_text(urdf.read_text().replace("knob.obj", "knob.stl").replace(
        "<limit ", '<calibration rising="0"/><limit '))
    trimesh.creation.box((0.04, 0.04, 0.04)).export(tmp_path / "arm_description" / "knob.stl")
    _, err, _ = run_spec(capsys, tmp_path, spec)
    warned = [line for line in err.splitlines() if "calibration" in line]
    assert warned and all(line.startswith("hydroilqr: warning: drake: ") and str(urdf) in line
                          and ".cache" not in line for line in warned), err
    urdf.write_text(urdf.read_text().replace("<limit ", '<mimic joint="nope"/><limit '))
    code, err, _ = run_spec(capsys, tmp_path, spec)
    assert code == 2 and f"{urdf}:" in err and "hydroilqr/meshes" not in err, err
