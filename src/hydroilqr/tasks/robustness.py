"""The robustness suite: the default solver against the paper's algorithm on problems nobody
tuned for.

The cases come from a grid fixed here, in code, before any result was seen (issue 10):

- ``cart-pole-NN`` (18): the cart-pole with wall from a seeded Latin-hypercube sample
  (:data:`CART_POLE_SEED`) over the start state and the tip modulus, see :data:`CART_POLE_RANGES`.
  The ranges keep the tip sphere clear of the wall at x0 (|angle offset| <= 0.6 rad,
  cart >= -0.1 m).
- ``kinova-*`` (6): the Kinova ball with four targets none of the paper's (a shorter push, a push
  to the right, a diagonal push, a higher lift), all with torque limits, two also without.
- ``pusher-*`` (9): a planar pusher and a box, authored as a user would
  (``examples/data/pusher_box.urdf`` with its own hydroelastic properties and
  ``pusher_box.toml`` for ``solve model --spec``): 3 pusher start offsets on the box's face x 3
  box targets.
- users' files (issue 21), each solved with the options its user ran it with
  (:attr:`SuiteCase.changes`): ``acrobot-swingup``, Drake's ``Acrobot.urdf`` as shipped swung
  up from hanging over a long horizon with small running weights (no contact); ``acrobot-wall``,
  the same beside a wall its links can strike; ``push-box-*``, the worked example
  ``examples/own_robot/push_box.toml`` (a welded two-link arm pushes a *free* box: a floating
  base, quaternion and all) to its target against the wall and to one short of it (in a
  source checkout; without ``examples/`` these two are left out).

Per case, in one process and on the same worker pool: ``SolverOptions.vanilla()`` and the
default (or given) options, alternating which goes first. Each solve gives a ``solve`` record
(final cost, the task's metric, iterations, status, wall time) and each case a ``comparison``
record with ``cost_ratio = cost_default / cost_vanilla`` and ``time_ratio = time_default /
time_vanilla``; :func:`summarize` gives the suite's three figures: worst-case and median cost
ratio, and total time of each solver.
"""

from __future__ import annotations

import fnmatch
import statistics
from collections.abc import Callable, Iterable, Sequence
from contextlib import nullcontext
from dataclasses import dataclass, field, replace
from importlib.resources import files
from pathlib import Path

import numpy as np

from hydroilqr.core.errors import InputError
from hydroilqr.costs.quadratic import QuadraticRunningCost, QuadraticTerminalCost
from hydroilqr.ilqr.options import SolverOptions
from hydroilqr.model.dynamics import DrakeDynamics, DynamicsConfig
from hydroilqr.parallel.pool import WorkerPool
from hydroilqr.problem import Problem
from hydroilqr.tasks import cart_pole_wall, kinova_ball
from hydroilqr.tasks.benchmark import solve_record
from hydroilqr.tasks.spec import problem_from_spec, read_spec

CART_POLE_SEED = 20261215
CART_POLE_COUNT = 18
# (name, low, high): offsets from the paper's x0 = [0, pi + 0.5, 0, 0] are not used; the angle
# is pi + offset (positive tilts the tip towards the wall), moduli are log-uniform.
CART_POLE_RANGES: tuple[tuple[str, float, float], ...] = (
    ("cart_position", -0.1, 0.2),       # m
    ("angle_offset", -0.6, 0.6),        # rad from upright
    ("cart_velocity", -0.5, 0.5),       # m/s
    ("angular_velocity", -2.0, 2.0),    # rad/s
    ("log10_modulus", 4.0, 8.0),        # Pa
)

KINOVA_TARGETS: dict[str, kinova_ball.Scenario] = {
    "forward-short": kinova_ball.Scenario("forward-short", kinova_ball.PUSH_POSE,
                                          (0.6, 0.0, 0.1), (0.1, 0.0, 0.0)),
    "right": kinova_ball.Scenario("right", kinova_ball.PUSH_POSE, (0.6, 0.0, 0.1),
                                  (0.0, -0.15, 0.0)),
    "diagonal": kinova_ball.Scenario("diagonal", kinova_ball.PUSH_POSE, (0.6, 0.0, 0.1),
                                     (0.14, 0.1, 0.0)),
    "lift-high": kinova_ball.Scenario("lift-high", kinova_ball.WRAP_POSE, (0.155, 0.0, 0.1),
                                      (0.0, 0.0, 0.3), penalize_horizontal=False),
}
KINOVA_UNLIMITED = ("right", "lift-high")

