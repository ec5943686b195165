"""Learning curves of BenchMARL MAPPO robots, with the scripted defender's line beside them.

The robots of ``--plan`` (a shipped plan, or ``random:K``: a generated world, :func:`world`)
are trained with BenchMARL's MAPPO (``--ippo``: IPPO) on the batched robots' view
(:mod:`baselines.defenders.benchmarl_task`: ``--n-envs`` episodes per env step, the attacker
``--attacker`` played by its registered policy, the env's robot reward: +1 per task served, -1
per alarm naming the robot, plus ``--info-reward`` times the information gathered). Every
``--eval-every`` iterations (and before the first) the current robots, acting deterministically,
play ``--episodes`` evaluation episodes against the same attacker
(:func:`secenv.evaluate.rollout.run_batch` with ``robots=``; the same seeds at every point and
for the scripted defender), and the script prints, against the environment steps trained:

* tasks served per episode;
* information: the softmin over the field points of the final information (eq. 2.4 summed over
  the episode, the planner's objective);
* false alarms: the share of episodes with an alarm naming a robot the attacker did not drive;
* undetected: the share of episodes where the compromised robot entered a forbidden region and
  no alarm named it (:meth:`secenv.sim.core.SimCore.outcome`).

The scripted line is the built-in ``AssignmentDefender`` (``defender="assign"``) on the same
seeds. One row per (seed, point) also goes to ``--out``/curve.jsonl, and with ``--plot`` a PNG
of tasks and information against steps.

    OMP_NUM_THREADS=1 .venv/bin/python benchmarks/learned_robots_curve.py [--plan thesis_6_6_admm]
        [--attacker oracle] [--seeds 0,1] [--iterations 50] [--frames 2000] [--n-envs 100]
        [--eval-every 5] [--episodes 200] [--info-reward 0] [--plot docs/results/x.png]
    .venv/bin/python benchmarks/learned_robots_curve.py --report RUNS/curve.jsonl
    .venv/bin/python benchmarks/learned_robots_curve.py --references [--episodes 500]

``--report`` prints the summary table (mean [min-max] over the seeds per point) of a rows file
written before and what the training batches measured (:func:`training`), and runs nothing;
``--references`` prints the built-in defenders' mission numbers (:func:`references`).
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

try:
    import benchmarl  # noqa: F401
except ImportError:  # a missing library must not print a number
    sys.exit("benchmarl is not installed: pip install -e '.[dev]'")

import numpy as np
import torch
from benchmarl.experiment import Callback

from baselines.defenders.benchmarl_task import BenchmarlRobots, mappo_experiment, robots_task
from secenv import registry
from secenv.evaluate.metrics import cell_metrics
from secenv.evaluate.rollout import merge, run_batch
from secenv.plan import Plan
from secenv.worlds import random_world

EVAL_SEED = 10**7  # evaluation episodes start here (the training env draws its own seeds)
MEASURES = (
    ("tasks_served", "tasks", "{:.2f}"),
    ("info_softmin", "information", "{:.3f}"),
    ("false_alarm", "false alarms", "{:.1%}"),
    ("undetected", "undetected", "{:.1%}"),
)


def world(name: str) -> Plan:
    """A shipped plan by name, or ``random:K``: ``random_world(K, tasks="poisson", teams=2,
    robots_per_team=2)`` (the generated worlds of ``benchmarks/learned_defenders.py``)."""
    from secenv.env.batched import resolve

    if name.startswith("random:"):
        return random_world(int(name[7:]), tasks="poisson", teams=2, robots_per_team=2)
    return resolve(None, name)


def play(plan: Plan, attacker: str, robots, episodes: int, batch: int = 250) -> dict[str, float]:
    """The measures (module docstring) of ``robots`` (``None``: the scripted defender)."""
    seeds = list(range(EVAL_SEED, EVAL_SEED + episodes))
    policy = registry.attackers.get(attacker)(plan)
    runs = merge(
        [
            run_batch(plan, policy, seeds[k : k + batch], robots=robots)
            for k in range(0, episodes, batch)
        ]
    )
    cell = cell_metrics(plan, plan.scenario.name, attacker, runs, 0)
    return {key: float(getattr(cell, key)) for key, _, _ in MEASURES}


class Curve(Callback):
    """Evaluates the experiment's robots every ``every`` iterations (after training)."""

    def __init__(self, plan: Plan, args: argparse.Namespace, seed: int, emit) -> None:
        super().__init__()
        self.plan, self.args, self.seed, self.emit = plan, args, seed, emit
        self.iteration = 0

    def point(self, iteration: int) -> None:
        robots = BenchmarlRobots(self.experiment)
        t = time.perf_counter()
        res = play(self.plan, self.args.attacker, robots, self.args.episodes)
        frames = iteration * self.args.frames
        kind = "IPPO" if self.args.ippo else "MAPPO"
        row = {"seed": self.seed, "kind": kind, "iteration": iteration, "steps": frames, **res}
        self.emit(row, t)

    def on_train_end(self, training_td, group: str) -> None:
        self.iteration += 1
        last = self.iteration == self.args.iterations
        if self.iteration % self.args.eval_every == 0 or last:
            self.point(self.iteration)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--plan", default="thesis_6_6_admm")
    ap.add_argument("--attacker", default="oracle")
    ap.add_argument("--seeds", default="0,1", help="training seeds, comma-separated")
    ap.add_argument("--iterations", type=int, default=50)
    ap.add_argument("--frames", type=int, default=2000, help="env steps per iteration")
    ap.add_argument("--n-envs", type=int, default=100, help="batched episodes")
    ap.add_argument("--minibatch", type=int, default=400)
    ap.add_argument("--epochs", type=int, default=4)
    ap.add_argument("--lr", type=float, default=3e-4)
    ap.add_argument("--eval-every", type=int, default=5)
    ap.add_argument("--episodes", type=int, default=200)
    ap.add_argument("--info-reward", type=float, default=0.0)
    ap.add_argument("--ippo", action="store_true", help="IPPO: a critic per robot")
    ap.add_argument("--out", default="runs/learned_robots_curve")
    ap.add_argument("--plot", default=None, help="write a PNG of the curves here")
    ap.add_argument("--report", default=None, help="a curve.jsonl: print its summary, run nothing")
    ap.add_argument(
        "--references",
        action="store_true",
        help="print the scripted and tracking robots' mission numbers, train nothing",
    )
    args = ap.parse_args()
    if args.report:
        summary([json.loads(line) for line in Path(args.report).read_text().splitlines()])
        training(Path(args.report).parent, args.plan)
        return 0
    if args.references:
        references(args.plan, args.attacker, args.episodes)
        return 0
    torch.set_num_threads(1)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    rows_file = out / "curve.jsonl"
    rows_file.unlink(missing_ok=True)
    options = {"info_reward": args.info_reward} if args.info_reward else {}
    plan_ref = args.plan
    if plan_ref.startswith("random:"):  # a generated world, saved for the env to load
        plan_ref = str(world(plan_ref).save(out / "plan.json"))
    task = robots_task(plan_ref, args.attacker, **options)
    kind = args.kind = "IPPO" if args.ippo else "MAPPO"
    t0 = time.perf_counter()
    rows: list[dict] = []

    def emit(row: dict, t_eval: float) -> None:
        row["wall_s"] = round(time.perf_counter() - t0, 1)
        row["eval_s"] = round(time.perf_counter() - t_eval, 1)
        rows.append(row)
        with rows_file.open("a") as f:
            f.write(json.dumps(row) + "\n")
        cells = "".join(f"{f.format(row[k]):>14}" for k, _, f in MEASURES)
        who = "scripted" if row["seed"] is None else f"seed {row['seed']}"
        print(f"  {who:<10}{row['steps']:>9}{cells}{row['wall_s']:>9.0f}", flush=True)

    print(
        f"{args.plan} against {args.attacker}: BenchMARL {kind}, {args.iterations} iterations x "
        f"{args.frames} steps ({args.n_envs} batched episodes), {args.epochs} epochs of "
        f"{args.frames // args.minibatch} minibatches, lr {args.lr}, info_reward "
        f"{args.info_reward}; {args.episodes} evaluation episodes per point"
    )
    head = "".join(f"{h:>14}" for _, h, _ in MEASURES)
    print(f"  {'robots':<10}{'steps':>9}{head}{'wall s':>9}", flush=True)
    plan = None
    for seed in (int(s) for s in args.seeds.split(",")):
        exp, record = mappo_experiment(
            task,
            out / f"seed{seed}",
            iterations=args.iterations,
            frames=args.frames,
            n_envs=args.n_envs,
            minibatch=args.minibatch,
            epochs=args.epochs,
            lr=args.lr,
            seed=seed,
            centralised=not args.ippo,
        )
        plan = exp.test_env.base_env.core.plan
        if seed == int(args.seeds.split(",")[0]):
            t = time.perf_counter()
            emit(
                {
                    "seed": None,
                    "iteration": 0,
                    "steps": 0,
                    **play(plan, args.attacker, None, args.episodes),
                },
                t,
            )
        curve = Curve(plan, args, seed, emit)
        curve.experiment = exp
        exp.callbacks.append(curve)
        curve.point(0)
        exp.run()
        with (out / f"seed{seed}" / "record.jsonl").open("w") as f:
            f.write("".join(json.dumps(r) + "\n" for r in record.rows))
    print(f"\ntotal {time.perf_counter() - t0:.0f} s")
    report(rows)
    summary(rows)
    if args.plot:
        plot(rows, args, Path(args.plot))
    return 0


