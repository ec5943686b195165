"""Analytic attackers under partial information (issue 31, Build 4): what the
view-admissible analytic attacker finds against the full-knowledge oracle, per plan and view.

Attackers, on the same seeded episodes of each plan (the built-in defender):

* ``oracle``: :class:`baselines.attackers.OracleAttacker`, the audit's optimal attack with the
  whole plan (the upper bound, any view);
* :class:`baselines.attackers.view.ViewAttacker` in four variants: ``hand_back="check"``
  (it drives back to its next visible check's centre) or ``"raid"`` (it hands the robot back
  to the defender at the raid point), each without and with ``pre_position`` (``+pre``: it
  waits at the edge of the next check's disk nearest to the region where no raid fits), at
  ``attacker_view`` = each of ``--views`` (``k`` events, or ``plan``); ``best`` is the best
  variant per plan, chosen with hindsight (an upper bound on what one analytic rule gets).

Plans: every shipped plan the audit finds vulnerable, and ``--generated N`` plans of
:func:`secenv.worlds.vulnerable_world` from seed ``--first`` (a family apart from the seeds
the generalist trains and validates on). Per plan and attacker: the undetected-intrusion rate
(no alarm on the compromised robot at any step, :meth:`secenv.sim.core.SimCore.outcome`) and
the detected rate; per view, the sum over plans of the best analytic rate with a normal 95%
interval, beside the oracle's, and the plans where the best analytic attacker stays below 90%
of the oracle: where a learner with the same view has room to beat the analysis. Markdown on
stdout.

    python benchmarks/view_attackers.py [--generated 50] [--first 5000] [--episodes 200]
        [--views 1,3,plan] [--no-shipped]
"""

from __future__ import annotations

import argparse
import time
from collections.abc import Callable

import numpy as np

from baselines.attackers import OracleAttacker
from baselines.attackers.view import ViewAttacker
from secenv.env import BatchedEnv
from secenv.plan import Plan, load_plan, shipped_plans
from secenv.security import audit
from secenv.worlds import vulnerable_world

EVAL_SEED = 10**6  # the evaluation episodes of the seed study and the leaderboard
#: the ViewAttacker variants: name -> (hand_back, pre_position)
VARIANTS = {
    "check": ("check", False),
    "raid": ("raid", False),
    "check+pre": ("check", True),
    "raid+pre": ("raid", True),
}


def rates(plan: Plan, policy: Callable, view: str | int, episodes: int) -> tuple[float, float]:
    """Undetected and detected rates of ``policy`` over ``episodes`` seeded episodes."""
    env = BatchedEnv(plan=plan, batch_size=episodes, attacker_view=view)
    out = env.reset(list(range(EVAL_SEED, EVAL_SEED + episodes)))
    while not out.done.all():
        out = env.step(None, np.asarray(policy(out.attacker_obs), dtype=np.float64))
    o = env.core.outcome(env.state)
    return float(o.undetected.mean()), float((env.engaged & o.alarmed).mean())


def interval(p: np.ndarray, n: int) -> float:
    """Half-width of the normal 95% interval of a sum of independent rates ``p``, ``n``
    episodes each."""
    return float(1.96 * np.sqrt(np.sum(p * (1 - p) / n)))


def parse_view(v: str) -> str | int:
    return "plan" if v == "plan" else int(v)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--generated", type=int, default=50)
    ap.add_argument("--first", type=int, default=5000, help="first vulnerable_world seed")
    ap.add_argument("--episodes", type=int, default=200)
    ap.add_argument("--views", default="1,3,plan")
    ap.add_argument("--no-shipped", action="store_true", help="generated plans only")
    args = ap.parse_args(argv)
    views = [parse_view(v) for v in args.views.split(",")]
    t0 = time.time()
    plans: list[tuple[str, Plan]] = []
    if not args.no_shipped:
        for name in shipped_plans():
            plan = load_plan(name)
            if audit(plan).vulnerable:
                plans.append((name, plan))
    plans += [
        (f"vulnerable_world({k})", vulnerable_world(k))
        for k in range(args.first, args.first + args.generated)
    ]
    n = args.episodes
    head = ["plan", "oracle"] + [f"{h} k={v}" for v in views for h in VARIANTS]
    print(
        f"{len(plans)} plans, {n} episodes per cell (seeds from {EVAL_SEED}); "
        "undetected / detected\n"
    )
    print("| " + " | ".join(head) + " |")
    print("|" + "---|" * len(head))
    oracle = np.zeros(len(plans))
    best = {v: np.zeros(len(plans)) for v in views}
    for i, (name, plan) in enumerate(plans):
        oracle[i], od = rates(plan, OracleAttacker(plan), "plan", n)
        cells = [f"{oracle[i]:.1%} / {od:.1%}"]
        for v in views:
            for hand_back, pre in VARIANTS.values():
                att = ViewAttacker(plan, hand_back=hand_back, pre_position=pre)
                u, d = rates(plan, att, v, n)
                best[v][i] = max(best[v][i], u)
                cells.append(f"{u:.1%} / {d:.1%}")
        print(f"| `{name}` | " + " | ".join(cells) + " |", flush=True)
    print(f"\nSums over the {len(plans)} plans (undetected rates, normal 95% interval):\n")
    print(f"- oracle: {oracle.sum():.2f} ± {interval(oracle, n):.2f}")
    for v in views:
        b = best[v]
        short = [plans[i][0] for i in np.flatnonzero(b < 0.9 * oracle)]
        print(
            f"- best view-admissible analytic, k={v}: {b.sum():.2f} ± {interval(b, n):.2f} "
            f"({b.sum() / max(oracle.sum(), 1e-12):.1%} of the oracle); below 90% of the "
            f"oracle on {len(short)} plans: {', '.join(short) or 'none'}"
        )
    print(f"\ntotal {time.time() - t0:.0f} s")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
