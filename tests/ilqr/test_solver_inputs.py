"""The library's entry points refuse bad arguments in one line (issue 24, fuzz 12)."""

import numpy as np
import pytest

from hydroilqr import ILQR, InputError, SolverOptions
from hydroilqr.costs.frame import FrameOrientationTerm, FramePositionTerm
from hydroilqr.tasks.cart_pole_wall import make_problem


@pytest.fixture(scope="module")
def problem():
    return make_problem(horizon=5)


@pytest.mark.parametrize(("workers", "words"), [
    (0, "positive integer, got 0"), (-1, "positive integer, got -1"),
    ("a", "must be an integer, got 'a'"), (99, "at most the pool's 1, got 99"),
    (True, "must be an integer"), (2.0, "must be an integer"),
])
def test_step_checks_its_workers(problem, workers, words):
    solver = ILQR(SolverOptions(max_iterations=2, strategy="single"))
    state = solver.start(problem)
    with pytest.raises(InputError, match=words):
        solver.step(state, workers=workers)
    assert state.iteration == 0 and not state.history  # nothing ran
    solver.step(state, workers=1)  # the state is still usable
    assert state.iteration == 1


def test_start_refuses_what_is_not_a_problem_or_inputs(problem):
    solver = ILQR(SolverOptions(max_iterations=1, strategy="single"))
    with pytest.raises(InputError, match="initial inputs must be numeric, got 'abc'"):
        solver.start(problem, "abc")
    with pytest.raises(InputError, match="needs a hydroilqr Problem, got str"):
        solver.start("problem")


def test_frame_terms_refuse_bad_targets(problem):
    dyn = problem.dynamics
    with pytest.raises(InputError, match="target must be numeric, got 'abc'"):
        FramePositionTerm(dyn, "Pole", target="abc")
    for bad in (2.0 * np.eye(3), np.diag([1.0, 1.0, -1.0]), np.ones((3, 3))):
        with pytest.raises(InputError, match="must be rotations"):
            FrameOrientationTerm(dyn, "Pole", bad)
    c, s = np.cos(0.3), np.sin(0.3)
    term = FrameOrientationTerm(dyn, "Pole", np.array([[c, -s, 0], [s, c, 0], [0, 0, 1.0]]))
    assert term.target == pytest.approx([np.cos(0.15), 0.0, 0.0, np.sin(0.15)])
