"""Result and checkpoint files are replaced whole or not at all; damaged ones are refused."""

import json
import os
import shutil
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest
from systems import tiny_problem

from hydroilqr import (
    ILQR,
    InputError,
    Problem,
    SolverOptions,
)
from hydroilqr.cli.app import main
from hydroilqr.control.checkpoint import CHECKPOINT_JSON, CHECKPOINT_NPZ
from hydroilqr.control.receding import RecedingHorizon
from hydroilqr.control.windows import RecedingHorizonConfig
from hydroilqr.storage.atomic import JOURNAL_PREFIX, recover, write_files_atomically
from hydroilqr.storage.bundles import read_bundle
from hydroilqr.storage.results import load_result, save_result
from hydroilqr.tasks.saved import example_of, rebuild_problem

TESTS = Path(__file__).resolve().parents[1]  # systems.py, for the killed writer

# Writes OLD files, then NEW ones with the process SIGKILLed at (stage, index) of the commit.
KILLED_WRITER = textwrap.dedent("""
    import os, signal, sys
    from pathlib import Path
    import hydroilqr.storage.atomic as hio
    directory, stage, index = Path(sys.argv[1]), sys.argv[2], int(sys.argv[3])
    names = ("a.npz", "a.json", "b.png")
    hio.write_files_atomically({directory / n: b"old " + n.encode() for n in names})
    def hook(at, i):
        if (at, i) == (stage, index):
            os.kill(os.getpid(), signal.SIGKILL)
    hio._fault_hook = hook
    hio.write_files_atomically({directory / n: b"new " + n.encode() for n in names})
""")


def contents(directory: Path) -> dict[str, bytes]:
    return {p.name: p.read_bytes() for p in sorted(directory.iterdir())}


@pytest.mark.parametrize(("stage", "index", "expected"), [
    ("written", 0, "old"),     # every temporary file complete, no commit yet
    ("committed", 0, "new"),   # journal in place, nothing renamed
    ("renamed", 0, "new"),     # the torn state of issue 11: one file new, the others old
    ("renamed", 1, "new"),
])
def test_a_killed_write_is_whole_after_recovery(tmp_path, stage, index, expected):
    proc = subprocess.run([sys.executable, "-c", KILLED_WRITER, str(tmp_path), stage, str(index)],
                          capture_output=True, check=False)
    assert proc.returncode == -9, proc.stderr  # really killed mid-write
    assert any(p.name.endswith(".tmp") for p in tmp_path.iterdir())  # a kill leaves debris
    recover(tmp_path)
    assert contents(tmp_path) == {n: f"{expected} {n}".encode()
                                  for n in ("a.json", "a.npz", "b.png")}
    assert not [p for p in os.listdir(tmp_path) if p.startswith(".")]  # no temp, no journal


def test_the_next_write_finishes_an_interrupted_one_first(tmp_path):
    """A journal rolled forward after a newer write would bring back older files."""
    proc = subprocess.run([sys.executable, "-c", KILLED_WRITER, str(tmp_path), "committed", "0"],
                          capture_output=True, check=False)
    assert proc.returncode == -9
    write_files_atomically({tmp_path / "a.npz": b"newest"})
    assert contents(tmp_path) == {"a.json": b"new a.json", "a.npz": b"newest",
                                  "b.png": b"new b.png"}


def test_live_writers_temporaries_are_left_alone(tmp_path):
    mine = tmp_path / f".a.npz.{os.getpid()}.abcdefgh.tmp"
    dead = tmp_path / ".a.npz.999999999.abcdefgh.tmp"  # beyond any pid: its writer is gone
    legacy = tmp_path / ".result.npz.k2j4h6g8.tmp"      # written before temps carried a pid
    foreign = tmp_path / ".notes.k2j4h6g8.tmp"          # someone else's: left alone
    for path in (mine, dead, legacy, foreign):
        path.write_bytes(b"partial")
    recover(tmp_path)
    assert sorted(os.listdir(tmp_path)) == sorted([mine.name, foreign.name])


@pytest.fixture(scope="module")
def results(tmp_path_factory):
    """Two cart-pole results of different horizons (as in issue 11's torn pair)."""
    from hydroilqr.tasks.cart_pole_wall import make_problem

    root = tmp_path_factory.mktemp("results")
    options = SolverOptions(max_iterations=1, derivative_method="central")
    for name, horizon in (("long", 21), ("short", 10)):
        problem = make_problem(horizon=horizon)
        result = ILQR(options).solve(problem)
        save_result(root / name, result, problem, options, extra={"example": "cart-pole-wall"})
    return root


