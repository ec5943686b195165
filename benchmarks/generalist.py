"""The generalist's vector env against the per-plan one, side by side, without a learner.

* ``MultiPlanVecEnv`` (:mod:`baselines.attackers.generalist`): ``slots`` batched cores of
  ``per_slot`` episodes over many generated plans, features and action map per plan, a core
  switching plans when its episodes end;
* the reference, measured in the same run: ``AttackerVecEnv`` with the same number of
  episodes on one of those plans, its raw observation and the same action map (aim prior and
  chain filter), as the per-plan PPO attacker trains.

Both take zero actions (the prior's greedy attack). Plans: ``vulnerable_world`` seeds from
500 (generated here, a second each).

    .venv/bin/python benchmarks/generalist.py [--plans 16] [--steps 300]
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from baselines.attackers.generalist import MultiPlanVecEnv, plan_set, plan_tools
from secenv.env.attacker import AttackerVecEnv


def _rate(env, step_actions, steps: int) -> float:
    env.reset()
    for _ in range(20):  # warm-up: lazy tables, first plan switches
        step_actions()
    t0 = time.perf_counter()
    for _ in range(steps):
        step_actions()
    return steps * env.num_envs / (time.perf_counter() - t0)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--plans", type=int, default=16)
    ap.add_argument("--steps", type=int, default=300)
    args = ap.parse_args()
    plans = plan_set("vulnerable", 500, args.plans)
    tools = [plan_tools(p) for p in plans]
    print(f"{'vector env, 64 episodes, zero actions':<48} env-steps/s")
    for slots, per in ((8, 8), (16, 4)):
        env = MultiPlanVecEnv(tools, slots=slots, per_slot=per, seed=0)
        zeros = np.zeros((env.num_envs, 3))
        rate = _rate(env, lambda env=env, z=zeros: env.step(z), args.steps)
        print(f"{f'MultiPlanVecEnv, {slots} cores x {per}, {args.plans} plans':<48} {rate:>10,.0f}")
    ref = AttackerVecEnv(64, plan=plans[0], attacker_shaping=0.03)
    act = tools[0].actions
    last = {"obs": ref.reset()}

    def step_ref() -> None:
        a = act(last["obs"], np.zeros((64, 3)))
        last["obs"] = ref.step(a)[0]

    rate = _rate(ref, step_ref, args.steps)
    last["obs"] = ref.reset()
    print(f"{'AttackerVecEnv, one plan, same action map':<48} {rate:>10,.0f}")


if __name__ == "__main__":
    main()
