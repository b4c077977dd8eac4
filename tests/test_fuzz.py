"""Property-based fuzzing: arbitrary shapes, types and NaN/inf into the public constructors and
the TOML spec reader give a result or an InputError, never another exception (nor an exit).
"""

from __future__ import annotations

import dataclasses
import json
import math
import tempfile
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp
from systems import DoubleIntegrator, FloatingBodyOnGround

from hydroilqr import (
    DrakeDynamics,
    DynamicsConfig,
    InputError,
    Problem,
    QuadraticRunningCost,
    QuadraticTerminalCost,
    SolverOptions,
)
from hydroilqr.core.result import Policy
from hydroilqr.tasks.spec import problem_from_spec, read_spec

FUZZ = settings(max_examples=60, deadline=None,
                suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])

floats = st.floats(allow_nan=True, allow_infinity=True)
scalars = st.one_of(st.none(), st.booleans(), st.integers(-10**9, 10**9), floats,
                    st.text(max_size=4))
float_arrays = hnp.arrays(np.float64, hnp.array_shapes(min_dims=0, max_dims=3, max_side=5),
                          elements=floats)
anything = st.one_of(scalars, float_arrays, st.lists(scalars, max_size=5),
                     st.lists(st.lists(floats, max_size=4), max_size=4), st.dictionaries(
                         st.text(max_size=3), scalars, max_size=2))


def near(shape: tuple[int, ...], valid: np.ndarray | None = None):
    """Values of the right shape (valid, or with NaN/inf/huge entries) or anything at all."""
    good = st.just(valid) if valid is not None else hnp.arrays(
        np.float64, shape, elements=st.floats(-10, 10))
    spoiled = hnp.arrays(np.float64, shape, elements=floats)
    return st.one_of(good, spoiled, anything)


def accepts_or_input_error(build):
    try:
        build()
    except InputError as exc:
        assert "\n" not in str(exc)


@pytest.fixture(scope="module")
def systems():
    return (DrakeDynamics(DoubleIntegrator(axes=2), DynamicsConfig(0.01)),
            DrakeDynamics(FloatingBodyOnGround(), DynamicsConfig(0.01)))


@FUZZ
@given(time_step=st.one_of(floats, anything), approx=st.one_of(
    st.sampled_from(["lagged", "sap", "similar"]), anything), model=st.one_of(
    st.sampled_from(["hydroelastic", "point"]), anything), limits=st.one_of(st.booleans(),
                                                                            anything))
def test_dynamics_config(time_step, approx, model, limits):
    accepts_or_input_error(lambda: DynamicsConfig(time_step, approx, model, limits))


@FUZZ
@given(data=st.data())
def test_quadratic_costs(systems, data):
    dyn = data.draw(st.sampled_from(systems))
    space, nu = dyn.state_space, dyn.nu
    nu_arg = data.draw(st.one_of(st.just(nu), anything))
    Q = data.draw(st.one_of(near((space.ndx,)), near((space.ndx, space.ndx))))
    R = data.draw(st.one_of(near(()), near((nu,)), near((nu, nu))))
    x_nom = data.draw(st.one_of(near((space.nx,), dyn.default_state()), near((3, space.nx))))
    u_nom = data.draw(st.one_of(st.none(), near((nu,))))
    accepts_or_input_error(lambda: QuadraticRunningCost(space, nu_arg, Q, R, x_nom, u_nom))
    accepts_or_input_error(lambda: QuadraticTerminalCost(space, Q, x_nom))


@FUZZ
@given(data=st.data())
def test_problem(systems, data):
    dyn = data.draw(st.sampled_from(systems))
    space, nu, x = dyn.state_space, dyn.nu, dyn.default_state()
    running = QuadraticRunningCost(space, nu, np.ones(space.ndx), 1.0, x)
    terminal = QuadraticTerminalCost(space, np.ones(space.ndx), x)
    accepts_or_input_error(lambda: Problem(
        dyn, data.draw(near((space.nx,), x)), data.draw(st.one_of(st.integers(-3, 30), anything)),
        data.draw(st.one_of(st.just(running), anything)),
        data.draw(st.one_of(st.just(terminal), anything)),
        data.draw(st.one_of(st.none(), near((nu,)), floats)),
        data.draw(st.one_of(st.none(), near((nu,)), floats)),
        data.draw(st.one_of(st.just("name"), anything))))


