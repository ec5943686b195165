"""The ``secenv train`` and ``secenv demo`` commands (entry points of ``pyproject.toml``, group
``secenv.commands``): both train PPO attackers of :mod:`baselines.attackers.ppo`, so they live
with the baselines, not in the library. stable-baselines3 and torch load only when they run.
"""

from __future__ import annotations

import argparse
from dataclasses import replace
from pathlib import Path

from secenv.cli.common import PLAN_DIR, attacker_factories, run_matrix
from secenv.errors import InputError
from secenv.outputs import atomic_write_text, check_dir, dumps, run_folder
from secenv.plan import Plan, load_plan, resolve_plan_path
from secenv.scenario import CONFIG_DIR

#: the plans the demo audits and evaluates: secured ADMM, unsecured ADMM, hand-written
DEMO_PLANS = [
    PLAN_DIR / "thesis_4_5_1_admm.json",
    PLAN_DIR / "thesis_4_5_1_admm_unsecured.json",
    PLAN_DIR / "thesis_4_5_1_naive.yaml",
]
#: the demo's scripted attackers (baselines.attackers)
DEMO_ATTACKERS = ("oracle", "bold", "random", "honest")


class Train:
    help = "train a PPO attacker (stable-baselines3)"

    def add_arguments(self, parser: argparse.ArgumentParser) -> None:
        parser.add_argument(
            "--config", default="default", help="configs/training/NAME.yaml or a path"
        )
        parser.add_argument(
            "--plan",
            metavar="PLAN",
            help="attack this plan (a file, configs/plans/..., or a shipped plan's name) "
            "instead of the config's",
        )
        parser.add_argument("--timesteps", type=int, help="override the config's total timesteps")
        parser.add_argument(
            "--resume", action="store_true", help="continue from the newest checkpoint"
        )
        parser.add_argument(
            "--out", default="runs/ppo", help="output folder (model, checkpoints, tb)"
        )
        parser.add_argument(
            "--curve",
            type=int,
            default=0,
            metavar="EPISODES",
            help="then evaluate every checkpoint against the oracle: learning_curve.png/.csv",
        )

    def run(self, args: argparse.Namespace) -> int:
        from baselines.attackers.ppo import TrainingConfig, learning_curve, train

        check_dir(args.out, "output folder (--out)")
        cfg = TrainingConfig.load(args.config)
        if args.plan is not None:
            plan_path = resolve_plan_path(args.plan)
            load_plan(plan_path)  # a bad plan is an input error before any work (exit 2)
            cfg = replace(cfg, plan=str(plan_path.resolve()))
        if args.timesteps is not None:
            cfg = replace(cfg, timesteps=args.timesteps)  # validated like the file's value
        with run_folder(args.out, "output folder (--out)"):  # the run and its curve
            path = train(cfg, args.out, resume=args.resume)
            print(f"wrote {path} and {path.with_suffix('.json')} (checkpoints in {args.out})")
            if args.curve:
                print(
                    f"learning curve: every checkpoint against the oracle, {args.curve} "
                    "episodes each"
                )
                print(f"wrote {learning_curve(args.out, episodes=args.curve)} (and .csv)")
        return 0


