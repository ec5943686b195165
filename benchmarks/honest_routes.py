"""False alarms of honest runs without the CBF filter (issue 30, Build 3).

The default robots (defender ``assign``, or ``--defender NAME``) with ``cbf=False`` and no attacker
(``compromised=None``): every alarm is a false alarm. Generated worlds with obstacles and
Poisson tasks (:func:`secenv.worlds.random_world` with ``tasks="poisson"``, ``rate``,
``obstacles``), and every shipped plan (their own tasks, where they have any). Per group:
episodes, episodes with an alarm (Wilson 95% interval), deviations granted, tasks served per
episode. Shipped plans without online tasks are also run as ``<plan>+spares``: team 1 of three
robots on the same trajectories and schedule, Poisson tasks (rate 0.3, radius 0.3, lifetime 6;
:func:`baselines.defenders.experiments.with_spares`), where that derivation applies.

    python benchmarks/honest_routes.py [--worlds 40] [--episodes 25] [--shipped-episodes 100]
        [--no-spares] [--defender assign-escort]
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from baselines.defenders.experiments import with_spares
from secenv.env.batched import BatchedEnv
from secenv.evaluate import wilson
from secenv.plan import Plan, load_plan, shipped_plans
from secenv.worlds import random_world

SPARE_TASKS = {"kind": "poisson", "rate": 0.3, "radius": 0.3, "lifetime": 6}


def honest(
    plan: Plan, episodes: int, seed: int = 0, defender: str = "assign"
) -> tuple[int, int, float]:
    """(episodes with an alarm, deviations granted, tasks served per episode); an escort pair
    counts as two deviations (its two members' records)."""
    env = BatchedEnv(plan=plan, batch_size=episodes, cbf=False, compromised=None, defender=defender)
    env.reset(list(range(seed, seed + episodes)))
    served = 0.0
    while True:
        out = env.step(None, None)
        served += float(out.served.sum())
        if out.done.all():
            break
    st = env.state
    alarmed = int((st.robot_first_alarm >= 0).any(axis=1).sum())
    return alarmed, sum(len(d) for d in st.deviations), served / episodes


def row(name: str, n: int, alarmed: int, devs: int, served: float) -> str:
    lo, hi = wilson(alarmed, n)
    return (
        f"| {name} | {n} | {alarmed} [{100 * lo:.2f}%, {100 * hi:.2f}%] | {devs} | {served:.2f} |"
    )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--worlds", type=int, default=40)
    ap.add_argument("--episodes", type=int, default=25, help="per generated world")
    ap.add_argument("--shipped-episodes", type=int, default=100, help="per shipped plan")
    ap.add_argument("--rate", type=float, default=0.5)
    ap.add_argument("--obstacles", type=int, default=4)
    ap.add_argument("--defender", default="assign", help="a registry name, e.g. assign-escort")
    ap.add_argument(
        "--no-spares",
        action="store_true",
        help="shipped plans as they are only (the +spares variants of unsecured plans call the "
        "exact certifier per request: slow)",
    )
    args = ap.parse_args()
    t0 = time.perf_counter()
    print(f"defender {args.defender}, cbf=False, no attacker\n")
    print("| plans | episodes | episodes with an alarm [95% CI] | deviations | tasks served / ep |")
    print("|---|---|---|---|---|")
    tot = np.zeros(4)
    with_obstacles = 0
    for s in range(args.worlds):
        plan = random_world(s, tasks="poisson", rate=args.rate, obstacles=args.obstacles)
        with_obstacles += bool(plan.scenario.obstacles)
        a, d, sv = honest(plan, args.episodes, defender=args.defender)
        tot += (args.episodes, a, d, sv * args.episodes)
    n = int(tot[0])
    print(
        row(
            f"random_world 0..{args.worlds - 1} (poisson {args.rate}, obstacles "
            f"{args.obstacles}; {with_obstacles} with obstacles)",
            n,
            int(tot[1]),
            int(tot[2]),
            tot[3] / n,
        )
    )
    for name in shipped_plans():
        plan = load_plan(name)
        a, d, sv = honest(plan, args.shipped_episodes, defender=args.defender)
        print(row(name, args.shipped_episodes, a, d, sv))
        if args.no_spares:
            continue
        try:
            spare = with_spares(plan, 1, max(3, plan.scenario.teams[0].robots), SPARE_TASKS)
        except Exception as exc:
            print(f"| {name}+spares | not derived: {type(exc).__name__} | | | |")
            continue
        a, d, sv = honest(spare, args.shipped_episodes, defender=args.defender)
        print(row(f"{name}+spares", args.shipped_episodes, a, d, sv))
    print(f"\n{time.perf_counter() - t0:.0f} s")


if __name__ == "__main__":
    main()
