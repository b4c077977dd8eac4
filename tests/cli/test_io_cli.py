"""Result files round-trip; the CLI reports errors in one line and writes no partial file."""

import json
import os
import shutil
import subprocess
import sys

import numpy as np
import pytest

from hydroilqr import ILQR, InputError, SolverOptions
from hydroilqr.cli.app import main
from hydroilqr.cli.figure import _iteration_samples
from hydroilqr.cli.solve import _initial_inputs
from hydroilqr.storage.atomic import write_files_atomically
from hydroilqr.storage.results import load_result, save_result
from hydroilqr.tasks.cart_pole_wall import CartPoleWallParams, make_problem


@pytest.fixture(scope="module")
def short_result():
    problem = make_problem(horizon=30)
    options = SolverOptions(max_iterations=3, strategy="single")  # the damped solver
    return problem, options, ILQR(options).solve(problem)


def test_result_round_trip(tmp_path, short_result):
    problem, options, result = short_result
    save_result(tmp_path, result, problem, options, summary={"metric": 1.5})
    loaded = load_result(tmp_path)
    r = loaded.result
    assert np.array_equal(r.xs, result.xs) and np.array_equal(r.us, result.us)
    assert np.array_equal(r.gains, result.gains)
    assert r.history == result.history
    assert r.status == result.status and r.cost == result.cost
    # What a warm-started resolve starts from (the default solver stops still regularized).
    assert result.final_regularization > 0.0
    assert r.final_regularization == result.final_regularization
    assert r.initial_cost == result.initial_cost
    assert r.derivative_method == result.derivative_method != ""
    times = r.iteration_times()
    assert times.shape == (result.iterations,) and np.all(times > 0)
    assert sum(times) == pytest.approx(sum(r.phase_times().values()), rel=1e-12)
    meta = loaded.metadata
    assert meta["options"]["max_iterations"] == 3
    assert meta["problem"]["horizon"] == 30
    assert meta["summary"]["metric"] == 1.5
    assert meta["versions"]["drake"].startswith("1.")
    # The reloaded policy reproduces the nominal input at the nominal state.
    policy = r.policy()
    assert np.allclose(policy(5, r.xs[5]), r.us[5])
    assert not [p for p in os.listdir(tmp_path) if p.endswith(".tmp")]


def test_atomic_write_leaves_nothing_partial(tmp_path):
    (tmp_path / "a.txt").write_bytes(b"old")
    with pytest.raises(TypeError):
        write_files_atomically({tmp_path / "a.txt": b"new", tmp_path / "b.txt": object()})
    assert (tmp_path / "a.txt").read_bytes() == b"old"
    assert sorted(os.listdir(tmp_path)) == ["a.txt"]


def run_cli(capsys, *argv):
    try:
        code = main(list(argv))
    except SystemExit as exc:  # argparse errors and --help
        code = exc.code
    out = capsys.readouterr()
    return code, out.out, out.err


# Rejected by argparse while parsing, before any command runs.
PARSE_ERRORS = [
    (["solve", "cart-pole-wall", "--modulus", "abc"], ["--modulus"]),
    (["solve", "cart-pole-floor"], ["invalid choice", "cart-pole-floor"]),
    (["solve", "cart-pole-wall", "--derivatives", "magic"], ["--derivatives", "magic"]),
    (["solve", "cart-pole-wall", "--frobnicate"], ["unrecognized", "--frobnicate"]),
]
# Parsed, then rejected by the command or the library (InputError).
COMMAND_ERRORS = [
    (["solve", "cart-pole-wall", "--modulus", "-5"], ["modulus", "-5"]),
    (["solve", "cart-pole-wall", "--horizon", "0"], ["horizon"]),
    (["sweep-modulus", "--min", "1e6", "--max", "1e5", "--count", "2"], ["--min"]),
    (["solve", "cart-pole-wall", "--option", "frobnicate=1"], ["solver option", "frobnicate"]),
    (["solve", "cart-pole-wall", "--option", "mu_init=abc"], ["mu_init", "abc"]),
    (["solve", "cart-pole-wall", "--option", "mu_init"], ["NAME=VALUE"]),
    (["solve", "cart-pole-wall", "--option", "mu_init=-1"], ["mu_init"]),
    (["solve", "cart-pole-wall", "--option", "max_iterations=2.5"], ["max_iterations"]),
]


def assert_one_line(err, words):
    lines = err.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in err
    for w in words:
        assert w in lines[0]


@pytest.mark.parametrize(("argv", "words"), PARSE_ERRORS)
def test_cli_parse_errors_are_one_line(tmp_path, capsys, argv, words):
    with pytest.raises(SystemExit) as exc:  # the parser itself: no command started
        main([*argv, "-o", str(tmp_path / "out")])
    assert exc.value.code == 2
    assert_one_line(capsys.readouterr().err, words)


