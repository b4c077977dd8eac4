"""save_result writes only what load_result reads back, inside the result directory (issue 24);
two writers of one directory, the manifest and recovery."""

import numpy as np
import pytest

from hydroilqr import ILQR, InputError, SolverOptions
from hydroilqr.storage.results import load_result, save_result
from hydroilqr.tasks.cart_pole_wall import make_problem


@pytest.fixture(scope="module")
def solved():
    problem = make_problem(horizon=5)
    options = SolverOptions(max_iterations=1, strategy="single")
    return problem, options, ILQR(options).solve(problem)


# Item 12: attachments could escape the directory, and save_result wrote results that
# load_result refused.
@pytest.mark.parametrize(("kwargs", "words"), [
    ({"attachments": {"../x.png": b"x"}}, ["'../x.png'", "plain file name"]),
    ({"attachments": {"/tmp/abs.png": b"x"}}, ["'/tmp/abs.png'", "plain file name"]),
    ({"attachments": {"sub/x.png": b"x"}}, ["'sub/x.png'", "plain file name"]),
    ({"attachments": {"..": b"x"}}, ["'..'"]),
    ({"attachments": {"result.npz": b"x"}}, ["'result.npz'", "taken"]),
    ({"attachments": {"result.json": b"x"}}, ["'result.json'", "taken"]),
    ({"attachments": {"a.png": "not bytes"}}, ["'a.png'", "bytes"]),
    ({"extra": {"cost": 1.0}}, ["extra key 'cost'"]),
    ({"extra": {"status": "converged"}}, ["extra key 'status'"]),
    ({"extra": {"format": "mine"}}, ["extra key 'format'"]),
    ({"extra": {"files": {}}}, ["extra key 'files'"]),
    ({"problem": "x"}, ["problem must be a hydroilqr Problem", "str"]),
    ({"options": {"mu_init": 1.0}}, ["options must be a hydroilqr SolverOptions", "dict"]),
])
def test_save_result_refuses_what_it_could_not_read_back(tmp_path, solved, kwargs, words):
    problem, options, result = solved
    out = tmp_path / "run" / "result"
    with pytest.raises(InputError) as info:
        save_result(out, result, **{"problem": problem, "options": options, **kwargs})
    for word in words:
        assert word in str(info.value)
    assert not (tmp_path / "run").exists() and not (tmp_path / "x.png").exists()


def test_save_result_with_its_own_extra_and_attachments_reads_back(tmp_path, solved):
    problem, options, result = solved
    save_result(tmp_path, result, problem, options, extra={"example": "cart-pole-wall"},
                attachments={"figure.png": b"\x89PNG"})
    loaded = load_result(tmp_path)
    assert loaded.metadata["example"] == "cart-pole-wall"
    assert (tmp_path / "figure.png").read_bytes() == b"\x89PNG"
    assert np.array_equal(loaded.result.us, result.us)


# Item 14: convergence.png was not covered by the manifest, and two writers of one directory
# could interleave into a mixed bundle.
def test_every_file_of_a_result_is_in_its_manifest(tmp_path, solved):
    import json
    import shutil

    problem, options, result = solved
    for name, png in (("a", b"\x89PNG first"), ("b", b"\x89PNG second")):
        save_result(tmp_path / name, result, problem, options,
                    attachments={"convergence.png": png})
    listed = json.loads((tmp_path / "a" / "result.json").read_text())["files"]
    assert sorted(listed) == ["convergence.png", "result.npz"]
    load_result(tmp_path / "a")
    shutil.copy(tmp_path / "b" / "convergence.png", tmp_path / "a" / "convergence.png")
    with pytest.raises(InputError, match=r"convergence\.png does not match .*result\.json"):
        load_result(tmp_path / "a")
    (tmp_path / "a" / "convergence.png").unlink()
    with pytest.raises(InputError, match=r"convergence\.png is missing"):
        load_result(tmp_path / "a")


def test_the_solve_command_lists_its_figure(tmp_path):
    import json

    from hydroilqr.cli.app import main

    out = tmp_path / "cp"
    assert main(["solve", "cart-pole-wall", "--horizon", "5", "--max-iterations", "1",
                 "--workers", "1", "-o", str(out)]) == 0
    listed = json.loads((out / "result.json").read_text())["files"]
    assert sorted(listed) == ["convergence.png", "result.npz"]


