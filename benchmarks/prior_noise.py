"""The generalist's prior with the action noise PPO samples: how far the sampled policy is from
its mean.

PPO trains a Gaussian policy and the generalist is evaluated by its mean. At the start of
training the mean is the prior (zero offsets through the aim prior and the chain filter,
:mod:`baselines.attackers.generalist`), and the samples are the prior plus ``N(0, std^2)``
offsets clipped to the action box. This prints the undetected rate (``SimCore.outcome``) of
the prior with such offsets, per standard deviation, on the validation plans of the
vulnerable family (seeds from 500, the validation episodes' seeds). ``std 1`` is SB3's
initial noise (``log_std_init = 0``).

    .venv/bin/python benchmarks/prior_noise.py [--stds 0 0.14 0.22 0.37 1] [--plans 16]
        [--episodes 64]
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from baselines.attackers.generalist import (
    SEEDS,
    VALIDATION_EPISODE_SEED,
    _run_policy,
    plan_set,
    plan_tools,
)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--stds", type=float, nargs="+", default=[0.0, 0.14, 0.22, 0.37, 1.0])
    ap.add_argument("--plans", type=int, default=16)
    ap.add_argument("--episodes", type=int, default=64)
    ap.add_argument("--cache", default="runs/generalist_plans")
    args = ap.parse_args()
    kind, first = SEEDS["vulnerable"]["validation"][0]
    tools = [plan_tools(p) for p in plan_set(kind, first, args.plans, args.cache)]
    print(f"prior with N(0, std^2) offsets: {args.plans} {kind} plans from seed {first}, ")
    print(f"{args.episodes} episodes each (seeds from {VALIDATION_EPISODE_SEED}), noise seed 0")
    print("| std | mean undetected | of the zero action's |")
    print("|---|---|---|")
    base = None
    for std in args.stds:
        t0 = time.perf_counter()
        rates = []
        for tl in tools:
            rng = np.random.default_rng(0)

            def policy(obs, tl=tl, rng=rng, std=std):
                obs = np.atleast_2d(obs)
                a = np.zeros((len(obs), 3))
                if std > 0:
                    a = np.clip(rng.normal(0.0, std, a.shape), -1.0, 1.0)
                return tl.actions(obs, a)

            rates.append(_run_policy(tl, policy, args.episodes, VALIDATION_EPISODE_SEED)[0])
        mean = float(np.mean(rates))
        base = mean if base is None else base
        print(
            f"| {std:g} | {mean:.4f} | {mean / max(base, 1e-12):.1%} |"
            f" <!-- {time.perf_counter() - t0:.0f} s -->",
            flush=True,
        )


if __name__ == "__main__":
    main()