PUSHER_SPEC = "pusher_box.toml"
PUSHER_OFFSETS = (-0.06, 0.0, 0.06)  # m: pusher start along the box's -x face (y)
PUSHER_TARGETS: dict[str, tuple[float, float]] = {  # box target (x, y), m
    "ahead": (0.2, 0.0), "ahead-left": (0.2, 0.1), "right": (0.1, -0.1),
}
PUSHER_CONTACT_X = -0.139  # m: the sphere (r 0.04) 1 mm into the box's face at x = -0.1

#: The acrobot cases: Drake's own file, a user's spec around it (dt 0.01 s; x = [shoulder,
#: elbow, their rates], hanging at 0, upright at shoulder = pi) and the options they ran it with.
ACROBOT_FILE = "drake/examples/acrobot/Acrobot.urdf"
ACROBOT_PROBLEM = {"x0": [0.0, 0.0, 0.0, 0.0], "x_nom": [float(np.pi), 0.0, 0.0, 0.0],
                   "Q": [0.01, 0.01, 0.001, 0.001], "R": 0.001, "Qf": [100.0, 100.0, 10.0, 10.0]}
ACROBOT_HORIZONS = {"acrobot-swingup": 400, "acrobot-wall": 200}
ACROBOT_WALL = {"name": "wall", "shape": "box", "size": [0.2, 1.0, 4.0], "xyz": [-1.6, 0.2, -0.5]}
USER_OPTIONS = {"max_iterations": 300, "rel_cost_tolerance": 1e-7, "stall_iterations": 20}
#: The worked example's box target x (m): against the wall (its own), and 8 cm short of it.
PUSH_BOX_TARGETS = {"wall": 0.70, "short": 0.62}

QUICK_CASES = ("cart-pole-00", "pusher-ahead-y+0.00")
QUICK_HORIZON = 20


@dataclass(frozen=True)
class SuiteCase:
    """One problem of the suite.

    Attributes:
        name: Unique case name (what ``--cases`` globs match).
        system: ``cart-pole``, ``kinova`` or ``pusher``.
        build: ``build(horizon)`` -> (problem, initial guess (N, nu)); ``horizon`` None keeps
            the case's own.
        metric: ``metric(problem, xs, us)`` -> the task's own figure (smaller is better).
        metric_name: What ``metric`` measures.
        params: The grid point, JSON-able.
        changes: ``SolverOptions`` fields the case's user ran the candidate with (fields the
            suite's caller set are kept); the paper's algorithm runs as it is.
    """

    name: str
    system: str
    build: Callable[[int | None], tuple[Problem, np.ndarray]]
    metric: Callable[[Problem, np.ndarray, np.ndarray], float]
    metric_name: str
    params: dict = field(default_factory=dict)
    changes: dict = field(default_factory=dict)


def latin_hypercube(count: int, dims: int, seed: int) -> np.ndarray:
    """(count, dims) points in [0, 1): one per stratum of each dimension, seeded."""
    rng = np.random.default_rng(seed)
    strata = np.stack([rng.permutation(count) for _ in range(dims)], axis=1)
    return (strata + rng.random((count, dims))) / count


