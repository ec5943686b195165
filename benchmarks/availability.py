"""Task service under attack (issue 30, Build 4): tasks served per episode, with and without
service confirmation.

Attackers ``honest``, ``oracle``, ``bold`` and ``no-serve`` (takes a task and does not serve
it, :class:`baselines.attackers.NoServeAttacker`) against the default robots with the defence
(defender ``assign``: service confirmed by the task at the route's arrival step, the task
offered again and the robot suspect when it was not served, and the deviation regrouping at
the earliest certified step the visit allows; ``assign-latest``: the same with the thesis's
latest regroup step; ``assign-backup``: ``assign`` and a second spare robot sent to each task
where one is free) and without it (``assign-unconfirmed``, the Ch. 6 behaviour), on
``thesis_6_6_admm`` (scripted tasks), on it with Poisson tasks (rate 0.3) and on generated task
worlds (:func:`secenv.worlds.random_world`,
Poisson tasks). Per cell: tasks served per episode with a normal 95% interval, the ratio to
the honest run on the same plan, defender and seeds, and episodes with an alarm on an honest
robot (false alarms). Markdown on stdout.

``--first-task``: instead, where the ``no-serve`` attacker's loss comes from, per generated
world (defender ``assign``): the share of episodes whose first task handed out went to the
compromised robot, and of those whose task was then never served, beside the loss per
episode (the same seeds with the honest attacker and with ``no-serve``).

``assign-escort``: ``assign`` where a team of two sends both robots to a task as an escort
pair (each the other's verifier at every step, :class:`secenv.runtime.Escort`), so an honest
member serves the task whichever of the two is compromised. ``--plans``: only these plans
(names as printed, comma-separated), for the cells a question needs.

    python benchmarks/availability.py [--episodes 1000] [--worlds 10] [--workers 2]
        [--defenders assign,assign-latest,assign-backup,assign-unconfirmed,assign-escort]
        [--plans thesis_6_6_admm,random_world(3)] [--attackers honest,no-serve] [--first-task]
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from baselines.attackers import BoldAttacker, HonestAttacker, NoServeAttacker, OracleAttacker
from baselines.defenders.experiments import with_spares
from secenv.contracts import as_attacker_policy
from secenv.env import BatchedEnv
from secenv.evaluate import evaluate
from secenv.plan import load_plan
from secenv.worlds import random_world

ATTACKERS = {
    "honest": HonestAttacker,
    "oracle": OracleAttacker,
    "bold": BoldAttacker,
    "no-serve": NoServeAttacker,
}
DEFENDERS = {
    "assign": "confirmed, earliest regroup (defence)",
    "assign-latest": "confirmed, latest regroup",
    "assign-backup": "confirmed + backup robot",
    "assign-unconfirmed": "unconfirmed, latest regroup (Ch. 6)",
    "assign-escort": "defence + escort pairs in teams of two",
}


def plans(worlds: int, rate: float, wanted: list[str] | None = None) -> dict:
    """The table's plans by name (``wanted``: only these, in this order; the others are not
    built)."""
    names = ["thesis_6_6_admm", "thesis_6_6_admm+poisson0.3"]
    names += [f"random_world({s})" for s in range(worlds)]
    if wanted:
        missing = [w for w in wanted if w not in names]
        if missing:
            raise SystemExit(f"unknown plans {missing}; choose from {names}")
        names = wanted
    base = load_plan("thesis_6_6_admm")
    out = {}
    for name in names:
        if name == "thesis_6_6_admm":
            out[name] = base
        elif name == "thesis_6_6_admm+poisson0.3":
            d = base.scenario.teams[0].robots
            out[name] = with_spares(
                base, 1, d, {"kind": "poisson", "rate": 0.3, "radius": 0.3, "lifetime": 5}
            )
        else:
            s = int(name[len("random_world(") : -1])
            out[name] = random_world(s, tasks="poisson", rate=rate, obstacles=2)
    return out


def first_task(plan, attacker, episodes: int):
    """Tasks served per episode, the compromised robots, each episode's first granted
    assignment (entry -> decision) and the final task status, for one batch of episodes."""
    policy = as_attacker_policy(attacker(plan))
    seeds = list(range(episodes))
    policy.seed_episodes(seeds)
    env = BatchedEnv(plan=plan, batch_size=episodes, defender="assign")
    out = env.reset(seeds)
    served = np.zeros(episodes)
    while not out.done.all():
        out = env.step(None, np.asarray(policy(out.attacker_obs), dtype=float))
        served += out.served.sum(axis=1)
    first: dict = {}
    for d in env.defender.decisions:
        first.setdefault(d.entry, d)
    return served, env.state.compromised.copy(), first, env.state.tasks.status.copy()


def first_task_table(worlds: int, rate: float, episodes: int) -> None:
    from secenv.sim.tasks import SERVED

    print(
        "| world | teams (robots) | honest | no-serve | ratio | first task to the compromised "
        "robot | and never served | loss / ep |\n|---|---|---|---|---|---|---|---|"
    )
    for w in range(worlds):
        plan = random_world(w, tasks="poisson", rate=rate, obstacles=2)
        honest, comp, _, _ = first_task(plan, HonestAttacker, episodes)
        denied, comp2, first, status = first_task(plan, NoServeAttacker, episodes)
        assert (comp == comp2).all()  # the same draws: the same seeds
        ids = plan.robot_ids
        to_c = np.array(
            [e in first and ids.index(first[e].robot) == comp[e] for e in range(episodes)]
        )
        lost = np.array(
            [bool(to_c[e]) and status[e, first[e].task] != SERVED for e in range(episodes)]
        )
        h, d = honest.mean(), denied.mean()
        print(
            f"| random_world({w}) | {[t.robots for t in plan.scenario.teams]} | {h:.3f} "
            f"| {d:.3f} "
            f"| {100 * d / max(h, 1e-12):.1f}% | {100 * to_c.mean():.1f}% "
            f"| {100 * lost.mean():.1f}% "
            f"| {h - d:.3f} |"
        )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--episodes", type=int, default=1000)
    ap.add_argument("--worlds", type=int, default=10)
    ap.add_argument("--rate", type=float, default=0.5)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument(
        "--defenders", default=",".join(DEFENDERS), help=f"any of {', '.join(DEFENDERS)}"
    )
    ap.add_argument("--first-task", action="store_true", help="the loss decomposition only")
    ap.add_argument("--plans", default="", help="only these plans (comma-separated names)")
    ap.add_argument(
        "--attackers", default=",".join(ATTACKERS), help=f"any of {', '.join(ATTACKERS)}"
    )
    args = ap.parse_args()
    if args.first_task:
        first_task_table(args.worlds, args.rate, args.episodes)
        return
    chosen = args.defenders.split(",")
    unknown = [d for d in chosen if d not in DEFENDERS]
    if unknown:
        ap.error(f"unknown defenders {unknown}; choose from {list(DEFENDERS)}")
    t0 = time.perf_counter()
    ps = plans(args.worlds, args.rate, args.plans.split(",") if args.plans else None)
    attackers = {k: ATTACKERS[k] for k in args.attackers.split(",")}
    if "honest" not in attackers:
        ap.error("--attackers needs honest (the ratio's reference)")
    print(
        "| plan | defender | attacker | episodes | tasks served / ep [95% CI] | vs honest | "
        "false alarms | undetected |\n|---|---|---|---|---|---|---|---|"
    )
    pooled: dict[tuple[str, str], list[float]] = {}
    for defender in chosen:
        label = DEFENDERS[defender]
        cells = evaluate(ps, attackers, args.episodes, workers=args.workers, defender=defender)
        for c in cells:
            lo, hi = c.tasks_served_ci
            print(
                f"| {c.plan} | {label} | {c.attacker} | {c.episodes} | {c.tasks_served:.3f} "
                f"[{lo:.3f}, {hi:.3f}] | {100 * c.service_ratio:.1f}% | "
                f"{100 * c.false_alarm:.1f}% | {100 * c.undetected:.1f}% |"
            )
            if c.plan.startswith("random_world"):
                acc = pooled.setdefault((label, c.attacker), [0.0, 0])
                acc[0] += c.tasks_served * c.episodes
                acc[1] += c.episodes
    print("\nGenerated worlds pooled (tasks served per episode, ratio to honest):\n")
    print(
        "| defender | attacker | episodes | tasks served / ep | vs honest |\n|---|---|---|---|---|"
    )
    for (label, att), (tot, n) in pooled.items():
        h = pooled[(label, "honest")]
        print(f"| {label} | {att} | {n} | {tot / n:.3f} | {100 * (tot / n) / (h[0] / h[1]):.1f}% |")
    print(f"\n{time.perf_counter() - t0:.0f} s")


if __name__ == "__main__":
    main()
