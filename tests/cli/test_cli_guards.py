"""The CLI refuses bad output locations before any work and reports every failure in one line."""

import errno
import json
import os
import tempfile

import pytest
from test_io_cli import run_cli

from hydroilqr.cli import figure
from hydroilqr.cli import parser as cli
from hydroilqr.cli.app import main
from hydroilqr.storage.results import load_result, save_result


def assert_one_line(code, err, *words, status=2):
    assert code == status, err
    assert len(err.strip().splitlines()) == 1 and "Traceback" not in err, err
    for word in words:
        assert word in err, err


@pytest.fixture(scope="module")
def saved(tmp_path_factory):
    """A short cart-pole result saved as the CLI would."""
    from hydroilqr import ILQR, SolverOptions
    from hydroilqr.tasks.cart_pole_wall import make_problem

    directory = tmp_path_factory.mktemp("saved") / "cart-pole"
    problem = make_problem(horizon=10)
    options = SolverOptions(max_iterations=1, derivative_method="central")
    save_result(directory, ILQR(options).solve(problem), problem, options,
                extra={"example": "cart-pole-wall"})
    return directory


@pytest.fixture
def no_solving(monkeypatch):
    """Any solve (or benchmark) fails the test: the refusal must come before the work."""
    def refuse(*args, **kwargs):
        raise AssertionError("work started before the output location was checked")

    monkeypatch.setattr("hydroilqr.ilqr.solver.ILQR.solve", refuse)
    monkeypatch.setattr("hydroilqr.tasks.benchmark.run_all", refuse)


def output_commands(saved, out):
    """Every command that writes, with ``out`` as its output location."""
    return [
        ["solve", "cart-pole-wall", "--horizon", "10", "-o", out],
        ["sweep-modulus", "--count", "2", "-o", out],
        ["sweep-kinova", "--scenarios", "forward", "--limits", "on", "-o", out],
        ["mpc", "mini-cheetah", "--window", "6", "--resolves", "1", "--no-progress", "-o", out],
        ["playback", str(saved), "-o", out],
        ["benchmark", "--cases", "cart-pole", "-o", out],
    ]


def test_an_output_that_is_a_file_is_refused_before_solving(saved, tmp_path, capsys, no_solving):
    occupied = tmp_path / "occupied"
    occupied.write_text("mine")
    for argv in output_commands(saved, str(occupied)):
        code, _, err = run_cli(capsys, *argv)
        assert_one_line(code, err, str(occupied), "not a directory")
    for argv in output_commands(saved, str(occupied / "below")):
        code, _, err = run_cli(capsys, *argv)
        assert_one_line(code, err, "not a directory")
    assert occupied.read_text() == "mine"
    code, _, err = run_cli(capsys, "figure", "iteration-times", str(saved), "-o", str(tmp_path))
    assert_one_line(code, err, "is a directory")
    code, _, err = run_cli(capsys, "view", str(saved), "--html", str(tmp_path))
    assert_one_line(code, err, "--html", "is a directory")
    assert sorted(os.listdir(tmp_path)) == ["occupied"]


def unwritable_directory(tmp_path):
    """A directory this process cannot write in (root ignores permission bits: use sysfs)."""
    locked = tmp_path / "locked"
    locked.mkdir()
    locked.chmod(0o500)
    for candidate in (locked, "/sys"):
        try:
            fd, probe = tempfile.mkstemp(dir=candidate)
        except OSError:
            return candidate
        os.close(fd)
        os.unlink(probe)
    pytest.skip("no unwritable directory here")


def test_an_unwritable_output_is_refused_before_solving(saved, tmp_path, capsys, no_solving):
    out = os.path.join(unwritable_directory(tmp_path), "hydroilqr-out")
    for argv in output_commands(saved, out):
        code, _, err = run_cli(capsys, *argv)
        assert_one_line(code, err, "cannot write")
    code, _, err = run_cli(capsys, "figure", "iteration-times", str(saved), "-o", out + ".png")
    assert_one_line(code, err, "cannot write")
    assert not os.path.exists(out)


def test_os_errors_are_one_line_and_leave_no_partial_file(tmp_path, capsys, monkeypatch):
    def disk_full(path, data, mode):
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC), str(path))

    monkeypatch.setattr("hydroilqr.storage.atomic._write_temp", disk_full)
    out = tmp_path / "run"
    code, _, err = run_cli(capsys, "solve", "cart-pole-wall", "--horizon", "10",
                           "--max-iterations", "1", "--derivatives", "central", "-o", str(out))
    assert_one_line(code, err, "No space left on device", "result.npz")
    assert not out.exists() or not os.listdir(out)


