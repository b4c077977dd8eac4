"""Hostile command lines (issue 24): one-line errors with exit status 2 and nothing written,
and flags that must do what they say."""

import pytest
from test_io_cli import run_cli

from hydroilqr.cli.app import build_parser, main
from hydroilqr.core.errors import InputError


def assert_refused(capsys, argv, words, out=None):
    code, _, err = run_cli(capsys, *argv)
    assert code == 2, err
    assert len(err.strip().splitlines()) == 1 and "Traceback" not in err, err
    assert "internal error" not in err, err
    for word in words:
        assert word in err, err
    if out is not None:
        assert not out.exists()


# Item 3: an internal error (exit 1) for each of these.
@pytest.mark.parametrize(("argv", "words"), [
    (["mpc", "mini-cheetah", "--window", "-5", "--resolves", "1"], ["window", "-5"]),
    (["solve", "mini-cheetah", "--window", "0"], ["window", "0"]),
    (["solve", "cart-pole-wall", "--horizon", "1000000000000"],
     ["horizon 1000000000000 needs about", "memory"]),
    (["solve", "mini-cheetah", "--window", "1000000000000"],
     ["window 1000000000000 needs about", "memory"]),
    (["benchmark", "--suite", "robustness", "--quick", "--holdout-seed", "-1"],
     ["--holdout-seed", "-1"]),
])
def test_user_input_is_never_an_internal_error(tmp_path, capsys, argv, words):
    out = tmp_path / "out"
    assert_refused(capsys, [*argv, "-o", str(out)], words, out)


# Item 5: `solve mini-cheetah --window N` kept the default 40 steps.
def test_solve_mini_cheetah_takes_its_window():
    from hydroilqr.tasks.mini_cheetah import EXAMPLE

    args = build_parser().parse_args(["solve", "mini-cheetah", "--window", "6"])
    problem, us0 = EXAMPLE.build(args)
    assert problem.horizon == 6 and us0.shape == (6, problem.nu)
    assert problem.metadata["params"]["window"] == 6
    assert EXAMPLE.rebuild(problem.metadata["params"]).horizon == 6  # what a reload rebuilds
    args = build_parser().parse_args(["solve", "mini-cheetah", "--window", "-5"])
    with pytest.raises(InputError, match="window must be a positive integer, got -5"):
        EXAMPLE.build(args)


# Item 1: `--friction 1e308,1e308` aborted inside Drake (exit 1, no "hydroilqr:" prefix).
@pytest.mark.parametrize(("argv", "words"), [
    (["solve", "mini-cheetah", "--window", "2", "--friction", "1e308,1e308"],
     ["--friction", "[0, 100]"]),
    (["solve", "mini-cheetah", "--window", "2", "--body-modulus", "1e300"],
     ["body modulus", "at most 1e+15 Pa"]),
    (["solve", "cart-pole-wall", "--modulus", "1e300"], ["modulus", "at most 1e+15 Pa"]),
])
def test_material_numbers_are_bounded(tmp_path, capsys, argv, words):
    out = tmp_path / "out"
    assert_refused(capsys, [*argv, "-o", str(out)], words, out)


def test_the_library_bounds_material_numbers_too():
    from hydroilqr.model.contact import MATERIAL_LIMITS, ContactProperties
    from hydroilqr.tasks.mini_cheetah.task import MiniCheetahBuilder

    for key, limit in MATERIAL_LIMITS.items():
        values = {"mu_static": limit} if key == "mu_dynamic" else {}
        ContactProperties(**{**values, key: limit})  # the limit itself is allowed
        with pytest.raises(InputError, match=f"{key} must be a number .* at most"):
            ContactProperties(**{**values, key: 2 * limit})
    with pytest.raises(InputError, match="ground mu_dynamic"):
        MiniCheetahBuilder(mu_static=1e308, mu_dynamic=1e308)
    with pytest.raises(InputError, match="robot friction"):
        MiniCheetahBuilder(robot_friction=(1e308, 1e308))


# Item 2: `--option workers=N` bypassed the 4-per-core cap of --workers, and under `benchmark
# --suite` it was accepted and ignored (the suite's solvers run on --workers).
def test_option_workers_has_the_cap_of_workers(tmp_path, capsys):
    from hydroilqr.cli.parser import MAX_WORKERS

    for value in (MAX_WORKERS + 1, 1000):
        out = tmp_path / "out"
        assert_refused(capsys, ["solve", "cart-pole-wall", "--option", f"workers={value}",
                                "-o", str(out)], [f"workers={value}", "4 per core"], out)
    assert_refused(capsys, ["benchmark", "--suite", "robustness", "--quick", "--option",
                            "workers=2", "-o", str(tmp_path / "b")], ["--option workers",
                                                                       "--workers"])