@FUZZ
@given(data=st.data())
def test_policy(systems, data):
    dyn = data.draw(st.sampled_from(systems))
    space, nu, n = dyn.state_space, dyn.nu, 4
    xs = np.tile(dyn.default_state(), (n + 1, 1))
    fields = {
        "xs": data.draw(near((n + 1, space.nx), xs)),
        "us": data.draw(near((n, nu), np.zeros((n, nu)))),
        "gains": data.draw(near((n, nu, space.ndx), np.zeros((n, nu, space.ndx)))),
        "state_space": data.draw(st.one_of(st.just(space), anything)),
        "u_lower": data.draw(st.one_of(st.just(np.full(nu, -np.inf)), near((nu,)))),
        "u_upper": data.draw(st.one_of(st.just(np.full(nu, np.inf)), near((nu,)))),
        "time_step": data.draw(st.one_of(st.just(0.01), anything)),
    }
    try:
        policy = Policy(**fields)
    except InputError:
        return
    k = data.draw(st.one_of(st.integers(-2, n + 1), anything))
    x = data.draw(near((space.nx,), dyn.default_state()))
    t = data.draw(st.one_of(floats, anything))
    accepts_or_input_error(lambda: policy(k, x))
    accepts_or_input_error(lambda: policy.at_time(t, x))


@FUZZ
@given(data=st.data())
def test_solver_options(data):
    names = [f.name for f in dataclasses.fields(SolverOptions)]
    chosen = data.draw(st.lists(st.sampled_from(names), max_size=3, unique=True))
    changes = {name: data.draw(anything) for name in chosen}
    accepts_or_input_error(lambda: SolverOptions(**changes))


# -- the TOML spec ---------------------------------------------------------------------------