def _cart_pole_cases(seed: int = CART_POLE_SEED, prefix: str = "cart-pole") -> list[SuiteCase]:
    unit = latin_hypercube(CART_POLE_COUNT, len(CART_POLE_RANGES), seed)
    low = np.array([r[1] for r in CART_POLE_RANGES])
    high = np.array([r[2] for r in CART_POLE_RANGES])
    cases = []
    for i, point in enumerate(low + unit * (high - low)):
        params = {name: float(v) for (name, _, _), v in zip(CART_POLE_RANGES, point, strict=True)}
        x0 = (params["cart_position"], np.pi + params["angle_offset"], params["cart_velocity"],
              params["angular_velocity"])
        modulus = 10.0 ** params["log10_modulus"]

        def build(horizon, x0=x0, modulus=modulus):
            changes = {"horizon": horizon} if horizon is not None else {}
            problem = cart_pole_wall.make_problem(x0=x0, modulus=modulus, **changes)
            return problem, np.zeros((problem.horizon, problem.nu))

        cases.append(SuiteCase(f"{prefix}-{i:02d}", "cart-pole", build,
                               lambda p, xs, us: abs(float(xs[-1, 1]) - np.pi),
                               "final_angle_error", params))
    return cases


def kinova_problem(scenario: kinova_ball.Scenario, torque_limits: bool,
                   horizon: int | None = None) -> Problem:
    """The paper's Kinova-ball problem (costs, time step, ball) with another target."""
    params = kinova_ball.KinovaBallParams(torque_limits=torque_limits)
    dynamics = DrakeDynamics(params.builder, DynamicsConfig(params.time_step))
    x0 = kinova_ball.state_of(dynamics, scenario.arm_start, scenario.ball_start)
    x_nom = kinova_ball.state_of(dynamics, scenario.arm_start, scenario.target)
    Q, Qf = kinova_ball.cost_weights(scenario)
    dt, space = params.time_step, dynamics.state_space
    running = QuadraticRunningCost(space, dynamics.nu, dt * Q, dt * 0.01 * np.eye(dynamics.nu),
                                   x_nom)
    terminal = QuadraticTerminalCost(space, Qf, x_nom)
    bounds = {} if torque_limits else {"u_lower": -np.inf, "u_upper": np.inf}
    return Problem(dynamics, x0, horizon or params.horizon, running, terminal,
                   name=f"kinova-{scenario.name}",
                   metadata={"target": scenario.target.tolist(), "torque_limits": torque_limits},
                   **bounds)


def _kinova_cases() -> list[SuiteCase]:
    cases = []
    for limits in (True, False):
        for key, scenario in KINOVA_TARGETS.items():
            if not limits and key not in KINOVA_UNLIMITED:
                continue

            def build(horizon, scenario=scenario, limits=limits):
                problem = kinova_problem(scenario, limits, horizon)
                return problem, kinova_ball.gravity_compensation(problem)

            def ball_error(problem, xs, us, scenario=scenario):
                error = kinova_ball.ball_positions(problem, xs)[-1] - scenario.target
                if not scenario.penalize_horizontal:
                    error = error * np.array([0.0, 0.0, 1.0])
                return float(np.linalg.norm(error))

            name = f"kinova-{key}" + ("" if limits else "-unlimited")
            cases.append(SuiteCase(name, "kinova", build, ball_error, "ball_error",
                                   {"target": scenario.target.tolist(),
                                    "torque_limits": limits}))
    return cases


def pusher_spec_path() -> str:
    """Path of the pusher-box TOML spec shipped with the package."""
    return str(files("hydroilqr.tasks").joinpath("data", PUSHER_SPEC))


def pusher_problem(offset: float, target: tuple[float, float],
                   horizon: int | None = None) -> tuple[Problem, np.ndarray]:
    """The pusher-box spec with the pusher at ``offset`` (m, along the face) and a box target."""
    spec = read_spec(pusher_spec_path())
    prob = dict(spec["problem"])
    x0 = list(prob["x0"])
    x0[0], x0[1] = PUSHER_CONTACT_X, offset
    x_nom = list(prob["x_nom"])
    x_nom[2], x_nom[3] = target
    prob.update(x0=x0, x_nom=x_nom)
    return problem_from_spec({**spec, "problem": prob}, horizon=horizon)


