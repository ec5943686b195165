"""Steps per second of the attacker's family env against the single-plan env, same batch size.

    python benchmarks/family_env.py [--kind vulnerable] [--plans 8] [--num-envs 64]
        [--per-slot 8] [--steps 400] [--defender assign]

Each row steps ``num_envs`` attacker episodes (``attacker_view=1``) with uniform random
actions, after a warm-up of a quarter of its steps (every plan's cores built, numba compiled):

- ``AttackerVecEnv`` on each plan of the family alone, the env's attacker observation and
  ``observation="relative"`` (the family env's); the figure is the family's steps over the
  time of all its plans (``--steps`` steps on each); and at ``num_envs = per_slot``, the batch
  of one slot;
- ``AttackerFamilyVecEnv`` over the family, ``num_envs / per_slot`` slots of ``per_slot``
  episodes, and one slot of ``num_envs``.

The family: ``--plans`` plans of :func:`secenv.worlds.family` (``--kind``, from seed
``--first``; vulnerable plans have no online tasks, secured ones do, and the default defender
then spends most of the step time on its task assignment). Prints a Markdown table.
"""

from __future__ import annotations

import argparse
import math
import time
from typing import Any

import numpy as np

from secenv.env.attacker import AttackerVecEnv
from secenv.env.family import AttackerFamilyVecEnv
from secenv.worlds import family


def seconds(env: Any, steps: int, seed: int = 0) -> float:
    """Seconds ``env`` takes for ``steps`` steps of random actions, after a warm-up."""
    rng = np.random.default_rng(seed)
    env.reset()
    acts = rng.uniform(-1, 1, (steps, env.num_envs, 3)).astype(np.float32)
    for a in acts[: steps // 4]:
        env.step(a)
    t0 = time.perf_counter()
    for a in acts:
        env.step(a)
    return time.perf_counter() - t0


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--kind", default="vulnerable", choices=["vulnerable", "secured"])
    ap.add_argument("--plans", type=int, default=8)
    ap.add_argument("--first", type=int, default=1000, help="first seed of the family")
    ap.add_argument("--num-envs", type=int, default=64)
    ap.add_argument("--per-slot", type=int, default=8)
    ap.add_argument("--steps", type=int, default=400)
    ap.add_argument("--defender", default="assign")
    ap.add_argument("--cache", default=None, help="folder caching the generated plans")
    args = ap.parse_args(argv)
    plans = family(args.kind, args.first, args.plans, cache=args.cache)
    B, n = args.num_envs, args.steps
    opt: dict[str, Any] = {"attacker_view": 1, "defender": args.defender}
    print(
        f"| env ({args.plans} {args.kind} plans, num_envs = {B}, defender {args.defender}) "
        "| steps/s |\n|---|---|"
    )
    modes: list[tuple[str, dict[str, Any]]] = [
        ("env", {}),
        ("relative", {"observation": "relative"}),
    ]
    for name, extra in modes:
        total = math.fsum(seconds(AttackerVecEnv(B, plan=p, **opt, **extra), n) for p in plans)
        rate = B * n * len(plans) / total
        print(f"| AttackerVecEnv, each plan alone, {name} observation | {rate:,.0f} |")
    total = math.fsum(
        seconds(AttackerVecEnv(args.per_slot, plan=p, **opt, observation="relative"), n)
        for p in plans
    )
    rate = args.per_slot * n * len(plans) / total
    print(
        f"| AttackerVecEnv, each plan alone, num_envs = {args.per_slot}, relative | {rate:,.0f} |"
    )
    for per_slot in (args.per_slot, B):
        env = AttackerFamilyVecEnv(plans, B, per_slot=per_slot, **opt)
        rate = B * n * len(plans) / seconds(env, n * len(plans))
        label = f"AttackerFamilyVecEnv, {B // per_slot} slots x {per_slot}"
        print(f"| {label} | {rate:,.0f} |", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
