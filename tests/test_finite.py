"""Non-finite states and inputs never reach Drake, which would abort the interpreter."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np
import pytest
from pydrake.common import FindResourceOrThrow
from pydrake.multibody.parsing import Parser
from systems import DoubleIntegrator, FloatingBodyOnGround

from hydroilqr import (
    ILQR,
    DrakeDynamics,
    DynamicsConfig,
    DynamicsError,
    InputError,
    Problem,
    QuadraticRunningCost,
    QuadraticTerminalCost,
    SolverOptions,
)
from hydroilqr.cli.app import main
from hydroilqr.storage.results import load_result, save_result


@dataclass(frozen=True)
class Acrobot:
    """Drake's acrobot: one actuated elbow, no effort limit."""

    def __call__(self, plant, scene_graph) -> None:
        del scene_graph
        Parser(plant).AddModels(
            FindResourceOrThrow("drake/examples/acrobot/Acrobot_no_collision.urdf"))
        plant.WeldFrames(plant.world_frame(), plant.GetFrameByName("base_link"))


@pytest.fixture(scope="module")
def floating():
    return DrakeDynamics(FloatingBodyOnGround(), DynamicsConfig(0.01))


@pytest.mark.parametrize("call", ["step", "step_raw", "step_autodiff", "contact_results"])
@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
def test_non_finite_state_or_input_is_a_dynamics_error(floating, call, bad):
    x, u = floating.default_state(), np.zeros(floating.nu)
    x[6] = 0.2
    state = x.copy()
    state[8] = bad
    with pytest.raises(DynamicsError, match="state has NaN or inf"):
        getattr(floating, call)(state, u)
    with pytest.raises(DynamicsError, match="input has NaN or inf"):
        getattr(floating, call)(x, np.full(floating.nu, bad))
    getattr(floating, call)(x, u)  # the system still works afterwards


@pytest.mark.parametrize("call", ["step", "step_autodiff", "contact_results"])
def test_wrongly_sized_state_or_input_is_an_input_error(floating, call):
    x, u = floating.default_state(), np.zeros(floating.nu)
    for bad_x, bad_u in ((x[:-1], u), (np.append(x, 0.0), u), (x, np.zeros(floating.nu + 1)),
                         (x, np.zeros((1, floating.nu))), (["a"] * floating.nx, u)):
        with pytest.raises(InputError):
            getattr(floating, call)(bad_x, bad_u)


def test_overflowing_step_is_a_dynamics_error():
    dyn = DrakeDynamics(DoubleIntegrator(), DynamicsConfig(0.01))
    with pytest.raises(DynamicsError, match="produced NaN or inf"):
        dyn.step(np.array([0.0, 1e308]), np.array([1e308]))
    with pytest.raises(DynamicsError):
        dyn.rollout(np.zeros(2), np.full((3, 1), np.nan))


def test_init_from_a_result_with_huge_inputs_is_a_one_line_error(tmp_path, capsys):
    first, second = tmp_path / "first", tmp_path / "second"
    assert main(["solve", "cart-pole-wall", "--horizon", "10", "--workers", "1",
                 "--option", "max_iterations=1", "-o", str(first)]) == 0
    loaded = load_result(first)
    save_result(first, dataclasses.replace(loaded.result,
                                           us=np.full_like(loaded.result.us, 1e300)))
    capsys.readouterr()
    assert main(["solve", "cart-pole-wall", "--horizon", "10", "--workers", "1",
                 "--init", str(first), "-o", str(second)]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("hydroilqr: error:") and "NaN or inf" in err and "\n" not in err
    assert not second.exists()


def test_diverging_line_search_trials_are_rejected_not_fatal():
    # Nearly free torque and a heavy terminal weight: the paper's unregularized iLQR proposes
    # full steps whose rollouts overflow; each must be a rejected trial (Drake used to abort).
    dyn = DrakeDynamics(Acrobot(), DynamicsConfig(0.05))
    assert not np.isfinite(dyn.u_upper).any()
    x_nom = np.array([np.pi, 0.0, 0.0, 0.0])
    problem = Problem(
        dyn, x0=np.zeros(4), horizon=40,
        running_cost=QuadraticRunningCost(dyn.state_space, dyn.nu, Q=np.zeros((4, 4)), R=1e-9,
                                          x_nom=x_nom),
        terminal_cost=QuadraticTerminalCost(dyn.state_space, Qf=1e6 * np.eye(4), x_nom=x_nom))
    options = dataclasses.replace(SolverOptions.vanilla(), max_iterations=6)
    with np.errstate(over="ignore", invalid="ignore"):
        result = ILQR(options).solve(problem)
    assert np.isfinite(result.cost) and result.cost < result.initial_cost
    assert np.all(np.isfinite(result.xs)) and np.all(np.isfinite(result.us))
    assert any(r.line_search_trials > 1 for r in result.history)