def _pusher_cases(seed: int | None = None) -> list[SuiteCase]:
    grid = [(key, target, offset) for key, target in PUSHER_TARGETS.items()
            for offset in PUSHER_OFFSETS]
    if seed is not None:  # held out: as many random offsets and targets in the grid's box
        rng = np.random.default_rng(seed)
        grid = [(f"s{seed}-{i}", (float(rng.uniform(0.1, 0.2)), float(rng.uniform(-0.1, 0.1))),
                 float(rng.uniform(-0.06, 0.06))) for i in range(len(grid))]
    cases = []
    for key, target, offset in grid:
            def build(horizon, offset=offset, target=target):
                return pusher_problem(offset, target, horizon)

            def box_error(problem, xs, us, target=target):
                return float(np.linalg.norm(xs[-1, 2:4] - np.asarray(target)))

            cases.append(SuiteCase(f"pusher-{key}-y{offset:+.2f}", "pusher", build, box_error,
                                   "box_error", {"pusher_offset": offset,
                                                 "box_target": list(target)}))
    return cases


def acrobot_problem(wall: bool, horizon: int | None = None) -> tuple[Problem, np.ndarray]:
    """Drake's acrobot file with the suite's user spec (and the wall)."""
    from hydroilqr.model.resources import drake_resource

    model = {"files": [drake_resource(ACROBOT_FILE)], "time_step": 0.01}
    if wall:
        model["bodies"] = [dict(ACROBOT_WALL)]
    name = "acrobot-wall" if wall else "acrobot-swingup"
    # The file has no contact properties; every link is compliant (a rigid pair cannot touch).
    spec = {"model": model, "contact": {"compliance": "compliant", "modulus": 1e6},
            "problem": {**ACROBOT_PROBLEM, "horizon": ACROBOT_HORIZONS[name]}}
    return problem_from_spec(spec, horizon=horizon)


def _angle_error(problem, xs, us) -> float:
    """|final (shoulder, elbow) - upright|, each angle wrapped to (-pi, pi]."""
    error = xs[-1, :2] - np.asarray(ACROBOT_PROBLEM["x_nom"][:2])
    return float(np.linalg.norm(np.angle(np.exp(1j * error))))


def _acrobot_cases() -> list[SuiteCase]:
    return [SuiteCase(name, "acrobot", lambda h, wall=wall: acrobot_problem(wall, h),
                      _angle_error, "final_angle_error", {"horizon": ACROBOT_HORIZONS[name]},
                      dict(USER_OPTIONS))
            for name, wall in (("acrobot-swingup", False), ("acrobot-wall", True))]


def push_box_spec_path() -> Path:
    """The worked example's spec in a source checkout (``examples/own_robot/push_box.toml``)."""
    return Path(__file__).resolve().parents[3] / "examples" / "own_robot" / "push_box.toml"


def push_box_problem(target_x: float, horizon: int | None = None) -> tuple[Problem, np.ndarray]:
    """The worked example with the box's target at ``target_x`` (m)."""
    spec = read_spec(push_box_spec_path())
    prob = dict(spec["problem"])
    x_nom = list(prob["x_nom"])
    x_nom[6] = target_x
    return problem_from_spec({**spec, "problem": {**prob, "x_nom": x_nom}}, horizon=horizon)


def _push_box_cases() -> list[SuiteCase]:
    if not push_box_spec_path().is_file():
        return []

    def box_error(problem, xs, us, x=0.0) -> float:
        return float(np.linalg.norm(xs[-1, 6:8] - np.array([x, 0.0])))  # the box's xy

    return [SuiteCase(f"push-box-{key}", "push-box", lambda h, x=x: push_box_problem(x, h),
                      lambda p, xs, us, x=x: box_error(p, xs, us, x), "box_error",
                      {"box_target_x": x})
            for key, x in PUSH_BOX_TARGETS.items()]