# The writer's script: writes a bundle (a.npz, a.json, fig.png) named WHO into DIR, waiting at
# its fault-hook stage STAGE for the file WAIT (at most 3 s), touching TOUCH when it gets there.
WRITER = """
import os, signal, sys, time
from pathlib import Path
import numpy as np
import hydroilqr.storage.atomic as hio
from hydroilqr.storage.bundles import bundle_files
directory, who, stage, touch, wait = Path(sys.argv[1]), sys.argv[2], sys.argv[3], *sys.argv[4:6]
kill = len(sys.argv) > 6
def hook(at, i):
    if f"{at}:{i}" == stage:
        (directory.parent / touch).touch()
        deadline = time.monotonic() + 3.0
        while not (directory.parent / wait).exists() and time.monotonic() < deadline:
            time.sleep(0.02)
    if kill and (at, i) == ("renamed", 0):
        os.kill(os.getpid(), signal.SIGKILL)
hio._fault_hook = hook
files = bundle_files(directory, "a.npz", {"who": np.frombuffer(who.encode(), np.uint8)},
                     "a.json", {"who": who})
files[directory / "fig.png"] = who.encode()
hio.write_files_atomically(files)
(directory.parent / f"{who}-done").touch()
"""


def _bundle(directory):
    from hydroilqr.storage.bundles import read_bundle

    arrays, meta = read_bundle(directory, "a.npz", "a.json")
    assert arrays["who"].tobytes().decode() == meta["who"]
    assert (directory / "fig.png").read_bytes() == meta["who"].encode()
    return meta["who"]


def _start(*args):
    import subprocess
    import sys

    return subprocess.Popen([sys.executable, "-c", WRITER, *map(str, args)],
                            stderr=subprocess.PIPE)


def _wait_for(path, seconds=20.0):
    import time

    deadline = time.monotonic() + seconds
    while not path.exists():
        assert time.monotonic() < deadline, f"{path.name} never appeared"
        time.sleep(0.02)


def test_two_writers_of_one_directory_take_turns(tmp_path):
    """The second writer recovers before the first commits, then both commit: without a lock
    their renames interleaved (the second's npz with the first's JSON)."""
    out = tmp_path / "result"
    second = _start(out, "second", "written:0", "second-written", "first-paused")
    _wait_for(tmp_path / "second-written")
    first = _start(out, "first", "renamed:0", "first-paused", "second-done")
    for proc in (second, first):
        assert proc.wait(timeout=60) == 0, proc.stderr.read()
    assert _bundle(out) in ("first", "second")  # whole, whichever wrote last


# Bug 7: recover() could delete the temporary files of a batch committed after it had read the
# journals (here its writer dies between its first and second rename).
def test_recovery_never_deletes_a_batch_committed_meanwhile(tmp_path, monkeypatch):
    import hydroilqr.storage.atomic as hio

    out = tmp_path / "result"
    first = _start(out, "old", "none", "-", "-")
    assert first.wait(timeout=60) == 0
    writer = _start(out, "new", "written:0", "new-written", "recover-listed", "kill")
    _wait_for(tmp_path / "new-written")
    alive = hio._alive

    def slow_alive(pid, name):
        (tmp_path / "recover-listed").touch()  # the journals were read: let the writer commit
        writer.wait(timeout=60)                # ... rename one file and die
        return alive(pid, name)

    monkeypatch.setattr(hio, "_alive", slow_alive)
    hio.recover(out)
    monkeypatch.setattr(hio, "_alive", alive)
    assert writer.wait(timeout=60) == -9
    assert _bundle(out) == "new"  # rolled forward whole, not old JSON with a new npz


def test_an_mpc_run_lists_its_figures(tmp_path):
    import json

    from hydroilqr.cli.app import main
    from hydroilqr.storage.results import load_mpc

    out = tmp_path / "mpc"
    assert main(["mpc", "mini-cheetah", "--window", "2", "--resolves", "1", "--shift", "1",
                 "--max-iterations", "1", "--workers", "1", "--no-progress", "-o",
                 str(out)]) == 0
    listed = json.loads((out / "mpc.json").read_text())["files"]
    assert sorted(listed) == ["gait.png", "mpc.npz", "velocity.png"]
    load_mpc(out)
    (out / "gait.png").write_bytes(b"another figure")
    with pytest.raises(InputError, match=r"gait\.png does not match"):
        load_mpc(out)