# Item 7: `--cases ''` (or ',') ran the whole suite.
@pytest.mark.parametrize("suite", [["--suite", "robustness", "--quick"], []])
@pytest.mark.parametrize("cases", ["", ",", " , "])
def test_cases_that_name_nothing_are_refused(tmp_path, capsys, suite, cases):
    out = tmp_path / "out"
    assert_refused(capsys, ["benchmark", *suite, "--cases", cases, "-o", str(out)],
                   ["--cases", "names no case"], out)


# Item 10 (part): held-out names were listed as cart-pole-NN (they are cart-pole-s5-NN), and
# `--quick --cases 'kinova-*'` said nothing matches while listing kinova-*.
def test_a_glob_that_matches_nothing_lists_the_names_it_could_match():
    from hydroilqr.tasks.robustness import select_cases

    with pytest.raises(InputError) as info:
        select_cases(["nothing-*"], holdout_seed=5)
    assert "cart-pole-s5-00..cart-pole-s5-17 (18)" in str(info.value)
    assert "cart-pole-NN" not in str(info.value)
    with pytest.raises(InputError) as info:
        select_cases(["kinova-*"], quick=True)
    assert "kinova" not in str(info.value).split(";")[1]  # not among the --quick cases
    assert "--quick cases here: cart-pole-00, pusher-ahead-y+0.00" in str(info.value)


@pytest.fixture(scope="module")
def cart_pole_result(tmp_path_factory):
    """A saved 30-step cart-pole plan (31 knots)."""
    out = tmp_path_factory.mktemp("view") / "cp"
    assert main(["solve", "cart-pole-wall", "--horizon", "30", "--max-iterations", "1",
                 "--workers", "1", "-o", str(out)]) == 0
    return out


def _files(directory):
    return sorted(p.name for p in directory.iterdir())


# Item 8: `view --filmstrip K` was unbounded (K = 300 on 11 knots: a 144000 px wide PNG).
@pytest.mark.parametrize(("flags", "words"), [
    (["--filmstrip", "300"], ["--filmstrip 300", "only 31 knots"]),
    (["--filmstrip", "100000"], ["--filmstrip 100000", "only 31 knots"]),
    (["--filmstrip", "25"], ["--filmstrip 25", "at most 24"]),
    (["--filmstrip", "2", "--snapshots", ",".join(map(str, range(25)))],
     ["--snapshots 25", "at most 24"]),
])
def test_a_filmstrip_is_bounded_by_the_knots_and_the_image(cart_pole_result, capsys, flags,
                                                             words):
    before = _files(cart_pole_result)
    assert_refused(capsys, ["view", str(cart_pole_result), *flags], words)
    assert _files(cart_pole_result) == before


def test_mpc_filmstrip_is_bounded_before_the_run(tmp_path, capsys):
    out = tmp_path / "mpc"
    assert_refused(capsys, ["mpc", "mini-cheetah", "--window", "2", "--resolves", "1",
                            "--shift", "1", "--filmstrip", "3", "-o", str(out)],
                   ["--filmstrip 3", "only 2 knots"], out)


# Item 11: `view --html P --video P` exited 0 and the GIF overwrote the HTML.
def test_two_outputs_on_one_path_are_refused(cart_pole_result, tmp_path, capsys):
    same = tmp_path / "same.gif"
    before = _files(cart_pole_result)
    assert_refused(capsys, ["view", str(cart_pole_result), "--html", str(same), "--video",
                            str(same)], ["--video", "--html", "different files"])
    assert not same.exists()
    assert_refused(capsys, ["view", str(cart_pole_result), "--html",
                            str(cart_pole_result / "snapshot_0003.png"), "--snapshots", "3"],
                   ["--snapshots knot 3", "--html"])
    assert_refused(capsys, ["view", str(cart_pole_result), "--filmstrip", "2", "--html",
                            str(cart_pole_result / "filmstrip.png")], ["--filmstrip", "--html"])
    # A file of the result itself (in result.json's list) would break it.
    assert_refused(capsys, ["view", str(cart_pole_result), "--html",
                            str(cart_pole_result / "convergence.png")], ["the result itself"])
    assert _files(cart_pole_result) == before


# Item 9: numpy RuntimeWarnings for huge finite inputs, a matplotlib warning for a cost of 0,
# a path with a newline: none was one line. Huge inputs are now bounded (weights capped as Q is).
@pytest.mark.parametrize(("argv", "words"), [
    (["solve", "mini-cheetah", "--window", "2", "--swing-height", "1e308", "--trot-prior", "1"],
     ["swing_height", "at most 10"]),
    (["solve", "mini-cheetah", "--window", "2", "--v-des", "1e308"], ["v_des", "100 m/s"]),
    (["solve", "mini-cheetah", "--window", "2", "--trot-prior", "1e308"],
     ["trot_prior", "at most 1e+150"]),
    (["mpc", "mini-cheetah", "--push", "0.05,1e308"], ["--push", "100 m/s"]),
])
def test_huge_finite_inputs_are_refused_in_one_line(tmp_path, capsys, argv, words):
    out = tmp_path / "out"
    assert_refused(capsys, [*argv, "-o", str(out)], words, out)