def suite_cases(holdout_seed: int | None = None) -> list[SuiteCase]:
    """Every case of the suite, in its fixed order.

    ``holdout_seed``: instead, a held-out set drawn from the same ranges with another seed (to
    check that a default chosen on the suite holds elsewhere): 18 cart-pole cases
    (``cart-pole-sSEED-NN``) and 9 pusher cases with uniform offsets and targets
    (``pusher-sSEED-N-y...``); the Kinova and users' cases are the suite's.
    """
    users = [*_acrobot_cases(), *_push_box_cases()]
    if holdout_seed is not None:
        return [*_cart_pole_cases(holdout_seed, f"cart-pole-s{holdout_seed}"), *_kinova_cases(),
                *_pusher_cases(holdout_seed), *users]
    return [*_cart_pole_cases(), *_kinova_cases(), *_pusher_cases(), *users]


def select_cases(patterns: Sequence[str] | None = None, quick: bool = False,
                 holdout_seed: int | None = None) -> list[SuiteCase]:
    """The cases whose names match any glob of ``patterns`` (all if None); ``quick``: the
    smoke-test subset; ``holdout_seed``: see :func:`suite_cases`. One-line error if nothing
    matches."""
    cases = suite_cases(holdout_seed)
    if quick:
        cases = [c for c in cases if c.name in QUICK_CASES]
    if patterns:
        chosen = [c for c in cases if any(fnmatch.fnmatchcase(c.name, p) for p in patterns)]
        if not chosen:
            among = "the --quick cases" if quick else "the cases"
            raise InputError(f"no robustness case matches {','.join(patterns)!r}; {among} "
                             f"here: {_case_names(cases)}")
        cases = chosen
    return cases


def _case_names(cases: Sequence[SuiteCase]) -> str:
    """The cases' names, as first..last (count) per system: the names a glob can match."""
    groups: dict[str, list[str]] = {}
    for case in cases:
        groups.setdefault(case.system, []).append(case.name)
    return ", ".join(names[0] if len(names) == 1 else f"{names[0]}..{names[-1]} ({len(names)})"
                     for names in groups.values())


def _solve(case: SuiteCase, label: str, problem: Problem, us0: np.ndarray,
           options: SolverOptions, pool: WorkerPool | None) -> dict:
    record, result = solve_record(case.name, label, problem, us0, options, pool)
    return {"case": case.name, "system": case.system, **record,
            "initial_cost": result.initial_cost,
            case.metric_name: case.metric(problem, result.xs, result.us),
            "metric": case.metric_name}


def compare(default: dict, vanilla: dict) -> dict:
    """The per-case comparison of two ``solve`` records (ratios are default / vanilla);
    ``time_to_vanilla_cost_s``: when the default first reached the paper's final cost (None:
    never), from its ``trace``."""
    metric = default["metric"]
    target = vanilla["cost"]
    reached = next((t for t, c in default.get("trace", ())
                    if c <= target + 1e-12 * abs(target)), None)
    return {"case": default["case"], "system": default["system"], "kind": "comparison",
            "cost_default": default["cost"], "cost_vanilla": vanilla["cost"],
            "cost_ratio": default["cost"] / vanilla["cost"],
            "time_default_s": default["time_s"], "time_vanilla_s": vanilla["time_s"],
            "time_ratio": default["time_s"] / vanilla["time_s"],
            "time_to_vanilla_cost_s": reached, "metric": metric,
            f"{metric}_default": default[metric], f"{metric}_vanilla": vanilla[metric]}


def with_case_changes(options: SolverOptions, case: SuiteCase) -> SolverOptions:
    """``options`` with the case's user options where ``options`` keeps the default."""
    default = SolverOptions()
    return replace(options, **{k: v for k, v in case.changes.items()
                               if getattr(options, k) == getattr(default, k)})