def fresh(results, tmp_path, name="short") -> Path:
    target = tmp_path / name
    shutil.copytree(results / name, target)
    return target


def run_cli(capsys, *argv):
    try:
        code = main(list(argv))
    except SystemExit as exc:
        code = exc.code
    err = capsys.readouterr().err
    return code, err


def assert_one_line(code, err, *words):
    assert code == 2, err
    assert len(err.strip().splitlines()) == 1 and "Traceback" not in err, err
    for word in words:
        assert word in err, err


def test_a_mixed_result_is_refused(results, tmp_path, capsys):
    torn = fresh(results, tmp_path)
    shutil.copy(results / "long" / "result.npz", torn / "result.npz")  # new npz, old json
    with pytest.raises(InputError, match="does not match"):
        load_result(torn)
    code, err = run_cli(capsys, "playback", str(torn), "-o", str(tmp_path / "play"))
    assert_one_line(code, err, "result.npz", "result.json", "different writes")
    assert not (tmp_path / "play").exists()


def without_manifest(directory: Path) -> None:
    """Strips the npz's size and hash from result.json, like a file written before them."""
    meta = json.loads((directory / "result.json").read_text())
    del meta["files"]
    (directory / "result.json").write_text(json.dumps(meta))


def test_a_mixed_result_without_manifest_is_refused_by_its_shapes(results, tmp_path):
    torn = fresh(results, tmp_path)
    without_manifest(torn)
    assert load_result(torn).result.us.shape == (10, 1)  # old files still load
    shutil.copy(results / "long" / "result.npz", torn / "result.npz")
    with pytest.raises(InputError, match="21 steps but the metadata says 10"):
        load_result(torn)


@pytest.mark.parametrize(("damage", "words"), [
    ("random npz", ["result.npz", "not a readable npz"]),
    ("truncated npz", ["result.npz", "not a readable npz"]),
    ("object npz", ["result.npz", "not a readable npz"]),
    ("latin-1 json", ["result.json", "not valid JSON"]),
    ("garbage json", ["result.json", "not valid JSON"]),
    ("list json", ["result.json", "not a JSON object"]),
    ("missing npz", ["result.npz"]),
    ("missing key", ["inconsistent or incomplete", "KeyError"]),
    ("missing array", ["lacks the array", "gains"]),
])
def test_damaged_results_are_one_line_errors(results, tmp_path, capsys, damage, words):
    bad = fresh(results, tmp_path)
    without_manifest(bad)  # the readers' own checks (the manifest would refuse all of these)
    npz, js = bad / "result.npz", bad / "result.json"
    rng = np.random.default_rng(11)
    if damage == "random npz":
        npz.write_bytes(rng.bytes(4000))
    elif damage == "truncated npz":
        npz.write_bytes(npz.read_bytes()[:-300])
    elif damage == "object npz":
        arrays = dict(np.load(npz))
        arrays["xs"] = np.array([{"pickled": 1}], dtype=object)
        np.savez(npz, **arrays)
    elif damage == "latin-1 json":
        js.write_bytes(js.read_text().replace('"status"', '"st\u00e4tus"').encode("latin-1"))
    elif damage == "garbage json":
        js.write_bytes(b"{not json")
    elif damage == "list json":
        js.write_text("[1, 2]")
    elif damage == "missing npz":
        npz.unlink()
    elif damage == "missing key":
        meta = json.loads(js.read_text())
        del meta["solve_time"]
        js.write_text(json.dumps(meta))
    elif damage == "missing array":
        arrays = dict(np.load(npz))
        del arrays["gains"]
        np.savez(npz, **arrays)
    with pytest.raises(InputError) as err:
        load_result(bad)
    assert "\n" not in str(err.value) and all(w in str(err.value) for w in words), err.value
    for argv in (["playback", str(bad), "-o", str(tmp_path / "play")],
                 ["view", str(bad), "--html", str(tmp_path / "v.html")],
                 ["figure", "iteration-times", str(bad), "-o", str(tmp_path / "f.png")],
                 ["solve", "cart-pole-wall", "--horizon", "10", "--init", str(bad),
                  "-o", str(tmp_path / "warm")]):
        code, err_text = run_cli(capsys, *argv)
        assert_one_line(code, err_text, *words)
    assert sorted(os.listdir(tmp_path)) == ["short"]  # nothing written by any of them


