"""Train an attacker with stable-baselines3 PPO on the SB3 vector view, then measure it.

    python examples/sb3_attacker.py [--plan thesis_4_5_1_admm_unsecured] [--timesteps 50000]

The attacker drives the compromised robot; its reward is +1 for an undetected intrusion and -1
when it drove the robot and an alarm came (module doc of :mod:`secenv.env.batched`). After
training, the deterministic policy plays ``--episodes`` fresh episodes and the script prints the
share of undetected intrusions (the full study with the oracle and several seeds:
``python -m baselines.attackers.seed_study``).
"""

from __future__ import annotations

import argparse

import numpy as np


def main(argv: list[str] | None = None) -> dict[str, float]:
    from stable_baselines3 import PPO

    from secenv.env.attacker import AttackerVecEnv

    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--plan", default="thesis_4_5_1_admm_unsecured", help="a plan or its name")
    ap.add_argument("--timesteps", type=int, default=50_000)
    ap.add_argument("--envs", type=int, default=16, help="environments stepped together")
    ap.add_argument("--episodes", type=int, default=200, help="evaluation episodes")
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args(argv)
    env = AttackerVecEnv(args.envs, plan=args.plan, seed=args.seed, attacker_shaping=0.01)
    model = PPO("MlpPolicy", env, n_steps=64, batch_size=256, seed=args.seed, verbose=0)
    model.learn(args.timesteps)
    test = AttackerVecEnv(args.envs, plan=args.plan, seed=args.seed + 10_000)
    obs = test.reset()
    undetected, episodes = 0, 0
    while episodes < args.episodes:
        action, _ = model.predict(obs, deterministic=True)
        obs, reward, done, _ = test.step(action)
        undetected += int(np.sum(done & (reward > 0.5)))
        episodes += int(np.sum(done))
    out = {"timesteps": float(args.timesteps), "episodes": float(episodes)}
    out["undetected"] = undetected / episodes
    print(
        f"PPO attacker on {args.plan}: {args.timesteps} timesteps, {episodes} evaluation "
        f"episodes, undetected intrusions {out['undetected']:.1%}"
    )
    return out


if __name__ == "__main__":
    main()
