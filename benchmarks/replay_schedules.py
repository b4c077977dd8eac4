"""Replays portfolio schedules offline on full member runs (``bench_member_runs.py``).

For each case and a candidate (its members, a cancellation rule, an iteration cap), the members
advance one iteration per round as the portfolio's do, each read off its recorded full run;
after every round the rule may cut members. The portfolio ends with the lowest cost reached;
every cut is checked against the cut member's own full run: a cut member that would have
ended lower than the portfolio's result is a *wrong cut*. Time is modelled from the recorded
seconds per iteration: a round side by side lasts its slowest member's iteration (more members
than workers share them; members side by side use the pool whatever the problem's size), a
lone member runs on the whole pool (its derivative phase ``--jacobian-speedup`` times faster)
unless the problem is below ``pool_min_work``; the paper's algorithm alone is its own full
run, on the pool where it is large enough.

The rule (issue 21): a member that is not the leader is cut once ``gap > K * max(rate *
remaining, E * expected)``, where gap is its cost above the lowest cost any member holds,
rate its mean reduction per iteration over the last ``window`` iterations, remaining the
iterations its cap leaves, expected its model's predicted reduction of the last step ("a plateau
with a large expected reduction is not a stall"); it is never applied before ``window``
iterations. With ``--stall-leader``, a leader whose last 3 iterations gained < 1 % stops once
another member has stopped (the pre-issue-21 portfolio's "stalled").

With ``--polish TOL``, every member but the paper's stops as a polishing stop would (see
:func:`polished`): the trade of median cost for time that a looser stop buys.

Usage: python benchmarks/replay_schedules.py RUNS.jsonl [RUNS2.jsonl ...] [--members a,b]
       [--K 3] [--window 3] [--E 1] [--grid] [--pool-min-work 1000] [--polish 1e-3]
Prints one JSON line per candidate (and with --cases, per case).
"""

from __future__ import annotations

import argparse
import itertools
import json
import statistics
from collections import defaultdict
from dataclasses import dataclass

import numpy as np

#: Knots x partials of each system (``ilqr.solver.problem_work``), for the pool rule.
WORK = {"cart-pole": 99 * 5, "pusher": 50 * 12, "kinova": 50 * 33, "push-box": 60 * 18}
CASE_WORK = {"acrobot-swingup": 400 * 5, "acrobot-wall": 200 * 5}


@dataclass(frozen=True)
class Rule:
    K: float = 3.0
    window: int = 3
    E: float = 1.0
    stall_leader: bool = False
    cut: bool = True
    H: int = 10**9  # iterations the pace is extrapolated over (at most those its cap leaves)
    stall_progress: float = 0.01  # a leader's gain over the window below which it stalls
    old: bool = False  # the pre-issue-21 rule instead (see simulate)
    damped_guard: bool = False  # no cut while a window step was taken at mu >= 1
    promise: bool = False  # the model's reduction per unit step (expected / eps) for E


@dataclass
class Member:
    name: str
    cost: np.ndarray  # (n + 1,) cost before iteration 1, after each
    expected: np.ndarray  # (n,)
    seconds: np.ndarray  # (n,) serial seconds per iteration
    lone: np.ndarray  # (n,) seconds on the whole pool
    n: int
    mu: np.ndarray  # (n,) regularization of each iteration
    eps: np.ndarray  # (n,) accepted step size (0: rejected)
    smallest_step: float = 1.0  # the smallest step its line search tries

    def cost_at(self, i: int) -> float:
        return float(self.cost[i])


def load(paths):
    runs = defaultdict(dict)
    for path in paths:
        for line in open(path):
            r = json.loads(line)
            runs[r["case"]][r["member"]] = r
    return runs


def polished(run: dict, tol: float, window: int) -> int:
    """Iterations ``run`` would take under a polishing stop: at the first iteration k >= window
    whose gain over the last ``window`` iterations is positive and below ``tol`` of the cost
    ``window`` iterations back (tol 0 or the paper's member: all of them)."""
    cost = [run["initial_cost"], *run["history"]["cost"]]
    if tol > 0.0 and run["member"] != "paper":
        for k in range(window, len(cost)):
            if 0.0 < cost[k - window] - cost[k] < tol * abs(cost[k - window]):
                return k
    return len(cost) - 1