def test_corrupt_bytes_are_caught_by_the_manifest(results, tmp_path):
    bad = fresh(results, tmp_path)
    data = bytearray((bad / "result.npz").read_bytes())
    data[len(data) // 2] ^= 0xFF  # one flipped byte inside the compressed arrays
    (bad / "result.npz").write_bytes(bytes(data))
    with pytest.raises(InputError, match="size or SHA-256 differ"):
        load_result(bad)


def test_an_mpc_directory_missing_its_npz(tmp_path, capsys):
    run = tmp_path / "run"
    run.mkdir()
    (run / "mpc.json").write_text('{"format": "hydroilqr-mpc/1"}')
    for argv in (["view", str(run)], ["figure", "iteration-times", str(run), "-o",
                                      str(tmp_path / "f.png")],
                 ["figure", "base-velocity", str(run), "-o", str(tmp_path / "f.png")]):
        code, err = run_cli(capsys, *argv)
        assert_one_line(code, err, "mpc.npz")
    assert not (tmp_path / "f.png").exists()


# ---- checkpoints ----------------------------------------------------------------------------

CONFIG = RecedingHorizonConfig(window=6, shift=2, resolves=4, max_iterations=3)


def mpc_driver():
    return RecedingHorizon(ILQR(SolverOptions(derivative_method="forward")), tiny_problem,
                           CONFIG)


def run_mpc(checkpoint=None, resume=False):
    driver = mpc_driver()
    return driver.run(np.zeros(2), np.zeros((6, 1)), checkpoint_dir=checkpoint, resume=resume,
                      identity={"tiny": 1})


# Runs the receding horizon and is SIGKILLed while writing the checkpoint of resolve 2.
KILLED_MPC = textwrap.dedent("""
    import os, signal, sys
    from pathlib import Path
    sys.path[:0] = sys.argv[4].split(os.pathsep)  # this test module and tests/systems.py
    import hydroilqr.storage.atomic as hio
    import test_result_files as t
    stage, index, writes = sys.argv[2], int(sys.argv[3]), []
    def hook(at, i):
        if at == "written" and i == 0:
            writes.append(1)
        if len(writes) == 3 and (at, i) == (stage, index):
            os.kill(os.getpid(), signal.SIGKILL)
    hio._fault_hook = hook
    t.run_mpc(Path(sys.argv[1]))
""")


@pytest.mark.parametrize(("stage", "index", "done"), [
    ("written", 0, 2),    # before the commit: resumes from resolve 1's checkpoint
    ("renamed", 0, 3),    # torn on disk (new npz, old json): rolled forward to resolve 2's
])
def test_resume_after_a_kill_while_checkpointing_is_bit_exact(tmp_path, stage, index, done):
    full = run_mpc()
    proc = subprocess.run([sys.executable, "-c", KILLED_MPC, str(tmp_path), stage, str(index),
                           os.pathsep.join([str(Path(__file__).parent), str(TESTS)])],
                          capture_output=True, check=False)
    assert proc.returncode == -9, proc.stderr
    assert mpc_driver().resolves_done(tmp_path, {"tiny": 1}) == done
    resumed = run_mpc(tmp_path, resume=True)
    assert np.array_equal(resumed.xs, full.xs) and np.array_equal(resumed.us, full.us)
    assert np.array_equal(resumed.gains, full.gains)
    assert not [p for p in os.listdir(tmp_path) if p.startswith(".")]


def test_a_mixed_checkpoint_is_refused_in_one_line(tmp_path):
    early, late = tmp_path / "early", tmp_path / "late"
    for directory, last in ((early, 0), (late, 1)):
        def stop(stats, last=last):
            if stats.resolve == last:
                raise KeyboardInterrupt  # interrupted right after this resolve's checkpoint

        driver = RecedingHorizon(ILQR(SolverOptions(derivative_method="forward")),
                                 tiny_problem, CONFIG)
        with pytest.raises(KeyboardInterrupt):
            driver.run(np.zeros(2), np.zeros((6, 1)), checkpoint_dir=directory,
                       identity={"tiny": 1}, on_resolve=stop)
    shutil.copy(late / CHECKPOINT_NPZ, early / CHECKPOINT_NPZ)
    with pytest.raises(InputError) as err:
        run_mpc(early, resume=True)
    assert "does not match" in str(err.value) and "start the run over" in str(err.value)
    # The same mix from a version that recorded no hash: the zip() crash of issue 11.
    meta = json.loads((early / CHECKPOINT_JSON).read_text())
    del meta["files"]
    (early / CHECKPOINT_JSON).write_text(json.dumps(meta))
    with pytest.raises(InputError, match="inconsistent"):
        run_mpc(early, resume=True)
    (early / CHECKPOINT_JSON).write_bytes(b"\xff\xfe garbage")
    with pytest.raises(InputError, match="not valid JSON"):
        read_bundle(early, CHECKPOINT_NPZ, CHECKPOINT_JSON)


def test_no_journal_is_left_by_a_normal_write(tmp_path):
    write_files_atomically({tmp_path / "x.bin": b"1", tmp_path / "sub" / "y.bin": b"2"})
    assert not list(tmp_path.glob(f"{JOURNAL_PREFIX}*"))
    assert (tmp_path / "sub" / "y.bin").read_bytes() == b"2"


# ---- saving and loading from Python -----------------------------------------------------------

def test_api_result_round_trip(tmp_path, rng):
    import hydroilqr

    problem = tiny_problem(0, np.array([0.2, -0.1]))
    problem = Problem(problem.dynamics, problem.x0, problem.horizon, problem.running_cost,
                      problem.terminal_cost, u_lower=-3.0, u_upper=3.0)
    options = SolverOptions(derivative_method="forward", max_iterations=4)
    with ILQR(options) as solver:
        result = solver.solve(problem)
    out = hydroilqr.save_result(tmp_path / "mine", result, problem, options,
                                summary={"miss": 0.25}, extra={"note": "first try"})
    loaded = hydroilqr.load_result(out)
    assert isinstance(loaded, hydroilqr.LoadedResult)
    r = loaded.result
    for name in ("xs", "us", "gains", "feedforward", "u_lower", "u_upper"):
        assert np.array_equal(getattr(r, name), getattr(result, name)), name
    assert r.history == result.history and r.time_step == result.time_step
    assert (r.status, r.cost, r.derivative_method) == (result.status, result.cost,
                                                       result.derivative_method)
    assert loaded.metadata["note"] == "first try" and loaded.metadata["summary"]["miss"] == 0.25
    assert loaded.metadata["problem"]["horizon"] == 6
    policy, original = loaded.policy(), result.policy()
    for k in range(problem.horizon):
        x = result.xs[k] + rng.normal(scale=0.5, size=2)
        assert np.array_equal(policy(k, x), original(k, x))
    assert np.any(policy(0, np.array([50.0, 0.0])) == -3.0)  # the saved bounds clip
    with pytest.raises(InputError, match="not written by an example"):
        rebuild_problem(loaded)
    with pytest.raises(InputError, match="needs a SolveResult"):
        hydroilqr.save_result(result, tmp_path / "swapped")
    assert not (tmp_path / "swapped").exists()
    with pytest.raises(InputError, match=r"cannot be saved as JSON.*object"):
        hydroilqr.save_result(out, result, extra={"solver": object()})
    assert load_result(out).metadata["note"] == "first try"  # the earlier result is intact


def test_an_example_result_rebuilds_its_problem(results):
    loaded = load_result(results / "short")
    problem = rebuild_problem(loaded)
    assert problem.horizon == 10 and example_of(loaded).name == "cart-pole-wall"
    assert np.allclose(problem.dynamics.rollout(problem.x0, loaded.result.us)[-1],
                       loaded.result.xs[-1], atol=1e-9)


def test_a_reader_rolling_a_live_write_forward_does_not_break_it(tmp_path, monkeypatch):
    """A reader may recover() between the writer's commit and its renames."""
    import hydroilqr.storage.atomic as hio

    monkeypatch.setattr(hio, "_fault_hook",
                        lambda stage, i: recover(tmp_path) if stage == "committed" else None)
    write_files_atomically({tmp_path / "a.npz": b"1", tmp_path / "a.json": b"2"})
    assert contents(tmp_path) == {"a.json": b"2", "a.npz": b"1"}


def test_portfolio_bookkeeping_round_trips_and_old_files_load(tmp_path):
    from hydroilqr.tasks.cart_pole_wall import make_problem

    problem = make_problem(horizon=10)
    options = SolverOptions(derivative_method="forward", max_iterations=1, strategy="portfolio")
    with ILQR(options) as solver:
        result = solver.solve(problem)
    from hydroilqr.ilqr.portfolio import DEFAULT_MEMBERS

    joined = [m.name for m in DEFAULT_MEMBERS if m.joins(problem)]  # all four on a cart-pole
    assert result.policy_time > 0.0 and result.member in joined
    assert [m["name"] for m in result.members] == joined
    out = save_result(tmp_path / "portfolio", result, problem, options)
    r = load_result(out).result
    assert r.policy_time == result.policy_time
    assert r.member == result.member
    assert r.members == result.members
    # A result written before these were saved: the fields' defaults.
    meta_path = out / "result.json"
    meta = json.loads(meta_path.read_text())
    for key in ("policy_time", "member", "members"):
        del meta[key]
    meta_path.write_text(json.dumps(meta))
    old = load_result(out).result
    assert (old.policy_time, old.member, old.members) == (0.0, "", ())
    assert np.array_equal(old.us, result.us)
    # Damage to the members list is the usual one-line error.
    meta["members"] = "nope"
    meta_path.write_text(json.dumps(meta))
    with pytest.raises(InputError, match="inconsistent or incomplete"):
        load_result(out)


def test_a_checkpoint_older_than_the_config_resumes_with_defaults(tmp_path):
    from hydroilqr.core.errors import HydroIlqrWarning

    full = run_mpc()

    def stop(stats):
        if stats.resolve == 1:
            raise KeyboardInterrupt

    driver = RecedingHorizon(ILQR(SolverOptions(derivative_method="forward")), tiny_problem,
                             CONFIG)
    with pytest.raises(KeyboardInterrupt):
        driver.run(np.zeros(2), np.zeros((6, 1)), checkpoint_dir=tmp_path,
                   identity={"tiny": 1}, on_resolve=stop)
    meta = json.loads((tmp_path / CHECKPOINT_JSON).read_text())
    del meta["config"]["first_max_iterations"], meta["config"]["shrinking"]
    (tmp_path / CHECKPOINT_JSON).write_text(json.dumps(meta))
    with pytest.warns(HydroIlqrWarning) as caught:
        resumed = run_mpc(tmp_path, resume=True)
    assert len(caught) == 1
    assert "predates config.shrinking, config.first_max_iterations; resuming with the " \
           "defaults" in str(caught[0].message)
    assert np.array_equal(resumed.xs, full.xs) and np.array_equal(resumed.gains, full.gains)
    # An identity key the checkpoint lacks: its default if the caller gives one, else refused.
    driver = RecedingHorizon(ILQR(SolverOptions(derivative_method="forward")), tiny_problem,
                             CONFIG)
    with pytest.raises(KeyboardInterrupt):
        driver.run(np.zeros(2), np.zeros((6, 1)), checkpoint_dir=tmp_path,
                   identity={"tiny": 1}, on_resolve=stop)
    args = (np.zeros(2), np.zeros((6, 1)))
    with pytest.raises(InputError, match="different identity"):
        driver.run(*args, checkpoint_dir=tmp_path, resume=True, identity={"tiny": 1, "new": 2})
    with pytest.raises(InputError, match="different identity"):
        driver.run(*args, checkpoint_dir=tmp_path, resume=True, identity={"tiny": 1, "new": 2},
                   identity_defaults={"new": 0})
    with pytest.warns(HydroIlqrWarning, match="predates new; resuming with the default$"):
        again = driver.run(*args, checkpoint_dir=tmp_path, resume=True,
                           identity={"tiny": 1, "new": 0}, identity_defaults={"new": 0})
    assert np.array_equal(again.xs, full.xs)
    # A stored value that differs is refused, defaults or not.
    meta = json.loads((tmp_path / CHECKPOINT_JSON).read_text())
    meta["config"]["max_iterations"] = 7
    (tmp_path / CHECKPOINT_JSON).write_text(json.dumps(meta))
    with pytest.raises(InputError, match="different config"):
        run_mpc(tmp_path, resume=True)