@pytest.mark.parametrize(("argv", "words"), COMMAND_ERRORS)
def test_cli_command_errors_are_one_line_and_write_nothing(tmp_path, capsys, argv, words):
    out_dir = tmp_path / "out"
    assert main([*argv, "-o", str(out_dir)]) == 2  # returned by the command, not argparse
    assert_one_line(capsys.readouterr().err, words)
    assert not out_dir.exists()
    # An earlier result in the directory is left exactly as it was.
    out_dir.mkdir()
    (out_dir / "result.json").write_text("earlier")
    assert main([*argv, "-o", str(out_dir)]) == 2
    assert os.listdir(out_dir) == ["result.json"]
    assert (out_dir / "result.json").read_text() == "earlier"


def test_cli_output_that_is_a_file_is_refused_before_the_work(tmp_path, capsys):
    path = tmp_path / "taken"
    path.write_text("keep")
    for argv in (["solve", "cart-pole-wall", "--horizon", "5", "--max-iterations", "1",
                  "--workers", "1"],
                 ["sweep-modulus", "--count", "1", "--min", "1e6", "--max", "1e7"]):
        assert main([*argv, "-o", str(path)]) == 2
        out = capsys.readouterr()
        assert_one_line(out.err, ["--output", "not a directory"])
        assert out.out == ""  # refused before solving
        assert path.read_text() == "keep"


def test_cli_help(capsys):
    for argv in (["--help"], ["solve", "--help"], ["solve", "cart-pole-wall", "--help"],
                 ["sweep-modulus", "--help"]):
        code, out, _ = run_cli(capsys, *argv)
        assert code == 0 and "usage" in out