def member(run: dict, cap: int, speedup: float, polish: tuple[float, int] = (0.0, 3)) -> Member:
    h = run["history"]
    n = min(polished(run, *polish), cap)
    der, back, fwd = (np.asarray(h[f"time_{p}"][:n]) for p in ("derivatives", "backward",
                                                               "forward"))
    cost = np.concatenate([[run["initial_cost"]], np.asarray(h["cost"][:n])])
    return Member(run["member"], cost, np.asarray(h["expected_reduction"][:n]),
                  der + back + fwd, der / speedup + back + fwd, n,
                  np.asarray(h["regularization"][:n]), np.asarray(h["step_size"][:n]),
                  smallest_step(run["options"]))


def smallest_step(options: dict) -> float:
    """``hydroilqr.ilqr.schedule.smallest_step`` of an options dict."""
    eps = 1.0
    while eps * options["step_decrease"] >= options["min_step"]:
        eps *= options["step_decrease"]
    return eps


def simulate(members: list[Member], rule: Rule, cap: int, pooled: bool, workers: int = 2):
    """(final cost, seconds, cuts [(member, iteration)], iterations per member)."""
    i = {m.name: 0 for m in members}
    out = {m.name: None for m in members}  # None running, else 'done'/'cut'/'stalled'
    seconds = 0.0
    cuts = []
    while True:
        running = [m for m in members if out[m.name] is None]
        if not running:
            break
        times = []
        for m in running:
            i[m.name] += 1
            k = i[m.name] - 1
            times.append(m.lone[k] if (pooled and len(running) == 1) else m.seconds[k])
            if i[m.name] >= m.n:
                out[m.name] = "done"
        if len(times) == 1:
            seconds += times[0]
        elif len(times) <= workers:
            seconds += max(times)
        else:
            seconds += max(max(times), sum(times) / workers)
        costs = {m.name: m.cost_at(i[m.name]) for m in members}
        lead = min(costs.values())
        if rule.old:
            # Once a member has stopped, one whose last 3 iterations gained < 1 % stops:
            # cancelled above the best stopped cost, else (not the paper's) converged.
            done = [costs[n] for n, v in out.items() if v == "done"]
            for m in running:
                k = i[m.name]
                if not done or out[m.name] is not None or k < 3:
                    continue
                if m.cost_at(k - 3) - costs[m.name] < 0.01 * abs(m.cost_at(k - 3)):
                    if costs[m.name] > min(done):
                        out[m.name] = "cut"
                        cuts.append((m.name, k))
                    elif m.name != "paper":
                        out[m.name] = "stalled"
            continue
        for m in running:
            if out[m.name] is not None:
                continue
            k, c = i[m.name], costs[m.name]
            damped = rule.damped_guard and np.any(m.mu[k - rule.window : k] >= 1.0)
            if rule.cut and c > lead and k >= rule.window and not damped:
                rate = (m.cost_at(k - rule.window) - c) / rule.window
                model = max(m.expected[k - 1], 0.0)
                if rule.promise:  # per unit step: taken, or (rejected) the smallest tried
                    model /= m.eps[k - 1] if m.eps[k - 1] > 0.0 else m.smallest_step
                plausible = max(rate * min(cap - k, rule.H), rule.E * model)
                if c - lead > rule.K * plausible:
                    out[m.name] = "cut"
                    cuts.append((m.name, k))
                    continue
            if (rule.stall_leader and m.name != "paper" and k >= rule.window and c <= lead
                    and any(v == "done" for v in out.values())):
                before = m.cost_at(k - rule.window)
                small = rule.stall_progress * abs(before)
                if before - c < small and rule.E * max(m.expected[k - 1], 0.0) < small:
                    out[m.name] = "stalled"
    final = min(m.cost_at(i[m.name]) for m in members)
    return final, seconds, cuts, dict(i)


