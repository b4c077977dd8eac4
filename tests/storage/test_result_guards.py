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