def toml_value(value) -> str:
    """A TOML literal for value (tables inline)."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        if math.isnan(value):
            return "nan"
        if math.isinf(value):
            return "inf" if value > 0 else "-inf"
        return repr(value)
    if isinstance(value, str):
        return json.dumps(value)
    if isinstance(value, list):
        return "[" + ", ".join(toml_value(v) for v in value) + "]"
    if isinstance(value, dict):
        return "{" + ", ".join(f"{json.dumps(k)} = {toml_value(v)}" for k, v in value.items()) + "}"
    raise TypeError(value)


toml_scalars = st.one_of(st.booleans(), st.integers(-10**6, 10**6), floats,
                         st.text(st.characters(codec="utf-8"), max_size=6))
toml_values = st.recursive(toml_scalars, lambda inner: st.one_of(
    st.lists(inner, max_size=4), st.dictionaries(st.sampled_from(["a", "frame", "shape"]),
                                                 inner, max_size=2)), max_leaves=8)
vectors = st.lists(st.floats(-5, 5), min_size=1, max_size=3)
MODEL = {"files": st.one_of(st.just(["arm.urdf"]), st.just(["missing.urdf"]), toml_values),
         "welds": st.one_of(st.just([{"frame": "base"}]), st.lists(st.fixed_dictionaries(
             {"frame": st.sampled_from(["base", "nope"])},
             optional={"xyz": st.one_of(vectors, toml_values),
                       "rpy": st.one_of(vectors, toml_values)}), max_size=2), toml_values),
         "time_step": st.one_of(st.just(0.01), toml_values),
         "ground": st.one_of(st.fixed_dictionaries(
             {}, optional={"shape": st.sampled_from(["box", "halfspace", "cone"]),
                           "modulus": st.one_of(st.just(1e6), toml_values),
                           "dissipation": toml_values, "mu_dynamic": toml_values,
                           "mu_static": toml_values}), toml_values)}
PROBLEM = {"horizon": st.one_of(st.integers(-2, 12), toml_values),
           "x0": st.one_of(st.just([0.0, 0.0]), vectors, toml_values),
           "x_nom": st.one_of(st.just([-0.5, 0.0]), toml_values),
           "Q": st.one_of(st.just([1.0, 0.1]), st.just([[1.0, 0.0], [0.0, -1.0]]), toml_values),
           "R": st.one_of(st.just(0.01), toml_values),
           "Qf": st.one_of(st.just([10.0, 1.0]), toml_values),
           "u_nom": st.one_of(st.sampled_from(["zero", "gravity", "other"]), toml_values),
           "initial_guess": st.one_of(st.sampled_from(["zero", "gravity"]), toml_values),
           "torque_limits": st.one_of(st.booleans(), toml_values)}
REQUIRED_MODEL, REQUIRED_PROBLEM = ("files", "welds"), ("x0", "Q", "Qf")


def spec_tables():
    def table(keys, required):
        return st.fixed_dictionaries({k: keys[k] for k in required},
                                     optional={k: v for k, v in keys.items() if k not in required})
    extra = st.dictionaries(st.sampled_from(["unknown", "files"]), toml_values, max_size=1)
    return st.fixed_dictionaries({"model": table(MODEL, REQUIRED_MODEL),
                                  "problem": table(PROBLEM, REQUIRED_PROBLEM)},
                                 optional={"extra": extra})


@pytest.fixture(scope="module")
def spec_dir():
    from test_model_file import ARM_URDF

    with tempfile.TemporaryDirectory() as directory:
        (Path(directory) / "arm.urdf").write_text(ARM_URDF)
        yield Path(directory)


@settings(max_examples=60, deadline=None,
          suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])
@given(spec=spec_tables())
def test_spec_structure(spec_dir, spec):
    lines = []
    for name, table in spec.items():
        lines.append(f"[{name}]")
        lines += [f"{json.dumps(k)} = {toml_value(v)}" for k, v in table.items()]
    path = spec_dir / "problem.toml"
    path.write_text("\n".join(lines) + "\n")
    accepts_or_input_error(lambda: problem_from_spec(read_spec(path), horizon=None))


@FUZZ
@given(content=st.one_of(st.binary(max_size=200), st.text(max_size=200).map(
    lambda s: s.encode("utf-8", "surrogatepass"))))
def test_spec_bytes(spec_dir, content):
    path = spec_dir / "raw.toml"
    path.write_bytes(content)
    accepts_or_input_error(lambda: read_spec(path))


def test_zero_quaternion_is_an_input_error(systems):
    dyn = systems[1]  # floating base: x = [quaternion, position, hinge, v]
    space, x = dyn.state_space, dyn.default_state()
    bad = x.copy()
    bad[space.quaternion_starts[0]:space.quaternion_starts[0] + 4] = 0.0
    with pytest.raises(InputError, match="zero quaternion"):
        QuadraticRunningCost(space, dyn.nu, np.ones(space.ndx), 1.0, bad)
    with pytest.raises(InputError, match="zero quaternion"):
        QuadraticTerminalCost(space, np.ones(space.ndx), bad)
    running = QuadraticRunningCost(space, dyn.nu, np.ones(space.ndx), 1.0, x)
    terminal = QuadraticTerminalCost(space, np.ones(space.ndx), x)
    with pytest.raises(InputError, match="zero quaternion"):
        Problem(dyn, bad, 3, running, terminal)


@FUZZ
@given(key=st.sampled_from(["x0", "x_nom", "Q", "Qf", "R", "initial_guess"]),
       poison=st.one_of(st.booleans(), st.text(st.characters(min_codepoint=32, max_codepoint=126),
                                               max_size=4)),
       at=st.integers(0, 1))
def test_spec_arrays_with_a_boolean_or_string_are_refused(spec_dir, key, poison, at):
    """numpy would read True as 1 and "0.5" as 0.5: the spec refuses both, naming the key."""
    arrays = {"x0": [0.0, 0.0], "x_nom": [-0.5, 0.0], "Q": [1.0, 0.1], "Qf": [10.0, 1.0],
              "R": [0.01], "initial_guess": [0.0]}
    values = list(arrays[key])
    values[min(at, len(values) - 1)] = poison
    arrays[key] = values
    lines = ['[model]', 'files = ["arm.urdf"]', 'welds = [{ frame = "base" }]', '[problem]',
             "horizon = 3", *(f"{k} = {toml_value(v)}" for k, v in arrays.items())]
    path = spec_dir / "poisoned.toml"
    path.write_text("\n".join(lines) + "\n")
    with pytest.raises(InputError, match=f"{key} must be numeric"):
        problem_from_spec(read_spec(path))