def report(rows: list[dict]) -> None:
    """The markdown table: the scripted line, then each learned point (seed, steps)."""
    print("\n| robots | steps | " + " | ".join(h for _, h, _ in MEASURES) + " |")
    print("|---" * (2 + len(MEASURES)) + "|")
    for r in rows:
        kind = r.get("kind", "MAPPO")
        who = "AssignmentDefender" if r["seed"] is None else f"{kind} seed {r['seed']}"
        cells = " | ".join(f.format(r[k]) for k, _, f in MEASURES)
        print(f"| {who} | {r['steps']} | {cells} |")


def summary(rows: list[dict]) -> None:
    """The markdown table over the seeds: per point, the mean [min-max] of each measure."""
    print("\n| robots | steps | seeds | " + " | ".join(h for _, h, _ in MEASURES) + " |")
    print("|---" * (3 + len(MEASURES)) + "|")
    for r in rows:
        if r["seed"] is None:
            cells = " | ".join(f.format(r[k]) for k, _, f in MEASURES)
            print(f"| AssignmentDefender | - | - | {cells} |")
    for steps in sorted({r["steps"] for r in rows if r["seed"] is not None}):
        pts = [r for r in rows if r["seed"] is not None and r["steps"] == steps]
        cells = []
        for k, _, f in MEASURES:
            v = [r[k] for r in pts]
            mean, lo, hi = (f.format(x) for x in (sum(v) / len(v), min(v), max(v)))
            cells.append(mean if lo == hi else f"{mean} [{lo}-{hi}]")
        kind = pts[0].get("kind", "MAPPO")
        print(f"| {kind} | {steps} | {len(pts)} | " + " | ".join(cells) + " |")


