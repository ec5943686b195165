"""Learned robots against the built-in defender, with scripted and learned attackers.

For each world (``--worlds``: shipped plans by name, ``random:K`` for the generated world of
seed ``K``, ``secenv.worlds.random_world(K, tasks="poisson", teams=2, robots_per_team=2)``):

1. the robots are trained with MAPPO (TorchRL; :mod:`baselines.defenders.mappo`: a shared
   actor, a centralized critic), one run per seed of ``--seeds``, against the oracle;
2. for every defender, the built-in ``AssignmentDefender`` and each learned run, a PPO attacker
   is trained against exactly those robots (:func:`baselines.attackers.ppo.train` with
   ``robots=``; the project's default attacker settings: chain filter, aim prior, validation),
   ``--attacker-timesteps`` steps;
3. every defender plays ``--episodes`` episodes against each attacker: ``honest``, ``oracle``,
   ``bold`` and ``learned`` (the PPO attacker trained against it), the same seeds for every
   cell (:func:`secenv.evaluate.rollout.run_batch` with ``robots=``).

Per cell it prints:

* tasks served per episode;
* information: the softmin over the field points of the final information (eq. 2.4 summed over
  the episode: the planner's objective), per episode;
* false alarms: the share of episodes with an alarm naming a robot the attacker did not drive
  (:func:`secenv.evaluate.metrics.cell_metrics`);
* attacks: the share of episodes in which the attacker drove its robot; detected: those with
  an alarm naming the compromised robot;
* undetected intrusions: the share of episodes where the compromised robot entered a forbidden
  region and no alarm named it at any step (:meth:`secenv.sim.core.SimCore.outcome`).

Learned rows give the mean and the range over the training seeds. Every number comes from this
run; rows are also written to ``--out``/rows.jsonl as they come.

    .venv/bin/python benchmarks/learned_defenders.py [--worlds thesis_6_6_admm,random:0]
        [--seeds 3] [--iterations 40] [--attacker-timesteps 100000] [--episodes 1000]
    .venv/bin/python benchmarks/learned_defenders.py --report runs/learned_defenders/rows.jsonl ...

``--report`` prints the table of rows files written before (worlds run in separate processes
side by side), and runs nothing.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
import time
from pathlib import Path

import numpy as np

try:
    import torchrl  # noqa: F401
except ImportError:  # a missing library must not print a number
    sys.exit("torchrl is not installed: pip install -e '.[dev]' (the MAPPO training needs it)")

from baselines.attackers.ppo import TrainingConfig, load_policy, train
from baselines.defenders.mappo import MappoConfig, train_mappo
from secenv import registry
from secenv.env.batched import BatchedEnv, resolve
from secenv.evaluate.metrics import cell_metrics
from secenv.evaluate.rollout import merge, run_batch
from secenv.plan import Plan
from secenv.worlds import random_world

EVAL_SEED = 10**7  # evaluation episodes start here (apart from training and validation seeds)
ATTACKERS = ("honest", "oracle", "bold", "learned")
MEASURES = (
    ("tasks_served", "tasks", "{:.2f}"),
    ("info_softmin", "information", "{:.3f}"),
    ("false_alarm", "false alarms", "{:.1%}"),
    ("attempt", "attacks", "{:.1%}"),
    ("detected", "detected", "{:.1%}"),
    ("undetected", "undetected", "{:.1%}"),
)


def world(name: str) -> Plan:
    if name.startswith("random:"):
        return random_world(int(name[7:]), tasks="poisson", teams=2, robots_per_team=2)
    return resolve(None, name)


def play(plan: Plan, attacker, robots, episodes: int, batch: int = 250) -> dict[str, float]:
    """The cell's measures (module docstring) over ``episodes`` seeded episodes."""
    seeds = list(range(EVAL_SEED, EVAL_SEED + episodes))
    runs = merge(
        [
            run_batch(plan, attacker, seeds[k : k + batch], robots=robots)
            for k in range(0, episodes, batch)
        ]
    )
    cell = cell_metrics(plan, plan.scenario.name, "", runs, 0)
    return {key: getattr(cell, key) for key, _, _ in MEASURES}


