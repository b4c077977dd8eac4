"""Worker processes never fork a threaded parent and die with it, whatever kills it."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import numpy as np
import pytest

from hydroilqr.core.errors import InputError
from hydroilqr.parallel.pool import WorkerPool, default_start_method

pytestmark = pytest.mark.skipif(not Path("/proc/self/stat").exists(), reason="needs /proc")

# A solve that keeps its two workers busy until killed; says when they are up.
SOLVER_SCRIPT = textwrap.dedent("""
    from hydroilqr import ILQR, SolverOptions
    from hydroilqr.tasks.cart_pole_wall import make_problem

    if __name__ == "__main__":
        problem = make_problem(horizon=60)
        options = SolverOptions(workers=2, max_iterations=200, derivative_method="forward",
                                pool_min_work=0)
        with ILQR(options) as solver:
            solver.pool.warm_up(problem.dynamics)
            print("ready", flush=True)
            while True:
                solver.solve(problem)
""")


def _parent_of(pid: int) -> int | None:
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return None
    return int(stat.rsplit(")", 1)[1].split()[1])


def _descendants(root: int) -> set[int]:
    parents = {}
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit() and (ppid := _parent_of(int(entry.name))) is not None:
            parents[int(entry.name)] = ppid
    found, frontier = set(), {root}
    while frontier:
        frontier = {p for p, pp in parents.items() if pp in frontier} - found
        found |= frontier
    return found


def _alive(pid: int) -> bool:
    """True while ``pid`` exists and is not a zombie."""
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return False
    return state != "Z"


def _wait_gone(pids: set[int], timeout: float = 10.0) -> set[int]:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        left = {p for p in pids if _alive(p)}
        if not left:
            return left
        time.sleep(0.1)
    return {p for p in pids if _alive(p)}


def _processes_of(proc: subprocess.Popen, count: int, timeout: float = 60.0) -> set[int]:
    """Waits until ``proc`` has at least ``count`` descendant processes; returns them."""
    deadline = time.monotonic() + timeout
    helpers: set[int] = set()
    while len(helpers) < count and time.monotonic() < deadline and proc.poll() is None:
        time.sleep(0.2)
        helpers = _descendants(proc.pid)
    return helpers


@pytest.mark.parametrize("sig", [signal.SIGKILL, signal.SIGTERM])
def test_workers_die_with_a_killed_solver(tmp_path, sig):
    script = tmp_path / "solve_forever.py"
    script.write_text(SOLVER_SCRIPT)
    proc = subprocess.Popen([sys.executable, str(script)], stdout=subprocess.PIPE,
                            stderr=subprocess.DEVNULL, text=True)
    try:
        assert proc.stdout.readline().strip() == "ready"
        helpers = _descendants(proc.pid)  # the workers and, under forkserver, the fork server
        assert len(helpers) >= 2
        time.sleep(0.5)  # mid-solve
        os.kill(proc.pid, sig)  # by pid; the Popen object is not waited on: a zombie parent
        assert _wait_gone(helpers) == set()
    finally:
        proc.kill()
        proc.wait()


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT])
def test_cli_signal_writes_the_best_so_far_and_shuts_the_pool_down(tmp_path, sig):
    # Issue 21, item 4: a real solve stopped by SIGTERM (or Ctrl-C) leaves a loadable result,
    # status interrupted, with the policy of its trajectory; then exits 143 (130).
    from hydroilqr.storage.results import load_result

    out = tmp_path / "out"
    proc = subprocess.Popen(
        [sys.executable, "-m", "hydroilqr.cli", "solve", "cart-pole-wall", "--workers", "2",
         "--option", "max_iterations=500", "--option", "rel_cost_tolerance=0", "--option",
         "pool_min_work=0", "-o", str(out)],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        helpers = _processes_of(proc, 2)
        assert len(helpers) >= 2, proc.poll()
        time.sleep(1.0)
        proc.send_signal(sig)
        stdout, err = proc.communicate(timeout=60)
        assert proc.returncode == 128 + sig, err
        assert "Traceback" not in err, err
        assert "interrupted" in err
        assert _wait_gone(helpers) == set()
        loaded = load_result(out)
        result = loaded.result
        assert result.status.value == "interrupted" and '"interrupted"' in stdout
        assert 0 < result.iterations < 500 * 2 and result.cost < result.initial_cost
        assert {m["status"] for m in result.members} <= {"interrupted", "converged",
                                                          "cancelled", "stalled"}
        gains = loaded.policy().gains
        assert gains.shape == (result.us.shape[0], 1, 4) and np.any(gains != 0.0)
    finally:
        proc.kill()
        proc.wait()


def test_cli_second_signal_exits_at_once_writing_nothing(tmp_path):
    out = tmp_path / "out"
    proc = subprocess.Popen(
        [sys.executable, "-m", "hydroilqr.cli", "solve", "kinova-ball", "--workers", "2",
         "--option", "max_iterations=500", "-o", str(out)],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        helpers = _processes_of(proc, 2)
        assert len(helpers) >= 2, proc.poll()
        time.sleep(1.0)
        proc.send_signal(signal.SIGTERM)
        # Far enough apart that the two are not one: a signal that arrives while the first is
        # still pending (the main thread inside a long Drake call, on a loaded machine) merges
        # with it, and the solve then writes its best so far as after one.
        time.sleep(0.5)
        proc.send_signal(signal.SIGTERM)
        _, err = proc.communicate(timeout=60)
        assert proc.returncode == 128 + signal.SIGTERM, err
        assert "Traceback" not in err, err
        assert _wait_gone(helpers) == set()
        assert not out.exists() or not any(out.iterdir())
    finally:
        proc.kill()
        proc.wait()


def test_pool_never_forks_by_default():
    assert default_start_method() in ("forkserver", "spawn")
    with WorkerPool(1) as pool:
        assert pool.executor._mp_context.get_start_method() == default_start_method()
        pid = pool.executor.submit(os.getpid).result()
        # A forkserver worker is the fork server's child, a spawn worker ours; never a fork.
        assert pid != os.getpid()


def test_pool_rejects_bad_sizes_and_methods():
    for bad in (0, -1, True, 2.0, "2"):
        with pytest.raises(InputError, match="workers"):
            WorkerPool(bad)
    with pytest.raises(InputError, match="start method"):
        WorkerPool(1, start_method="teleport")


def test_cli_restores_the_callers_sigterm_handler(tmp_path):
    from hydroilqr.cli.app import main

    before = signal.getsignal(signal.SIGTERM)
    assert main(["solve", "cart-pole-wall", "--horizon", "3", "--workers", "1",
                 "--option", "max_iterations=1", "-o", str(tmp_path / "out")]) == 0
    assert signal.getsignal(signal.SIGTERM) is before


# A newcomer's script: no __main__ guard, two workers, a tiny cart-pole solve.
UNGUARDED_SCRIPT = textwrap.dedent("""
    from hydroilqr import ILQR, SolverOptions
    from hydroilqr.tasks.cart_pole_wall import make_problem

    problem = make_problem(horizon=5)
    with ILQR(SolverOptions(workers=2, max_iterations=2)) as solver:
        result = solver.solve(problem)
    print("solved", result.cost)