def evaluate(runs, names, rule: Rule, pool_min_work: int, speedup: float, verbose=False,
             small_only=(), small_work: int = 1000, polish: tuple[float, int] = (0.0, 3)):
    ratios, wrong, t_default, t_vanilla, above, per_case = [], [], 0.0, 0.0, 0, []
    for case, ms in runs.items():
        if not all(n in ms for n in names if not n.endswith("-zero")) or "paper" not in ms:
            continue
        cap = ms["damped"]["options"]["max_iterations"] if "damped" in ms else 100
        system = ms["paper"]["system"]
        pooled = CASE_WORK.get(case, WORK.get(system, 10**9)) >= pool_min_work
        work = CASE_WORK.get(case, WORK.get(system, 10**9))
        members = [member(ms[n], cap, speedup, polish) for n in names
                   if n in ms and (n not in small_only or work < small_work)]
        final, seconds, cuts, iters = simulate(members, rule, cap, pooled)
        vanilla = member(ms["paper"], 10**9, speedup)
        v_time = float(np.sum(vanilla.lone if pooled else vanilla.seconds))
        v_cost = vanilla.cost_at(vanilla.n)
        for name, k in cuts:
            full = member(ms[name], cap, speedup, polish)
            if full.cost_at(full.n) < final * (1 - 1e-9):
                wrong.append((case, name, k, full.cost_at(full.n), final))
        ratio = final / v_cost
        ratios.append(ratio)
        above += ratio > 1.01
        t_default += seconds
        t_vanilla += v_time
        per_case.append({"case": case, "ratio": ratio, "time_ratio": seconds / v_time,
                         "cuts": cuts, "iterations": iters})
    if not ratios:
        return None
    summary = {"members": names, "rule": rule.__dict__, "cases": len(ratios),
               "median_cost_ratio": statistics.median(ratios), "worst_cost_ratio": max(ratios),
               "above_1.01": above, "wrong_cuts": len(wrong), "time_default_s": t_default,
               "time_vanilla_s": t_vanilla, "time_ratio": t_default / t_vanilla,
               "wrong": wrong[:5]}
    if verbose:
        summary["per_case"] = per_case
    return summary


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("runs", nargs="+")
    parser.add_argument("--members", default="damped,paper")
    parser.add_argument("--K", type=float, default=3.0)
    parser.add_argument("--window", type=int, default=3)
    parser.add_argument("--E", type=float, default=1.0)
    parser.add_argument("--H", type=int, default=10**9)
    parser.add_argument("--stall-leader", action="store_true")
    parser.add_argument("--stall-progress", type=float, default=0.01)
    parser.add_argument("--no-cut", action="store_true")
    parser.add_argument("--old-rule", action="store_true", help="the pre-issue-21 rule")
    parser.add_argument("--promise", action="store_true",
                        help="E weighs the model's reduction per unit step (expected / eps)")
    parser.add_argument("--damped-guard", action="store_true",
                        help="no cut while a step of the window was taken at mu >= 1")
    parser.add_argument("--pool-min-work", type=int, default=1000)
    parser.add_argument("--jacobian-speedup", type=float, default=1.8)
    parser.add_argument("--grid", action="store_true", help="every rule of a small grid")
    parser.add_argument("--cases", action="store_true", help="per-case lines too")
    parser.add_argument("--small-only", default="", help="members only on problems below "
                        "--small-work knots x partials")
    parser.add_argument("--small-work", type=int, default=1000)
    parser.add_argument("--polish", type=float, default=0.0, metavar="TOL",
                        help="members other than the paper's stop once they gain less than TOL "
                        "(relative) over --polish-window iterations")
    parser.add_argument("--polish-window", type=int, default=3)
    args = parser.parse_args()
    runs = load(args.runs)
    names = args.members.split(",")
    if args.grid:
        rules = [Rule(K, w, E, True, True, H, sp, False, False, pr)
                 for K, w, E, H, sp, pr in itertools.product(
                     (1, 2, 3, 5), (3, 5, 8), (0.1, 0.3, 1), (10, 20, 50, 10**9), (0.02, 0.03),
                     (False, True))]
    else:
        rules = [Rule(args.K, args.window, args.E, args.stall_leader, not args.no_cut, args.H,
                      args.stall_progress, args.old_rule, args.damped_guard, args.promise)]
    for rule in rules:
        summary = evaluate(runs, names, rule, args.pool_min_work, args.jacobian_speedup,
                           verbose=args.cases, small_only=tuple(filter(None,
                                                                       args.small_only.split(","))),
                           small_work=args.small_work,
                           polish=(args.polish, args.polish_window))
        print(json.dumps(summary), flush=True)


if __name__ == "__main__":
    main()