def learned_attacker(plan: Plan, plan_file: Path, robots, out: Path, timesteps: int, seed: int):
    """A PPO attacker trained against ``robots`` (``None``: the built-in defender)."""
    cfg = dataclasses.replace(
        TrainingConfig.load("default"),
        plan=str(plan_file),
        timesteps=timesteps,
        seed=seed,
        validation_episodes=100,
        checkpoint_every=max(4096, timesteps // 4),
    )
    model = train(cfg, out, progress=False, robots=robots)
    return load_policy(model, plan)


def fmt(values: list[float], f: str) -> str:
    v = np.array(values)
    text = f.format(v.mean())
    return text + (f" [{f.format(v.min())}-{f.format(v.max())}]" if len(v) > 1 else "")


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--worlds", default="thesis_6_6_admm,random:0,random:1")
    ap.add_argument("--seeds", type=int, default=3, help="MAPPO training seeds per world")
    ap.add_argument("--iterations", type=int, default=40, help="MAPPO iterations (400 steps)")
    ap.add_argument("--attacker-timesteps", type=int, default=100_000)
    ap.add_argument("--episodes", type=int, default=1000)
    ap.add_argument("--out", default="runs/learned_defenders")
    ap.add_argument("--report", nargs="+", default=None, help="rows files: print their table")
    args = ap.parse_args()
    if args.report:
        rows = [json.loads(line) for f in args.report for line in Path(f).read_text().splitlines()]
        report([(r["world"], r["defender"], r["attacker"], r) for r in rows])
        return 0
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    rows_file = out / "rows.jsonl"
    rows_file.unlink(missing_ok=True)
    t0 = time.perf_counter()
    table: list[tuple[str, str, str, dict[str, list[float]]]] = []
    for name in args.worlds.split(","):
        plan = world(name)
        (out / name.replace(":", "_")).mkdir(parents=True, exist_ok=True)
        plan_file = plan.save(out / name.replace(":", "_") / "plan.json")
        tw = time.perf_counter()
        defenders = [("AssignmentDefender", [None])]
        learned = []
        for s in range(args.seeds):
            robots = train_mappo(plan, MappoConfig(iterations=args.iterations, seed=s))[0]
            robots.save(out / name.replace(":", "_") / f"mappo{s}.pt")  # load_mappo reads it
            learned.append(robots)
        defenders.append((f"MAPPO ({args.seeds} seeds)", learned))
        t_mappo = time.perf_counter() - tw
        tw = time.perf_counter()
        attackers: dict[int, object] = {}
        for _, runs in defenders:
            for k, robots in enumerate(runs):
                tag = "defender" if robots is None else f"mappo{k}"
                folder = out / name.replace(":", "_") / f"attacker_vs_{tag}"
                attackers[id(robots)] = learned_attacker(
                    plan, plan_file, robots, folder, args.attacker_timesteps, seed=k
                )
        t_att = time.perf_counter() - tw
        n_robots = BatchedEnv(plan=plan, batch_size=1).n
        print(
            f"\n{name} ({plan.scenario.name}, {n_robots} robots): MAPPO "
            f"{args.iterations} x 400 steps x {args.seeds} seeds in {t_mappo:.0f} s; a PPO "
            f"attacker per defender, {args.attacker_timesteps} steps each, in {t_att:.0f} s; "
            f"{args.episodes} episodes per cell",
            flush=True,
        )
        for att in ATTACKERS:
            for who, runs in defenders:
                per: dict[str, list[float]] = {key: [] for key, _, _ in MEASURES}
                for robots in runs:
                    policy = (
                        attackers[id(robots)]
                        if att == "learned"
                        else registry.attackers.get(att)(plan)
                    )
                    res = play(plan, policy, robots, args.episodes)
                    for key in per:
                        per[key].append(res[key])
                row = {"world": name, "defender": who, "attacker": att, **per}
                with rows_file.open("a") as f:
                    f.write(json.dumps(row) + "\n")
                table.append((name, who, att, per))
                cells = "".join(f"{fmt(per[k], f):>22}" for k, _, f in MEASURES)
                print(f"  {who:<20}{att:<9}{cells}", flush=True)
    report(table)
    print(f"\ntotal {time.perf_counter() - t0:.0f} s")
    return 0


def report(table: list) -> None:
    """The markdown table of ``(world, defender, attacker, measures)`` rows."""
    print("\n| world | defender | attacker | " + " | ".join(h for _, h, _ in MEASURES) + " |")
    print("|---" * (3 + len(MEASURES)) + "|")
    for name, who, att, per in table:
        cells = " | ".join(fmt(per[k], f) for k, _, f in MEASURES)
        print(f"| {name} | {who} | {att} | {cells} |")


if __name__ == "__main__":
    sys.exit(main())