""")

# The same under a guard written the other way round, the solve inside a function.
GUARDED_SCRIPT = textwrap.dedent("""
    from hydroilqr import ILQR, SolverOptions
    from hydroilqr.tasks.cart_pole_wall import make_problem


    def main():
        problem = make_problem(horizon=5)
        with ILQR(SolverOptions(workers=2, max_iterations=2, pool_min_work=0)) as solver:
            solver.pool.warm_up(problem.dynamics)
            result = solver.solve(problem)
        print("solved", result.cost)


    if "__main__" == __name__:
        main()
""")


def _marked_processes(marker: str) -> set[int]:
    """Live processes whose environment carries ``marker`` (a script's and all it started)."""
    found = set()
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            environ = (entry / "environ").read_bytes()
        except OSError:
            continue
        if marker.encode() in environ.split(b"\0") and _alive(int(entry.name)):
            found.add(int(entry.name))
    return found


def _run_script(tmp_path: Path, name: str, text: str) -> tuple[subprocess.CompletedProcess, str]:
    script = tmp_path / name
    script.write_text(text)
    marker = f"HYDROILQR_TEST_SCRIPT={name}-{os.getpid()}-{time.monotonic_ns()}"
    key, value = marker.split("=", 1)
    proc = subprocess.run([sys.executable, str(script)], capture_output=True, text=True,
                          timeout=300, cwd=tmp_path, env={**os.environ, key: value})
    return proc, marker


def test_unguarded_script_gets_a_one_line_error_and_leaves_no_workers(tmp_path):
    proc, marker = _run_script(tmp_path, "newcomer.py", UNGUARDED_SCRIPT)
    assert proc.returncode == 1, proc.stderr
    last = proc.stderr.strip().splitlines()[-1]
    assert last.startswith("hydroilqr.core.errors.InputError: newcomer.py line 6 "), proc.stderr
    assert "put the script's code under `if __name__ == '__main__':`" in last
    assert "BrokenProcessPool" not in proc.stderr and "RuntimeError" not in proc.stderr
    assert "solved" not in proc.stdout
    assert _wait_gone(_marked_processes(marker)) == set()


def test_guarded_script_solves_with_workers(tmp_path):
    proc, marker = _run_script(tmp_path, "guarded.py", GUARDED_SCRIPT)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.startswith("solved "), proc.stdout
    assert _wait_gone(_marked_processes(marker)) == set()


def test_a_running_batch_sees_its_cancel_and_no_other(tmp_path):
    from systems import wait_for_cancel

    with WorkerPool(2) as pool:
        first, second = pool.batch(), pool.batch()
        assert 0 < first < second
        started = [tmp_path / "a", tmp_path / "b"]
        futures = [pool.executor.submit(wait_for_cancel, b, str(p), t)
                   for b, p, t in ((first, started[0], 20.0), (second, started[1], 1.0))]
        deadline = time.monotonic() + 30
        while not all(p.exists() for p in started) and time.monotonic() < deadline:
            time.sleep(0.01)
        pool.cancel(first)
        assert futures[0].result(timeout=30) is True  # stopped early, while running
        assert futures[1].result(timeout=30) is False  # another batch runs on


def _drake_log_level() -> int:
    import logging

    return logging.getLogger("drake").getEffectiveLevel()


def test_workers_leave_drakes_model_warnings_to_the_owner():
    """A worker rebuilds the owner's system, so Drake's parse warnings would print once per
    worker (in logging's raw form) after the owner's own one-line report."""
    import logging

    with WorkerPool(2) as pool:
        levels = [f.result() for f in [pool.executor.submit(_drake_log_level) for _ in range(2)]]
    assert levels == [logging.ERROR, logging.ERROR]
    assert logging.getLogger("drake").getEffectiveLevel() < logging.ERROR  # the owner's kept