def training(folder: Path, plan_name: str) -> None:
    """What the training batches of each seed (``seed*/record.jsonl``) measured: at the last
    iteration, the reward per episode of all robots, its tasks, and the rest once the alarms
    are added back (the information term with ``--info-reward 1``; 0 without); over every
    iteration, the range of the share of commands the filter corrected and the most
    undetected intrusions and false alarms per episode of any batch."""
    from secenv.env.batched import BatchedEnv

    files = sorted(folder.glob("seed*/record.jsonl"))
    if not files:
        return
    env = BatchedEnv(plan=world(plan_name), batch_size=1)
    print(
        "\n| seed | iterations | last: reward per episode | last: tasks | last: information "
        "term | filter corrected | max undetected | max false alarms |"
    )
    print("|---" * 8 + "|")
    for f in files:
        rec = [json.loads(line) for line in f.read_text().splitlines()]
        last = rec[-1]
        reward = last["reward"] * env.T * env.n  # batches of whole episodes
        served, alarms = last["secenv/served_per_episode"], last["secenv/alarms_per_episode"]
        cbf = [r["secenv/cbf_intervened"] for r in rec]
        worst = [max(r[k] for r in rec) for k in ("secenv/undetected", "secenv/false_alarm")]
        print(
            f"| {f.parent.name} | {len(rec)} | {reward:.2f} | {served:.2f} | "
            f"{round(reward - served + alarms, 2) + 0.0:.2f} | {min(cbf):.1%}-{max(cbf):.1%} | "
            f"{worst[0]:.1%} | {worst[1]:.1%} |"
        )


