"""Parallel derivatives and line search give the serial results bit for bit."""

import itertools
import pickle

import numpy as np
import pytest
from systems import FloatingBodyOnGround

from hydroilqr import ILQR, DrakeDynamics, DynamicsConfig, SolverOptions, make_differentiator
from hydroilqr.derivatives.parallel import ParallelDifferentiator
from hydroilqr.parallel.chunks import balanced_chunks, contiguous_chunks, guided_chunks
from hydroilqr.parallel.pool import WorkerPool
from hydroilqr.tasks.cart_pole_wall import make_problem


def test_contiguous_chunks_cover_everything_in_order():
    for count in (1, 5, 99):
        for parts in (1, 2, 3, 8, 200):
            chunks = contiguous_chunks(count, parts)
            assert chunks[0][0] == 0 and chunks[-1][1] == count
            assert all(a[1] == b[0] for a, b in itertools.pairwise(chunks))
            assert len(chunks) == min(parts, count)


def test_guided_chunks_decrease_and_cover_everything_in_order():
    costs = np.ones(40)
    costs[10:20] = 10.0  # a contact phase
    for parts in (1, 2, 3, 8):
        chunks = guided_chunks(costs, parts)
        assert chunks[0][0] == 0 and chunks[-1][1] == 40
        assert all(a[1] == b[0] and a[0] < a[1] for a, b in itertools.pairwise(chunks))
        # A piece is at most half the fair share of what is left (or an eighth of the whole's),
        # unless it is a single knot.
        for a, b in chunks:
            share = max(costs[a:].sum() / (2 * parts), costs.sum() / (8 * parts))
            assert costs[a:b].sum() <= share or b == a + 1
        assert len(chunks) <= 8 * parts + 10
    assert guided_chunks(np.ones(3), 8) == [(0, 1), (1, 2), (2, 3)]
    # balanced_chunks makes one piece per worker of about equal cost.
    halves = balanced_chunks(costs, 2)
    assert len(halves) == 2 and abs(costs[: halves[0][1]].sum() - costs.sum() / 2) <= 10


def test_dynamics_pickle_as_recipe_and_rebuild():
    dyn = DrakeDynamics(FloatingBodyOnGround(), DynamicsConfig(0.01))
    clone = pickle.loads(pickle.dumps(dyn))
    # A process keeps one system per recipe: unpickling again gives the same cached copy.
    assert clone.recipe == dyn.recipe and pickle.loads(pickle.dumps(dyn)) is clone
    x = dyn.default_state()
    x[6] = 0.3
    assert np.array_equal(clone.step(x, np.zeros(1)), dyn.step(x, np.zeros(1)))


@pytest.fixture(scope="module")
def pools():
    made = {n: WorkerPool(n) for n in (1, 2, 3)}
    yield made
    for pool in made.values():
        pool.close()


@pytest.mark.parametrize("method", ["autodiff", "forward", "central"])
def test_parallel_jacobians_equal_serial(pools, method):
    dyn = DrakeDynamics(FloatingBodyOnGround(), DynamicsConfig(0.01))
    x0 = dyn.default_state()
    x0[6] = 0.045  # resting on the ground, in contact
    us = np.sin(np.arange(12))[:, None] * 0.3
    xs = dyn.rollout(x0, us)
    serial = make_differentiator(method)
    A, B = serial.jacobians(dyn, xs, us)
    for (workers, pool), split in itertools.product(pools.items(), ("guided", "balanced")):
        parallel = ParallelDifferentiator(serial, pool, split=split)
        for call in range(2):  # the second call splits by the cost measured in the first
            Ap, Bp = parallel.jacobians(dyn, xs, us)
            assert np.array_equal(A, Ap) and np.array_equal(B, Bp), (workers, call)
        assert parallel._cost.shape == (12,) and np.all(parallel._cost > 0)  # every knot timed
        split_by = guided_chunks if split == "guided" else balanced_chunks
        parallel._cost = np.arange(1.0, 13.0)  # as if these had been measured
        assert parallel.chunks(np.arange(12), workers) == split_by(parallel._cost, workers)
        # Knots already timed (a receding horizon's next window covers some) split by them ...
        assert parallel.chunks(np.arange(6, 12), workers) == split_by(parallel._cost[6:],
                                                                      workers)
        # ... and a call with knots not timed yet into equal counts.
        assert parallel.chunks(np.arange(10, 14), workers) == contiguous_chunks(4, 2 * workers)
    Ak, Bk = ParallelDifferentiator(serial, pools[2]).jacobians(dyn, xs, us, knots=[3, 4, 9])
    assert np.array_equal(Ak, A[[3, 4, 9]]) and np.array_equal(Bk, B[[3, 4, 9]])


def test_parallel_solve_equals_serial(pools):
    problem = make_problem(horizon=60)
    options = SolverOptions(max_iterations=15, derivative_method="forward", pool_min_work=0)
    serial = ILQR(options).solve(problem)
    assert any(r.line_search_trials > 1 for r in serial.history)  # the parallel search is used
    for pool in pools.values():
        parallel = ILQR(options, pool=pool).solve(problem)
        assert np.array_equal(parallel.xs, serial.xs)
        assert np.array_equal(parallel.gains, serial.gains)
        assert [r.cost for r in parallel.history] == [r.cost for r in serial.history]
        assert [r.step_size for r in parallel.history] == [r.step_size for r in serial.history]


def test_solver_owns_and_closes_its_pool():
    with ILQR(SolverOptions(workers=2, max_iterations=2)) as solver:
        assert solver.pool is not None and solver.pool.size == 2
        solver.solve(make_problem(horizon=20))
    assert solver.pool is None


@pytest.mark.parametrize("method", ["central", "auto"])
def test_a_given_keypoint_differentiator_stays_outermost_with_workers(pools, method):
    """Keypoints chosen here, their Jacobians computed by the workers: as the serial keypoints
    (interpolated in between, not exact at every knot), and an inner ``auto`` decides once."""
    from hydroilqr.derivatives.keypoints import KeypointDifferentiator

    problem = make_problem(horizon=30)
    dyn = problem.dynamics
    us = np.sin(np.arange(30))[:, None] * 20
    xs = dyn.rollout(problem.x0, us)
    given = KeypointDifferentiator(make_differentiator(method), interval=4)
    solver = ILQR(SolverOptions(max_iterations=1), differentiator=given, pool=pools[2])
    A, B = solver.differentiator.jacobians(dyn, xs, us)
    if method == "central":
        serial = KeypointDifferentiator(make_differentiator("central"), interval=4)
        As, Bs = serial.jacobians(dyn, xs, us)
        assert np.array_equal(A, As) and np.array_equal(B, Bs)
    exact = make_differentiator("central").jacobians(dyn, xs, us)[0]
    assert not np.allclose(A[2], exact[2])  # interpolated between keypoints
    assert list(solver.differentiator.last_keypoints) == [0, 4, 8, 12, 16, 20, 24, 28, 29]
    assert given.inner.name == method  # the caller's object is not rewired
    assert solver.solve(problem, us).iterations == 1