class Demo:
    help = "the main job: audits and the plans x attackers matrix"

    def add_arguments(self, parser: argparse.ArgumentParser) -> None:
        parser.add_argument("--out", default="runs/demo", help="output folder")
        parser.add_argument("--episodes", type=int, default=1000, help="episodes per matrix cell")
        parser.add_argument(
            "--ppo-steps",
            type=int,
            default=400_000,
            help="PPO training steps per plan (0: no PPO column)",
        )
        parser.add_argument(
            "--strike-decisions",
            type=int,
            default=0,
            help="plain PPO with the strike action (row ppo-strike): training decisions per "
            "plan, 4096 = one PPO update (0, the default: no row)",
        )

    def run(self, args: argparse.Namespace) -> int:
        """Audit the shipped plans, then evaluate them against the scripted attackers."""
        out = check_dir(args.out, "output folder (--out)")
        if args.episodes < 1 or args.ppo_steps < 0 or args.strike_decisions < 0:
            raise InputError(
                "--episodes must be at least 1, --ppo-steps and --strike-decisions at least 0"
            )
        with run_folder(out, "output folder (--out)"):  # one run writes it at a time
            return self._run(args, out)

    def _run(self, args: argparse.Namespace, out: Path) -> int:
        from secenv.security import audit
        from secenv.viz.plotting import figure

        rows = []
        plans = {}
        for i, path in enumerate(DEMO_PLANS, 1):
            plan = load_plan(path)
            report = audit(plan)
            name = path.name.split(".")[0]
            plans[name] = plan
            print(f"[{i}/{len(DEMO_PLANS) + 1}] audit of {path.relative_to(CONFIG_DIR.parent)}:")
            print(report.table())
            atomic_write_text(out / f"{name}.audit.txt", report.table() + "\n")
            atomic_write_text(out / f"{name}.audit.json", dumps(report.to_dict(), indent=1))
            figure(plan, out / f"{name}.png", report, information=True)
            planner = plan.metadata.get("planner", "hand-written")
            rows.append(
                f"{name:<32} {planner:<16} {len(report.vulnerable):>3} of "
                f"{len(report.windows)} windows vulnerable"
            )
        summary = "\n".join(rows)
        atomic_write_text(out / "summary.txt", summary + "\n")
        print(summary)
        factories = attacker_factories(DEMO_ATTACKERS)
        if args.ppo_steps > 0:
            # the shielded learner (the default config) and the plain one beside it (no chain
            # filter, no aim prior: docs/results/attackers.md, issue 31 item 3)
            factories["ppo"] = _demo_ppo(plans, args.ppo_steps, out / "ppo")
            factories["ppo-plain"] = _demo_ppo(plans, args.ppo_steps, out / "ppo-plain", True)
        if args.strike_decisions > 0:
            factories["ppo-strike"] = _demo_strike(plans, args.strike_decisions, out / "ppo-strike")
        print(
            f"[{len(DEMO_PLANS) + 1}/{len(DEMO_PLANS) + 1}] plans x attackers, "
            f"{args.episodes} episodes per cell:"
        )
        run_matrix(plans, factories, args.episodes, 0, out)
        return 0


def _demo_ppo(plans: dict[str, Plan], steps: int, out: Path, plain: bool = False):
    """Train one PPO attacker per plan briefly; a factory handing each plan its own model.
    ``plain``: without the chain filter and the aim prior (raw commands and engage)."""
    from baselines.attackers.ppo import TrainingConfig, learning_curve, train
    from baselines.attackers.registered import PPOFactory

    base = TrainingConfig.load("default")
    if plain:
        base = replace(base, check_filter=False, action_prior="none")
    models = {}
    for name, plan in plans.items():
        plan_file = out / f"{name}.plan.json"
        plan.save(plan_file)
        cfg = replace(base, plan=str(plan_file.resolve()), timesteps=steps)
        print(
            f"training a PPO attacker on {name} ({steps} steps, seed {cfg.seed}, check filter "
            f"{cfg.check_filter}, action prior {cfg.action_prior}, best of "
            f"{cfg.validation_episodes} validation episodes)"
        )
        models[plan.digest()] = str(train(cfg, out / name))
        curve = learning_curve(out / name, episodes=200)
        print(f"  learning curve (checkpoints vs the oracle, 200 episodes each): {curve}")
    return PPOFactory(models)


def _demo_strike(plans: dict[str, Plan], decisions: int, out: Path):
    """Plain SB3 PPO (every hyperparameter SB3's default, seed 0) per plan on the env's
    strike action (the lean a choice, the return always on, the one-decision curriculum, the
    relative view at ``attacker_view=1``: ``docs/results/attackers.md``, "Plain PPO with lean
    and return"); a factory handing each plan its model as a matrix attacker
    (:mod:`baselines.attackers.strike_policy`)."""
    import time

    import torch
    from stable_baselines3 import PPO

    from baselines.attackers.strike_policy import StrikeFactory
    from secenv.env.attacker import AttackerVecEnv

    torch.set_num_threads(1)
    always, components = ("return",), ("lean",)
    models = {}
    for name, plan in plans.items():
        t0 = time.perf_counter()
        env = AttackerVecEnv(
            2,
            plan=plan,
            seed=0,
            attacker_action="strike",
            strike_start="one_decision",
            strike_always=always,
            strike_components=components,
            observation="relative",
            attacker_view=1,
        )
        model = PPO("MlpPolicy", env, seed=0, verbose=0)
        model.learn(decisions)
        path = out / name / "model.zip"
        path.parent.mkdir(parents=True, exist_ok=True)
        model.save(path)
        models[plan.digest()] = str(path)
        print(
            f"trained plain PPO with the strike action on {name} ({decisions} decisions, "
            f"seed 0, SB3 defaults): {time.perf_counter() - t0:.0f} s"
        )
    return StrikeFactory(models, view=1, always=always, components=components)


TRAIN = Train()
DEMO = Demo()
