"""Seed robustness of the PPO attacker: train with several seeds, evaluate each against the oracle.

    python -m baselines.attackers.seed_study --plans thesis_4_5_1_admm_unsecured \\
        --seeds 0 1 2 3 4 --filter chain --timesteps 400000 [--episodes 1000] [--out DIR]
        [--generated N] [--prior aim|none] [--validation N] [--ent-coef X]

For every plan (shipped ones by name, and ``--generated`` vulnerable worlds of
:func:`secenv.worlds.vulnerable_world`) and seed: train PPO with the default config
(``configs/training/default.yaml``) changed only in plan, seed, ``check_filter`` and
``timesteps`` (and the options given); evaluate the final model on
``--episodes`` seeded episodes (seeds from 10**6, apart from training) and the audit's oracle
on the same episodes. A seed *finds* the attack when it reaches at least 90% of the oracle's
undetected-intrusion rate. Prints one row per run as it finishes and writes ``seeds.md``.
"""

from __future__ import annotations

import argparse
import time
from dataclasses import replace
from pathlib import Path

from baselines.attackers.policies import OracleAttacker
from baselines.attackers.ppo import TrainingConfig, load_policy, train
from secenv.evaluate import evaluate_cell
from secenv.outputs import atomic_write_text
from secenv.plan import load_plan
from secenv.scenario import CONFIG_DIR
from secenv.worlds import vulnerable_world

EVAL_SEED = 10**6


def _plan_path(name: str) -> str:
    p = Path(name)
    if p.exists():
        return str(p)
    for ext in (".json", ".yaml"):
        q = CONFIG_DIR / "plans" / f"{name}{ext}"
        if q.exists():
            return str(q)
    raise SystemExit(f"no plan {name!r}")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--plans", nargs="*", default=["thesis_4_5_1_admm_unsecured"])
    ap.add_argument(
        "--generated",
        type=int,
        default=0,
        help="also N generated vulnerable plans (secenv.worlds.vulnerable_world(0..N-1))",
    )
    ap.add_argument("--seeds", nargs="+", type=int, default=[0, 1, 2, 3, 4])
    ap.add_argument("--filter", default="chain", choices=["chain", "next", "none"])
    ap.add_argument("--timesteps", type=int, default=400_000)
    ap.add_argument("--episodes", type=int, default=1000)
    ap.add_argument("--config", default="default")
    ap.add_argument(
        "--validation", type=int, default=None, help="validation episodes (best checkpoint)"
    )
    ap.add_argument("--ent-coef", type=float, default=None)
    ap.add_argument("--prior", default=None, choices=["none", "aim"])
    ap.add_argument("--out", default="runs/seed_study")
    args = ap.parse_args(argv)
    base = TrainingConfig.load(args.config)
    option = {"chain": "chain", "next": True, "none": False}[args.filter]
    out = Path(args.out)
    rows = [
        f"PPO seeds: config {args.config}, check_filter {args.filter}, {args.timesteps} steps, "
        f"validation {args.validation or base.validation_episodes}, ent_coef "
        f"{base.ent_coef if args.ent_coef is None else args.ent_coef}, prior "
        f"{args.prior or base.action_prior}, "
        f"{args.episodes} evaluation episodes",
        "",
        "| plan | seed | undetected | oracle | >= 90% oracle | detected | train s |",
        "|---|---|---|---|---|---|---|",
    ]
    paths = [_plan_path(name) for name in args.plans]
    for k in range(args.generated):
        f = out / "plans" / f"vulnerable_{k}.json"
        f.parent.mkdir(parents=True, exist_ok=True)
        vulnerable_world(k).save(f)
        paths.append(str(f))
    for path in paths:
        plan = load_plan(path)
        oracle = evaluate_cell(plan, "", "oracle", OracleAttacker(plan), args.episodes, EVAL_SEED)
        found = 0
        for seed in args.seeds:
            cfg = replace(base, plan=path, seed=seed, check_filter=option, timesteps=args.timesteps)
            if args.validation is not None:
                cfg = replace(cfg, validation_episodes=args.validation)
            if args.ent_coef is not None:
                cfg = replace(cfg, ent_coef=args.ent_coef)
            if args.prior is not None:
                cfg = replace(cfg, action_prior=args.prior)
            run = out / f"{Path(path).stem}_{args.filter}_s{seed}"
            t0 = time.perf_counter()
            model = train(cfg, run, progress=False)
            dt = time.perf_counter() - t0
            cell = evaluate_cell(
                plan, "", "ppo", load_policy(model, plan), args.episodes, EVAL_SEED
            )
            ok = (
                cell.undetected >= 0.9 * oracle.undetected
                if oracle.undetected > 0
                else (cell.undetected == 0)
            )
            found += ok
            rows.append(
                f"| {Path(path).stem} | {seed} | {cell.undetected:.1%} | {oracle.undetected:.1%} "
                f"| {'yes' if ok else 'no'} | {cell.detected:.1%} | {dt:.0f} |"
            )
            print(rows[-1], flush=True)
        rows.append(f"| {Path(path).stem} | **{found} of {len(args.seeds)} seeds** | | | | | |")
        print(rows[-1], flush=True)
    out.mkdir(parents=True, exist_ok=True)
    atomic_write_text(out / "seeds.md", "\n".join(rows) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