def test_unexpected_errors_are_one_line_unless_debugging(saved, tmp_path, capsys, monkeypatch):
    def bug(args):
        return {}["missing"]

    monkeypatch.setattr(figure, "run", bug)
    argv = ("figure", "iteration-times", str(saved), "-o", str(tmp_path / "f.png"))
    code, _, err = run_cli(capsys, *argv)
    assert_one_line(code, err, "internal error", "KeyError", "--debug", status=1)
    with pytest.raises(KeyError):
        main(["--debug", *argv])
    monkeypatch.setenv("HYDROILQR_DEBUG", "1")
    with pytest.raises(KeyError):
        main(list(argv))


def test_non_utf8_spec_is_a_one_line_error(tmp_path, capsys):
    spec = tmp_path / "problem.toml"
    spec.write_bytes("[model]\nfiles = ['r\u00f6bot.urdf']\n".encode("latin-1"))
    code, _, err = run_cli(capsys, "solve", "model", "--spec", str(spec), "-o",
                           str(tmp_path / "out"))
    assert_one_line(code, err, "problem.toml", "not UTF-8")


def test_base_velocity_of_a_fixed_base_result(saved, tmp_path, capsys):
    code, _, err = run_cli(capsys, "figure", "base-velocity", str(saved), "-o",
                           str(tmp_path / "v.png"))
    assert_one_line(code, err, "floating-base", "cart-pole-wall")
    assert not (tmp_path / "v.png").exists()


def test_worker_counts_are_capped(capsys):
    for argv in (["solve", "cart-pole-wall", "--workers", "1000"],
                 ["sweep-modulus", "--jobs", "1000"],
                 ["playback", "x", "--workers", "1000"],
                 ["benchmark", "--workers", "1000"]):
        code, _, err = run_cli(capsys, *argv)
        assert_one_line(code, err, "1000", f"at most {cli.MAX_WORKERS}")


def test_playback_step_must_divide_the_plan_step(saved, tmp_path, capsys):
    code, _, err = run_cli(capsys, "playback", str(saved), "--time-step", "0.003",
                           "-o", str(tmp_path / "play"))
    assert_one_line(code, err, "--time-step", "0.003", "divide", "0.01")
    assert not (tmp_path / "play").exists()


def test_mpc_refusals_come_before_the_progress_bar(tmp_path, capsys):
    common = ("mpc", "mini-cheetah", "--window", "6", "--resolves", "2", "--shift", "2")
    code, _, err = run_cli(capsys, *common, "--execute-time-step", "0.003", "-o",
                           str(tmp_path / "a"))
    assert_one_line(code, err, "--execute-time-step", "divide")
    code, _, err = run_cli(capsys, *common, "--resume", "-o", str(tmp_path / "b"))
    assert_one_line(code, err, "no checkpoint")
    code, out, _ = run_cli(capsys, "mpc", "--help")
    assert code == 0 and "one 0.2 s window" not in out and "gait" in out


def test_mpc_resumes_with_another_worker_count(tmp_path, capsys, monkeypatch):
    monkeypatch.setattr("hydroilqr.control.checkpoint.clear_checkpoint", lambda directory: None)
    out = str(tmp_path / "run")
    common = ("mpc", "mini-cheetah", "--window", "6", "--resolves", "1", "--shift", "2",
              "--max-iterations", "1", "--derivatives", "forward", "--no-progress", "-o", out)
    code, _, err = run_cli(capsys, *common, "--workers", "1")
    assert code == 0, err
    first = json.loads((tmp_path / "run" / "mpc.json").read_text())
    code, _, err = run_cli(capsys, *common, "--workers", "2", "--resume")
    assert code == 0, err
    again = json.loads((tmp_path / "run" / "mpc.json").read_text())
    assert again["stats"] == first["stats"]  # nothing re-solved: the same run, resumed
    code, _, err = run_cli(capsys, *common, "--resume", "--v-des", "0.5")
    assert_one_line(code, err, "different identity")


def test_saved_result_loads_after_checks(saved):
    assert load_result(saved).result.us.shape == (10, 1)


