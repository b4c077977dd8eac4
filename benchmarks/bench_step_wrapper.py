"""The per-step Python wrapper: ``DrakeDynamics.step`` against Drake's own step, interleaved.

Drake's own step is what ``step`` cannot avoid: write x and u into the context, evaluate the
discrete update, read it. ``step`` adds the input checks (Drake aborts on NaN or a wrong size),
the finiteness check of the result, its copy and the quaternion normalization. Per system, at
states along a rollout of its initial guess, the two are timed in turn (median of rounds) and
one JSON line gives both (CPU time of this thread, so the machine's other load does not count)
and the wrapper's overhead in per cent of Drake's step.

Usage: python benchmarks/bench_step_wrapper.py [--rounds 7] [--steps 300]
"""

from __future__ import annotations

import argparse
import json
import statistics
import time

import numpy as np

from hydroilqr.tasks import kinova_ball
from hydroilqr.tasks.cart_pole_wall import make_problem as cart_pole_problem
from hydroilqr.tasks.mini_cheetah.task import MiniCheetahParams, MiniCheetahTask


def _systems():
    problem = cart_pole_problem()
    yield "cart-pole", problem.dynamics, problem.x0, np.zeros((problem.horizon, problem.nu))
    problem = kinova_ball.make_problem(scenario="forward")
    yield "kinova", problem.dynamics, problem.x0, kinova_ball.gravity_compensation(problem)
    task = MiniCheetahTask(MiniCheetahParams(v_des=1.0))
    yield "mini-cheetah", task.dynamics, task.x0, task.initial_guess()


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rounds", type=int, default=7)
    parser.add_argument("--steps", type=int, default=300)
    args = parser.parse_args()
    for name, dyn, x0, us in _systems():
        xs = dyn.rollout(x0, us)
        knots = np.arange(args.steps) % len(us)
        plant, context = dyn.plant, dyn.plant_context
        port = dyn._input  # the system's own fixed input (a second FixValue would orphan it)

        def drake(port=port, plant=plant, context=context, xs=xs, us=us, knots=knots):
            for k in knots:
                plant.SetPositionsAndVelocities(context, xs[k])
                port.GetMutableData().set_value(us[k])
                plant.EvalUniquePeriodicDiscreteUpdate(context).value()

        def wrapped(dyn=dyn, xs=xs, us=us, knots=knots):
            for k in knots:
                dyn.step(xs[k], us[k])

        samples = {"drake": [], "step": []}
        for _ in range(args.rounds):
            for label, fn in (("drake", drake), ("step", wrapped)):
                # This thread's CPU seconds: other processes on a busy machine do not count.
                start = time.thread_time()
                fn()
                samples[label].append((time.thread_time() - start) / len(knots))
        drake_s, step_s = (statistics.median(samples[k]) for k in ("drake", "step"))
        print(json.dumps({"system": name, "drake_step_us": 1e6 * drake_s,
                          "step_us": 1e6 * step_s,
                          "overhead_percent": 100 * (step_s - drake_s) / drake_s}), flush=True)


if __name__ == "__main__":
    main()