def test_other_libraries_warnings_are_one_line_each(monkeypatch, capsys):
    import warnings

    import numpy as np

    from hydroilqr.cli import solve

    def noisy(args):
        for _ in range(3):  # repeated (as at every knot): shown once
            np.ones(2) @ np.full(2, 1e308)  # numpy: overflow encountered in matmul
        warnings.warn("Data has no positive values,\nand therefore cannot be log-scaled.",
                      UserWarning, stacklevel=1)
        return 0

    monkeypatch.setattr(solve, "run", noisy)
    code, _, err = run_cli(capsys, "solve", "cart-pole-wall")
    assert code == 0
    lines = err.strip().splitlines()
    assert len(lines) == 2 and all(line.startswith("hydroilqr: warning: ") for line in lines)
    assert "overflow encountered in matmul (RuntimeWarning in " in lines[0]
    assert "log-scaled. (UserWarning in cli/test_cli_inputs.py:" in lines[1]


def test_drakes_own_warnings_are_one_line_each(monkeypatch, capsys):
    """Drake's parser warns through its C++ log (a matrix over several lines, the same
    unsupported attribute on every joint): one ``hydroilqr: warning: drake:`` line per kind."""
    from pydrake.multibody.parsing import Parser
    from pydrake.multibody.plant import AddMultibodyPlantSceneGraph
    from pydrake.systems.framework import DiagramBuilder

    from hydroilqr.cli import solve

    joints = "".join(
        f'<link name="l{i}"><inertial><mass value="1"/><inertia ixx="1" iyy="1" izz="1" '
        f'ixy="0" ixz="0" iyz="0"/></inertial></link>'
        f'<joint name="j{i}" type="revolute"><parent link="l{i - 1}"/><child link="l{i}"/>'
        f'<axis xyz="0 0 1"/><dynamics friction="0.5"/></joint>' for i in (1, 2, 3))
    urdf = (f'<robot name="r"><link name="l0"><inertial><mass value="1"/><inertia ixx="1e-6" '
            f'iyy="1e-6" izz="1e-6" ixy="1e-6" ixz="1e-6" iyz="1e-6"/></inertial></link>{joints}'
            f'</robot>')

    def parse(args):
        plant, _ = AddMultibodyPlantSceneGraph(DiagramBuilder(), 0.0)
        Parser(plant).AddModelsFromString(urdf, "urdf")
        return 0

    monkeypatch.setattr(solve, "run", parse)
    code, _, err = run_cli(capsys, "solve", "cart-pole-wall")
    assert code == 0
    lines = err.strip().splitlines()
    assert len(lines) == 2 and all(line.startswith("hydroilqr: warning: drake: ")
                                   for line in lines), err
    assert "rotational inertia" in lines[0] and "'friction'" in lines[1]


def test_an_error_naming_a_path_with_a_newline_is_one_line(tmp_path, capsys):
    spec = tmp_path / "problem.toml"
    spec.write_text('[model]\nfiles = ["ar\\nm.urdf"]\n[problem]\nx0 = [0.0]\nQ = [1.0]\n'
                    'Qf = [1.0]\n')
    assert_refused(capsys, ["solve", "model", "--spec", str(spec), "-o",
                            str(tmp_path / "out")], ["model file not found", "ar\\nm.urdf"])


def test_an_overflowing_cost_is_inf_without_a_warning():
    import warnings

    import numpy as np
    from systems import DoubleIntegrator

    from hydroilqr import DrakeDynamics, DynamicsConfig, Problem
    from hydroilqr.costs.quadratic import QuadraticRunningCost, QuadraticTerminalCost

    dyn = DrakeDynamics(DoubleIntegrator(), DynamicsConfig(0.01))
    space = dyn.state_space
    zero = np.zeros(2)
    problem = Problem(dyn, zero, 3, QuadraticRunningCost(space, 1, [1e150, 1.0], 1.0, zero),
                      QuadraticTerminalCost(space, [1e150, 1.0], zero))
    xs, us = np.full((4, 2), 1e200), np.zeros((3, 1))
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert problem.cost(xs, us) == np.inf


# Item 10 (part): a full disk gave no path.
def test_a_full_disk_names_the_file(tmp_path, capsys, monkeypatch):
    import errno
    import os

    def full(fd):
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))

    monkeypatch.setattr("hydroilqr.storage.atomic.os.fsync", full)
    out = tmp_path / "out"
    code, _, err = run_cli(capsys, "solve", "cart-pole-wall", "--horizon", "5",
                           "--max-iterations", "1", "--workers", "1", "-o", str(out))
    assert code == 2 and len(err.strip().splitlines()) == 1, err
    assert "No space left on device" in err and str(out / "result.npz") in err, err
    assert not [p for p in out.iterdir() if p.suffix == ".tmp"]
