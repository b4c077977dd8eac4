"""The same work on a real dask.distributed LocalCluster gives the local results exactly."""

import json

import numpy as np
import pytest
from systems import FloatingBodyOnGround, hinge_problem, hinge_start

from hydroilqr import ILQR, DrakeDynamics, DynamicsConfig, SolverOptions, make_differentiator
from hydroilqr.control.receding import RecedingHorizon
from hydroilqr.control.windows import RecedingHorizonConfig
from hydroilqr.derivatives.parallel import ParallelDifferentiator
from hydroilqr.parallel.pool import WorkerPool
from hydroilqr.tasks.sweeps import dask_client, modulus_sweep

distributed = pytest.importorskip("distributed")


@pytest.fixture(scope="module")
def dask_cluster():
    """A LocalCluster of 2 single-threaded worker processes and its client."""
    with dask_client(2) as client:
        yield client


@pytest.fixture(scope="module")
def dask_executor(dask_cluster):
    return dask_cluster.get_executor()


def test_jacobians_on_dask_equal_serial(dask_executor):
    dyn = DrakeDynamics(FloatingBodyOnGround(), DynamicsConfig(0.01))
    x0 = dyn.default_state()
    x0[6] = 0.045
    us = np.cos(np.arange(10))[:, None] * 0.3
    xs = dyn.rollout(x0, us)
    serial = make_differentiator("autodiff")
    A, B = serial.jacobians(dyn, xs, us)
    pool = WorkerPool(2, executor=dask_executor)
    Ad, Bd = ParallelDifferentiator(serial, pool).jacobians(dyn, xs, us)
    assert np.array_equal(A, Ad) and np.array_equal(B, Bd)


def test_modulus_sweep_on_dask_equals_local(dask_executor):
    options = SolverOptions(max_iterations=3, derivative_method="forward")
    local = modulus_sweep([1e5, 2e6], options)
    remote = modulus_sweep([1e5, 2e6], options, executor=dask_executor)
    assert [p.cost for p in remote] == [p.cost for p in local]
    assert [p.max_overlap for p in remote] == [p.max_overlap for p in local]


def test_receding_horizon_on_dask_equals_the_local_pool(dask_executor):
    """One run's per-knot Jacobians and line-search trials sent to the cluster: the windows
    come out as on local worker processes and serially, with reuse across resolves."""
    config = RecedingHorizonConfig(window=8, shift=2, resolves=3, max_iterations=3)
    options = SolverOptions(derivative_method="autodiff", workers=2)
    runs = {}
    for name, pool in (("dask", WorkerPool(2, executor=dask_executor)), ("local", None),
                       ("serial", "serial")):
        opts = SolverOptions(derivative_method="autodiff") if pool == "serial" else options
        with ILQR(opts, pool=None if pool == "serial" else pool) as solver:
            runs[name] = RecedingHorizon(solver, hinge_problem, config).run(*hinge_start())
    for name in ("local", "serial"):
        for field in ("xs", "us", "gains"):
            np.testing.assert_array_equal(getattr(runs["dask"], field),
                                          getattr(runs[name], field))
    assert [s.reused for s in runs["dask"].stats] == [0, 6, 6]


def _run_on_dask_and_locally(main, command, dask_cluster, tmp_path, capsys) -> str:
    """Runs the CLI ``command`` on the cluster (into tmp_path/dask) and on the local pool
    (tmp_path/local); returns the scheduler's address."""
    address = dask_cluster.scheduler.address
    assert main([*command, "--executor", "dask", "--scheduler", address, "-o",
                 str(tmp_path / "dask")]) == 0
    assert main([*command, "-o", str(tmp_path / "local")]) == 0
    capsys.readouterr()
    return address


def test_cli_mpc_on_a_dask_scheduler_equals_local(dask_cluster, tmp_path, capsys):
    from hydroilqr.cli.app import main

    common = ("mpc", "mini-cheetah", "--window", "6", "--resolves", "2", "--shift", "2",
              "--iterations-per-resolve", "2", "--derivatives", "forward", "--no-progress",
              "--workers", "2")
    address = _run_on_dask_and_locally(main, common, dask_cluster, tmp_path, capsys)
    dask, local = (np.load(tmp_path / name / "mpc.npz") for name in ("dask", "local"))
    for key in ("xs", "us", "gains"):
        np.testing.assert_array_equal(dask[key], local[key])
    assert json.loads((tmp_path / "dask" / "mpc.json").read_text())["executor"] == "dask"
    bad = tmp_path / "bad"
    code = main([*common, "--executor", "dask", "--scheduler", "tcp://127.0.0.1:9", "-o",
                 str(bad)])
    err = capsys.readouterr().err
    assert code == 2 and "cannot reach the Dask scheduler" in err, err
    assert len(err.strip().splitlines()) == 1 and not bad.exists()
    code = main([*common, "--scheduler", address, "-o", str(bad)])
    err = capsys.readouterr().err
    assert code == 2 and "--scheduler needs --executor dask" in err and not bad.exists()


def test_cli_solve_on_a_dask_scheduler_equals_local(dask_cluster, tmp_path, capsys):
    """The default portfolio's members run side by side on the cluster's workers as on the
    local pool's: the same trajectory, gains and winner."""
    from hydroilqr.cli.app import main

    common = ("solve", "cart-pole-wall", "--horizon", "20", "--max-iterations", "6",
              "--workers", "2")
    address = _run_on_dask_and_locally(main, common, dask_cluster, tmp_path, capsys)
    dask, local = (np.load(tmp_path / name / "result.npz") for name in ("dask", "local"))
    for key in ("xs", "us", "gains", "feedforward", "history_cost"):
        np.testing.assert_array_equal(dask[key], local[key])
    meta = {name: json.loads((tmp_path / name / "result.json").read_text())
            for name in ("dask", "local")}
    assert meta["dask"]["executor"] == "dask" and meta["local"]["executor"] == "local"
    assert meta["dask"]["member"] == meta["local"]["member"]
    bad = tmp_path / "bad"
    code = main([*common, "--scheduler", address, "-o", str(bad)])
    err = capsys.readouterr().err
    assert code == 2 and "--scheduler needs --executor dask" in err and not bad.exists()


def test_a_second_local_cluster_starts_without_a_port_warning(dask_cluster):
    """Two runs on one machine each start a LocalCluster: the second must not fight the first
    for the HTTP port (distributed warned 'Port 8787 is already in use')."""
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("error")
        with dask_client(1) as client:
            assert client.submit(sum, [1, 2]).result() == 3
