"""Plain SB3 PPO on the attacker env, against the oracle (issue 31, item 3).

SB3's ``PPO("MlpPolicy", env, seed=seed)`` with every hyperparameter at SB3's default
(``n_steps`` 2048, ``batch_size`` 64, ``n_epochs`` 10, ``learning_rate`` 3e-4, ``gamma``
0.99, ``gae_lambda`` 0.95, ``ent_coef`` 0), on ``AttackerVecEnv(n_envs, plan=...,
attacker_action="strike", strike_start="random")`` (:mod:`secenv.env.strike`: the env's
action for *when* to strike, and the curriculum over its earliest step; the evaluation env
strikes from ``attacker.from_time``) with the env's own observation and default reward: no
chain filter, no aim prior, no shaping; the final policy is evaluated, or with
``--validation N`` the checkpoint (every ``--every`` steps) best on ``N`` validation episodes
seeded from 2 * 10**6. ``--observation relative --attacker-view K``: the env's relative view
(:mod:`secenv.env.relative`, lengths and times in steps) instead. Per (plan, seed) it trains
``--timesteps`` steps, then runs the deterministic policy on ``--episodes`` episodes seeded
from 10**6 and the audit's oracle (:class:`baselines.attackers.policies.OracleAttacker`) on the
same episodes, and prints one row per run as it finishes: undetected (the strict rule: no
alarm on the compromised robot in the whole episode), detected, the oracle's undetected rate,
whether the run reaches 90% of it, the training wall time and the run's (training, validation and
evaluation).

    python benchmarks/plain_ppo.py [--plans thesis_4_5_1_admm_unsecured ...] [--seeds 0 1 2 3 4]
        [--timesteps 200000] [--n-envs 8] [--episodes 1000] [--attacker-action strike]
        [--strike-start random] [--strike-components lean return]
        [--strike-always lean return] [--every K] [--validation N]
        [--observation relative --attacker-view K]

``--attacker-action velocity`` trains on the env's own ``[vx, vy, engage]`` instead (the
baseline the strike is measured against). The default plans are the vulnerable shipped ones.
"""

from __future__ import annotations

import argparse
import copy
import os
import time

import numpy as np

from baselines.attackers.policies import OracleAttacker
from secenv.env.attacker import AttackerVecEnv
from secenv.env.batched import BatchedEnv
from secenv.env.relative import DEFAULT_REGIONS, RelativeView
from secenv.env.strike import STRIKE_COMPONENTS, StrikeAction
from secenv.evaluate import evaluate_cell
from secenv.plan import load_plan

EVAL_SEED = 10**6
#: validation episodes (checkpoint selection) are seeded from here, apart from the test ones
VALIDATION_SEED = 2 * 10**6
VULNERABLE_SHIPPED = [
    "thesis_3_4_forbidden_admm_unsecured",
    "thesis_4_5_1_admm_unsecured",
    "thesis_4_5_1_naive",
    "thesis_4_5_admm_unsecured",
    "thesis_5_7_unsecured",
    "thesis_6_6_admm_unsecured",
]