def test_cli_solve_writes_result_files(tmp_path, capsys):
    out_dir = tmp_path / "run"
    code, out, _ = run_cli(capsys, "solve", "cart-pole-wall", "--horizon", "30",
                           "--max-iterations", "3", "--derivatives", "central", "-o", str(out_dir))
    assert code == 0
    line = json.loads(out.strip().splitlines()[-1])
    assert line["iterations"] <= 3
    assert {"result.npz", "result.json", "convergence.png"} <= set(os.listdir(out_dir))
    meta = json.loads((out_dir / "result.json").read_text())
    assert meta["options"]["derivative_method"] == "central"
    code, _, _ = run_cli(capsys, "solve", "cart-pole-wall", "--horizon", "30", "--option",
                         "mu_init=1", "--option", "rel_cost_tolerance=1e-3", "--option",
                         "max_iterations=2", "-o", str(out_dir))
    assert code == 0
    options = json.loads((out_dir / "result.json").read_text())["options"]
    assert (options["mu_init"], options["rel_cost_tolerance"], options["max_iterations"]) == (
        1.0, 1e-3, 2)
    assert meta["example"] == "cart-pole-wall"
    assert (out_dir / "convergence.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_cli_time_limit_writes_the_best_so_far(tmp_path, capsys):
    out_dir = tmp_path / "limited"
    code, out, _ = run_cli(capsys, "solve", "cart-pole-wall", "--horizon", "30", "--workers",
                           "1", "--time-limit", "1e-6", "-o", str(out_dir))
    assert code == 0
    line = json.loads(out.strip().splitlines()[-1])
    assert line["status"] == "time_limit" and line["iterations"] == 1  # one round
    loaded = load_result(out_dir)
    assert loaded.result.status.value == "time_limit"
    assert {m["iterations"] for m in loaded.result.members} == {1}  # every member, one round
    assert loaded.result.cost < loaded.result.initial_cost
    code, _, err = run_cli(capsys, "solve", "cart-pole-wall", "--time-limit", "0",
                           "-o", str(tmp_path / "bad"))
    assert code == 2 and "--time-limit" in err and not (tmp_path / "bad").exists()


def test_cli_solve_warm_starts_from_a_result(tmp_path, capsys):
    first, second = tmp_path / "first", tmp_path / "second"
    common = ("--horizon", "30", "--derivatives", "central")
    code, _, _ = run_cli(capsys, "solve", "cart-pole-wall", *common, "--max-iterations", "3",
                         "-o", str(first))
    assert code == 0
    code, _, _ = run_cli(capsys, "solve", "cart-pole-wall", *common, "--max-iterations", "1",
                           "--init", str(first), "-o", str(second))
    assert code == 0
    start = json.loads((first / "result.json").read_text())["cost"]
    assert json.loads((second / "result.json").read_text())["initial_cost"] == pytest.approx(
        start, rel=1e-12)
    code, _, err = run_cli(capsys, "solve", "cart-pole-wall", "--horizon", "20", "--init",
                           str(first), "-o", str(tmp_path / "bad"))
    assert code == 2 and "--init" in err and "(30, 1)" in err and "(20, 1)" in err
    assert not (tmp_path / "bad").exists()
    # A result with another time step is held over the finer grid, if it lasts long enough.
    saved = load_result(first).result.us
    finer = make_problem(CartPoleWallParams(time_step=0.005, horizon=60))
    assert np.array_equal(_initial_inputs(first, finer), np.repeat(saved, 2, axis=0))
    with pytest.raises(InputError, match="do not cover"):
        _initial_inputs(first, make_problem(CartPoleWallParams(time_step=0.005, horizon=61)))


def test_cli_mpc_in_the_loop_against_a_finer_simulation(tmp_path, capsys):
    out = tmp_path / "loop"
    common = ("mpc", "mini-cheetah", "--window", "6", "--resolves", "2", "--shift", "2",
              "--max-iterations", "1", "--derivatives", "forward", "--no-progress")
    code, stdout, _ = run_cli(capsys, *common, "--execute-time-step", "0.001", "-o", str(out))
    assert code == 0 and json.loads(stdout.strip().splitlines()[-1])["upright"] is True
    assert json.loads((out / "mpc.json").read_text())["execute_time_step"] == 0.001
    code, _, err = run_cli(capsys, *common, "--execute-time-step", "0.003", "-o",
                           str(tmp_path / "bad"))
    assert code == 2 and "divide" in err and len(err.strip().splitlines()) == 1
    assert not (tmp_path / "bad").exists()


def test_cli_process_exit_status_without_traceback(tmp_path):
    proc = subprocess.run(
        [sys.executable, "-m", "hydroilqr.cli", "solve", "cart-pole-wall",
         "--contact-approximation", "tamsi", "-o", str(tmp_path / "x")],
        capture_output=True, text=True, check=False)
    assert proc.returncode == 2
    assert "Traceback" not in proc.stderr and len(proc.stderr.strip().splitlines()) == 1
    assert not (tmp_path / "x").exists()


def test_cli_mpc_view_and_figures(tmp_path, capsys):
    out = tmp_path / "mpc"
    code, stdout, _ = run_cli(capsys, "mpc", "mini-cheetah", "--window", "6", "--resolves", "2",
                              "--shift", "2", "--max-iterations", "1", "--derivatives", "forward",
                              "--no-progress", "-o", str(out))
    assert code == 0
    line = json.loads(stdout.strip().splitlines()[-1])
    assert line["resolves"] == 2 and line["upright"] is True
    assert {"mpc.npz", "mpc.json", "velocity.png", "gait.png"} <= set(os.listdir(out))
    assert not (out / "checkpoint.npz").exists()  # a finished run leaves no checkpoint
    code, _, err = run_cli(capsys, "mpc", "mini-cheetah", "--window", "6", "--resolves", "2",
                           "--shift", "2", "--resume", "--no-progress", "-o", str(out))
    assert code == 2 and "no checkpoint" in err and len(err.strip().splitlines()) == 1
    code, _, _ = run_cli(capsys, "view", str(out), "--snapshots", "0,4")
    assert code == 0
    html = (out / "view.html").read_text()
    assert "<html" in html.lower() and (out / "snapshot_0004.png").is_file()
    fig = tmp_path / "fig9.png"
    code, _, _ = run_cli(capsys, "figure", "iteration-times", str(out), "-o", str(fig))
    assert code == 0 and fig.read_bytes()[:4] == b"\x89PNG"
    # Two runs of one task get a box each, told apart by their directories.
    twin = tmp_path / "twin"
    shutil.copytree(out, twin)
    labels = list(_iteration_samples([out, twin]))
    assert labels == ["mini-cheetah v1.0", "mini-cheetah v1.0 (twin)"]
    code, _, err = run_cli(capsys, "view", str(tmp_path / "missing"))
    assert code == 2 and "no hydroilqr result" in err
    # The executed receding-horizon trajectory replays exactly with the gains it ran with.
    code, stdout, _ = run_cli(capsys, "playback", str(out), "--controller", "ilqr",
                              "--time-step", "0.005")
    assert code == 0
    assert json.loads(stdout.splitlines()[0])["final_state_discrepancy"] < 1e-9
    assert (out / "playback" / "playback.json").is_file()
    # MPC playback replans a solve result; an mpc run has no single problem to replan.
    code, _, err = run_cli(capsys, "playback", str(out), "--controller", "mpc", "--workers", "1",
                           "-o", str(tmp_path / "mpc-play"))
    assert code == 2 and "knot-independent cost" in err and len(err.strip().splitlines()) == 1
    assert not (tmp_path / "mpc-play").exists()
