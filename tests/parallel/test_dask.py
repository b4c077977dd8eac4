"""The same work on a real dask.distributed LocalCluster gives the local results exactly."""

import numpy as np
import pytest
from systems import FloatingBodyOnGround

from hydroilqr import DrakeDynamics, DynamicsConfig, SolverOptions, make_differentiator
from hydroilqr.derivatives.parallel import ParallelDifferentiator
from hydroilqr.parallel.pool import WorkerPool
from hydroilqr.tasks.sweeps import modulus_sweep, open_executor

distributed = pytest.importorskip("distributed")


@pytest.fixture(scope="module")
def dask_executor():
    with open_executor("dask", jobs=2) as executor:
        yield executor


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