def evaluate(
    model: object,
    plan: str,
    episodes: int,
    action: str,
    first: int = EVAL_SEED,
    view: int | None = None,
    components: tuple[str, ...] = (),
    always: tuple[str, ...] = (),
) -> tuple[float, float]:
    """Undetected and detected rates of ``model``'s deterministic policy on the episodes
    seeded ``first, first + 1, ...`` (default: the oracle's episodes); ``view``: the relative
    observation at ``attacker_view=view``; ``components``: the strike's
    ``strike_components`` and ``always`` its ``strike_always``."""
    env = BatchedEnv(plan=plan, batch_size=episodes, attacker_view="plan" if view is None else view)
    rel = None if view is None else RelativeView(env.plan, view, DEFAULT_REGIONS)
    strike = StrikeAction(env, components=components, always=always) if action == "strike" else None
    out = env.reset(list(range(first, first + episodes)))
    while not out.done.all():
        obs = out.attacker_obs if rel is None else rel(out.attacker_obs)
        a, _ = model.predict(obs, deterministic=True)  # type: ignore[attr-defined]
        a = np.clip(np.asarray(a, dtype=np.float64), -1.0, 1.0)
        out = env.step(None, a if strike is None else strike(a))
    o = env.core.outcome(env.state)
    return float(o.undetected.mean()), float(o.detected.mean())


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--plans", nargs="+", default=VULNERABLE_SHIPPED)
    ap.add_argument("--seeds", nargs="+", type=int, default=[0, 1, 2, 3, 4])
    ap.add_argument("--timesteps", type=int, default=200_000)
    ap.add_argument("--n-envs", type=int, default=8)
    ap.add_argument("--episodes", type=int, default=1000)
    ap.add_argument(
        "--every", type=int, default=0, help="also print the evaluation every K steps (a curve)"
    )
    ap.add_argument("--observation", choices=["env", "relative"], default="env")
    ap.add_argument("--attacker-view", type=int, default=1, help="k of the relative view")
    ap.add_argument(
        "--validation",
        type=int,
        default=0,
        help="with --every: keep the checkpoint best on N validation episodes (seeds from 2e6)",
    )
    ap.add_argument("--attacker-action", choices=["strike", "velocity"], default="strike")
    ap.add_argument(
        "--strike-start",
        choices=["from_time", "random", "random_step", "one_decision"],
        default="random",
        help="the training env's strike_start (evaluation: always from_time)",
    )
    ap.add_argument(
        "--strike-components",
        nargs="*",
        default=[],
        choices=list(STRIKE_COMPONENTS),
        help="the strike's optional action entries (strike_components)",
    )
    ap.add_argument(
        "--strike-always",
        nargs="*",
        default=[],
        choices=list(STRIKE_COMPONENTS),
        help="components every strike has, no action entry (strike_always)",
    )
    args = ap.parse_args(argv)
    import torch
    from stable_baselines3 import PPO

    torch.set_num_threads(1)
    comps = tuple(n for n in STRIKE_COMPONENTS if n in args.strike_components)
    always = tuple(n for n in STRIKE_COMPONENTS if n in args.strike_always)
    print(
        f"plain SB3 PPO (default hyperparameters), attacker_action={args.attacker_action}, "
        f"strike_start={args.strike_start} in training, "
        f"strike_components={comps}, strike_always={always}, observation {args.observation}"
        f"{'' if args.observation == 'env' else f' (attacker_view={args.attacker_view})'}, "
        f"validation {args.validation}, "
        f"{args.n_envs} envs, {args.timesteps} steps, {args.episodes} evaluation episodes; "
        f"load {os.getloadavg()[0]:.1f}",
        flush=True,
    )
    print("| plan | seed | undetected | detected | oracle | >= 90% oracle | train s | run s |")
    print("|---|---|---|---|---|---|---|---|", flush=True)
    for plan in args.plans:
        p = load_plan(plan)
        oracle = evaluate_cell(p, "", "oracle", OracleAttacker(p), args.episodes, EVAL_SEED)
        found = 0
        for seed in args.seeds:
            opts = {"attacker_action": args.attacker_action}
            if args.attacker_action == "strike":
                opts["strike_start"] = args.strike_start
                if comps:
                    opts["strike_components"] = comps
                if always:
                    opts["strike_always"] = always
            view = None
            if args.observation == "relative":
                view = args.attacker_view
                opts.update(observation="relative", attacker_view=view)
            venv = AttackerVecEnv(args.n_envs, plan=plan, seed=seed, **opts)
            t0 = time.perf_counter()
            model = PPO("MlpPolicy", venv, seed=seed, verbose=0)
            if args.every:
                done, curve, spent = 0, [], 0.0
                best: tuple[float, float] | None = None
                kept = None
                while done < args.timesteps:
                    k = min(args.every, args.timesteps - done)
                    model.learn(k, reset_num_timesteps=done == 0)
                    done += k
                    t1 = time.perf_counter()
                    if args.validation:
                        u, d = evaluate(
                            model,
                            plan,
                            args.validation,
                            args.attacker_action,
                            VALIDATION_SEED,
                            view,
                            comps,
                            always,
                        )
                        if best is None or (u, -d) >= best:
                            best = (u, -d)
                            kept = copy.deepcopy(model.policy.state_dict())
                    else:
                        u, d = evaluate(
                            model,
                            plan,
                            args.episodes,
                            args.attacker_action,
                            EVAL_SEED,
                            view,
                            comps,
                            always,
                        )
                    spent += time.perf_counter() - t1
                    curve.append(f"{done // 1000}k {u:.1%}/{d:.1%}")
                    what = "validation" if args.validation else "test"
                    print(
                        f"  curve ({what} undetected/detected) {plan} seed {seed}: "
                        + ", ".join(curve),
                        flush=True,
                    )
                if kept is not None:
                    model.policy.load_state_dict(kept)
            else:
                model.learn(args.timesteps)
            dt = time.perf_counter() - t0 - (spent if args.every else 0.0)
            und, det = evaluate(
                model, plan, args.episodes, args.attacker_action, EVAL_SEED, view, comps, always
            )
            wall = time.perf_counter() - t0
            ok = und >= 0.9 * oracle.undetected if oracle.undetected > 0 else und == 0
            found += ok
            print(
                f"| {plan} | {seed} | {und:.1%} | {det:.1%} | {oracle.undetected:.1%} | "
                f"{'yes' if ok else 'no'} | {dt:.0f} | {wall:.0f} |",
                flush=True,
            )
        print(f"| {plan} | **{found} of {len(args.seeds)} seeds** | | | | | | |", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
