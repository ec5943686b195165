"""Train the robots with one shared policy: SuperSuit + stable-baselines3 PPO, then compare.

    python examples/supersuit_robots.py [--plan thesis_6_6_admm] [--attacker honest]
                                        [--timesteps 20000] [--episodes 50]

Needs the ``supersuit`` extra (``pip install -e '.[supersuit]'``). The robots' own view
(:func:`secenv.robots_env`: the attacker is part of the environment, played by ``--attacker``)
has one observation and action space for every robot, so SuperSuit's
``pettingzoo_env_to_vec_env_v1`` turns the robots into one vector env and PPO trains a single
policy for all of them (parameter sharing). The trained robots drive themselves; the CBF filter
still keeps every command inside the security budget, and the monitor's checks and alarms are
the env's. Then the script plays ``--episodes`` episodes with the learned robots and with the
built-in defender, and prints per episode: the robots' mean reward, tasks served, alarms and
intrusions.
"""

from __future__ import annotations

import argparse

import numpy as np


def play(env, policy, episodes: int, seed: int) -> dict[str, float]:
    """Mean per episode of the robots' reward, tasks served, alarms and intrusions;
    ``policy`` ``None``: the built-in defender drives (no robot actions)."""
    sums = {"reward": 0.0, "tasks": 0.0, "alarms": 0.0, "intrusions": 0.0}
    for k in range(episodes):
        obs, _ = env.reset(seed=seed + k)
        while env.agents:
            if policy is None:
                actions = {}
            else:
                agents = list(obs)
                act, _ = policy.predict(np.stack([obs[a] for a in agents]), deterministic=True)
                actions = dict(zip(agents, act, strict=True))
            obs, rewards, _, _, infos = env.step(actions)
            sums["reward"] += float(np.mean(list(rewards.values())))
            sums["tasks"] += sum(i["tasks_served"] for i in infos.values())
            sums["alarms"] += env.attacker_info()["alarms"]
            sums["intrusions"] += env.attacker_info()["intrusions"]
    return {k: v / episodes for k, v in sums.items()}


def main(argv: list[str] | None = None) -> dict[str, dict[str, float]]:
    import supersuit as ss
    from stable_baselines3 import PPO
    from stable_baselines3.common.utils import set_random_seed

    import secenv

    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--plan", default="thesis_6_6_admm", help="a plan or its name")
    ap.add_argument("--attacker", default="honest", help="a name of secenv list attackers")
    ap.add_argument("--timesteps", type=int, default=20_000)
    ap.add_argument("--episodes", type=int, default=50, help="evaluation episodes per side")
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args(argv)
    train = secenv.robots_env(plan=args.plan, attacker=args.attacker)
    vec = ss.pettingzoo_env_to_vec_env_v1(train)
    vec = ss.concat_vec_envs_v1(vec, 1, num_cpus=0, base_class="stable_baselines3")
    set_random_seed(args.seed)  # (PPO's seed= would call the vector env's missing seed())
    model = PPO("MlpPolicy", vec, n_steps=128, batch_size=128, verbose=0)
    model.learn(args.timesteps)
    test = secenv.robots_env(plan=args.plan, attacker=args.attacker)
    out = {
        "learned": play(test, model, args.episodes, args.seed + 10_000),
        "defender": play(test, None, args.episodes, args.seed + 10_000),
    }
    print(
        f"robots of {args.plan} trained with one shared PPO policy for {args.timesteps} "
        f"timesteps (attacker: {args.attacker}); per episode over {args.episodes} episodes:"
    )
    for who, row in out.items():
        print(
            f"  {who:<9} reward {row['reward']:8.3f}  tasks served {row['tasks']:5.2f}  "
            f"alarms {row['alarms']:5.2f}  intrusions {row['intrusions']:5.2f}"
        )
    return out


if __name__ == "__main__":
    main()