def references(plan_name: str, attacker: str, episodes: int) -> None:
    """The robots driven by the built-in defenders on the evaluation seeds: ``assign`` (the
    scripted ``AssignmentDefender``) and ``track`` (every robot tracks its plan): tasks served,
    information (softmin of the final information), the information summed over the steps and
    robots (the ``info_reward=1`` term, eq. 2.4) and the certified deviations, per episode."""
    from secenv.env.batched import BatchedEnv
    from secenv.evaluate.rollout import rollout

    plan = world(plan_name)
    seeds = list(range(EVAL_SEED, EVAL_SEED + episodes))
    print("\n| defender | tasks | information | summed information | deviations |")
    print("|---" * 5 + "|")
    for defender in ("assign", "track"):
        env = BatchedEnv(plan=plan, batch_size=episodes, defender=defender, info_reward=1.0)
        total, alarms = np.zeros(episodes), np.zeros(episodes)

        def add(out, total=total, alarms=alarms) -> None:
            total += out.robot_reward.sum(axis=1)
            for a in out.alarms:  # -1 each in the reward
                alarms[a.batch] += 1.0

        runs = rollout(env, registry.attackers.get(attacker)(plan), seeds, on_step=add)
        deviations = np.array([len(d) for d in env.state.deviations], dtype=float)
        summed = total - runs.served + alarms
        print(
            f"| {defender} | {runs.served.mean():.2f} | {runs.info_softmin.mean():.3f} | "
            f"{summed.mean():.2f} | {deviations.mean():.2f} |"
        )


def plot(rows: list[dict], args: argparse.Namespace, path: Path) -> None:
    """Tasks served and information against steps, one line per seed, the scripted line."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(10, 3.6))
    scripted = next(r for r in rows if r["seed"] is None)
    for ax, (key, label, _) in zip(axes, MEASURES[:2], strict=False):
        for seed in sorted({r["seed"] for r in rows if r["seed"] is not None}):
            pts = [r for r in rows if r["seed"] == seed]
            ax.plot(
                [r["steps"] for r in pts],
                [r[key] for r in pts],
                marker="o",
                label=f"{args.kind} seed {seed}",
            )
        ax.axhline(scripted[key], color="k", linestyle="--", label="AssignmentDefender")
        ax.set_xlabel("environment steps trained")
        ax.set_ylabel(label)
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=8)
    fig.suptitle(f"{args.plan} against {args.attacker}: BenchMARL {args.kind} robots", fontsize=10)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    print(f"wrote {path}")


if __name__ == "__main__":
    sys.exit(main())