def test_figure_formats_are_the_plots_formats():
    # cli keeps its own copy so that --help needs no matplotlib; the two must not drift apart.
    from hydroilqr.viz import plots

    assert cli.FIGURE_FORMATS == plots.FORMATS


def test_the_solve_line_is_strict_json_when_a_metric_is_not_finite(tmp_path, capsys, monkeypatch):
    # json.dumps writes NaN, which JSON readers (jq, JSON.parse) refuse; every line is _json_line.
    from hydroilqr.tasks.cart_pole_wall import CartPoleWallExample

    original = CartPoleWallExample.summarize
    monkeypatch.setattr(CartPoleWallExample, "summarize", lambda self, problem, xs, us: {
        **original(self, problem, xs, us), "angle_error": float("nan")})
    code, stdout, err = run_cli(capsys, "solve", "cart-pole-wall", "--horizon", "10",
                                "--max-iterations", "1", "--workers", "1", "-o",
                                str(tmp_path / "run"))
    assert code == 0, err

    def refuse(constant):
        raise ValueError(f"not JSON: {constant}")

    line = json.loads(stdout.strip().splitlines()[-1], parse_constant=refuse)
    assert line["angle_error"] is None and line["example"] == "cart-pole-wall"


def test_mpc_resumes_a_checkpoint_older_than_its_options(tmp_path, capsys, monkeypatch):
    monkeypatch.setattr("hydroilqr.control.checkpoint.clear_checkpoint", lambda directory: None)
    run = tmp_path / "run"
    common = ("mpc", "mini-cheetah", "--window", "6", "--resolves", "1", "--shift", "2",
              "--max-iterations", "1", "--derivatives", "forward", "--no-progress", "-o", str(run))
    code, _, err = run_cli(capsys, *common)
    assert code == 0 and err == "", err
    first = json.loads((run / "mpc.json").read_text())
    path = run / "checkpoint.json"
    current = json.loads(path.read_text())

    def write_old(change):
        old = json.loads(json.dumps(current))
        change(old)
        path.write_text(json.dumps(old))

    def predates(meta):  # written before these fields existed
        del meta["config"]["first_max_iterations"]
        for key in ("final_policy", "strategy"):
            del meta["identity"]["options"][key]
        del meta["identity"]["params"]["trot_prior"]
        del meta["identity"]["execute_time_step"]
        del meta["run"]  # the driver's own record of feedback, plant and options

    write_old(predates)
    code, _, err = run_cli(capsys, *common, "--resume")
    assert code == 0, err
    assert err.count("hydroilqr: warning:") == 1 and len(err.strip().splitlines()) == 1, err
    for name in ("config.first_max_iterations", "options.final_policy", "options.strategy",
                 "params.trot_prior", "execute_time_step", "run.feedback",
                 "resuming with the defaults"):
        assert name in err, err
    assert json.loads((run / "mpc.json").read_text())["stats"] == first["stats"]  # resumed
    # A lacking field resumes only if this run uses its default ...
    code, _, err = run_cli(capsys, *common, "--resume", "--first-iterations", "3")
    assert_one_line(code, err, "different config")
    # ... or what the example says it meant before it existed (the paper's step target).
    write_old(lambda meta: meta["identity"]["params"].pop("ramp_time"))
    code, _, err = run_cli(capsys, *common, "--resume")
    assert_one_line(code, err, "different identity")
    code, _, err = run_cli(capsys, *common, "--resume", "--ramp", "0")
    assert code == 0 and "predates params.ramp_time; resuming with the default" in err, err
    # Runs before --feedback held each knot's command; older builders had the URDF's contact.
    def before_feedback(meta):
        del meta["identity"]["feedback"], meta["run"]
        for key in ("body_modulus", "foot_resolution_hint", "robot_friction"):
            del meta["identity"]["params"]["builder"][key]

    write_old(before_feedback)
    code, _, err = run_cli(capsys, *common, "--resume")
    assert_one_line(code, err, "different identity")
    code, _, err = run_cli(capsys, *common, "--resume", "--feedback", "knot")
    assert code == 0 and "feedback" in err and "params.builder.robot_friction" in err, err
    # Stored values that differ are refused as before.
    write_old(lambda meta: meta["identity"]["options"].update(mu_init=123.0))
    code, _, err = run_cli(capsys, *common, "--resume")
    assert_one_line(code, err, "different identity")