def run_suite(cases: Iterable[SuiteCase], options: SolverOptions | None = None,
              workers: int = 2, horizon: int | None = None,
              emit: Callable[[dict], None] = print) -> list[dict]:
    """Vanilla vs ``options`` (default: ``SolverOptions()``) on every case, one shared pool.

    Args:
        cases: The cases (see :func:`select_cases`).
        options: The candidate's options; its ``workers`` is replaced by the shared pool.
        workers: Processes of the pool both solvers use (1: serial, no pool).
        horizon: Overrides every case's horizon (short smoke tests).
        emit: Called with each record as it is made.

    Returns:
        The records as emitted: per case two ``solve`` records (in the order run), then
            its ``comparison``.
    """
    options = replace(options or SolverOptions(), workers=1)  # the pool carries the workers
    vanilla = SolverOptions.vanilla()
    records = []
    with WorkerPool(workers) if workers > 1 else nullcontext() as pool:
        for i, case in enumerate(cases):
            problem, us0 = case.build(horizon)
            if pool is not None:
                pool.warm_up(problem.dynamics)
            runs = [("vanilla", vanilla), ("default", with_case_changes(options, case))]
            # Alternating who goes first keeps drifts of this machine's speed out of the ratio.
            solved = {}
            for label, opts in (runs if i % 2 == 0 else runs[::-1]):
                solved[label] = _solve(case, label, problem, us0, opts, pool)
                records.append(solved[label])
                emit(solved[label])
            records.append({**compare(solved["default"], solved["vanilla"]),
                            "params": case.params})
            emit(records[-1])
    return records


def summarize(records: Iterable[dict]) -> dict:
    """The suite's figures: worst and median cost ratio, total seconds of each solver."""
    comparisons = [r for r in records if r.get("kind") == "comparison"]
    if not comparisons:
        raise InputError("no comparison records to summarize")
    ratios = [r["cost_ratio"] for r in comparisons]
    worst = max(comparisons, key=lambda r: r["cost_ratio"])
    time_default = sum(r["time_default_s"] for r in comparisons)
    time_vanilla = sum(r["time_vanilla_s"] for r in comparisons)
    reached = [r["time_to_vanilla_cost_s"] for r in comparisons
               if r.get("time_to_vanilla_cost_s") is not None]
    return {"kind": "summary", "cases": len(comparisons),
            "worst_cost_ratio": worst["cost_ratio"], "worst_case": worst["case"],
            "median_cost_ratio": statistics.median(ratios),
            "cases_worse_than_1.01": sum(r > 1.01 for r in ratios),
            "time_default_s": time_default, "time_vanilla_s": time_vanilla,
            "total_time_ratio": time_default / time_vanilla,
            "cases_reaching_vanilla_cost": len(reached),
            "time_to_vanilla_cost_s": sum(reached)}


def summary_table(records: Sequence[dict], console=None) -> None:
    """Prints the per-case comparisons and the summary as a rich table (stderr by default)."""
    from rich.console import Console
    from rich.table import Table

    if console is None:
        import sys

        # Piped stderr would default to 80 columns and truncate the case names.
        console = Console(stderr=True, width=None if sys.stderr.isatty() else 110)
    table = Table(title="robustness suite: D = default, V = vanilla")
    table.add_column("case", no_wrap=True)
    for column in ("cost V", "cost D", "cost D/V", "time V [s]", "time D [s]", "time D/V",
                   "D at V's cost [s]"):
        table.add_column(column, justify="right", no_wrap=True)
    for r in records:
        if r.get("kind") == "comparison":
            reached = r.get("time_to_vanilla_cost_s")
            table.add_row(r["case"], f"{r['cost_vanilla']:.4g}", f"{r['cost_default']:.4g}",
                          f"{r['cost_ratio']:.3f}", f"{r['time_vanilla_s']:.1f}",
                          f"{r['time_default_s']:.1f}", f"{r['time_ratio']:.2f}",
                          "never" if reached is None else f"{reached:.1f}")
    console.print(table)
    s = summarize(records)
    console.print(f"{s['cases']} cases: worst cost ratio {s['worst_cost_ratio']:.3f} "
                  f"({s['worst_case']}), median {s['median_cost_ratio']:.3f}, "
                  f"{s['cases_worse_than_1.01']} above 1.01; total time default "
                  f"{s['time_default_s']:.1f} s vs vanilla {s['time_vanilla_s']:.1f} s "
                  f"(ratio {s['total_time_ratio']:.2f}); the default reached the paper's cost "
                  f"in {s['cases_reaching_vanilla_cost']} cases, after "
                  f"{s['time_to_vanilla_cost_s']:.1f} s in all")
