"""Learned robots against the built-in defender: tasks, information, false alarms, intrusions.

Trains the robots of a plan with one shared PPO policy (SuperSuit's vector conversion of
:func:`secenv.robots_env` + stable-baselines3: independent PPO with parameter sharing), over
``--seeds`` training seeds, then plays ``--episodes`` episodes per (defender, attacker) cell
with the learned robots and with the built-in ``AssignmentDefender`` (the env's default
defender, which drives robots given no action), and prints one row per cell:

* tasks served per episode;
* information gathered per episode: the sum over steps and robots of the mean measurement
  information at the robot's position over the field points (eq. 2.4; the ``info_reward``
  term's quantity);
* false alarms: the share of episodes with an alarm while the attacker never drove a robot;
* undetected intrusions: the share of episodes where a robot entered a forbidden region and no
  alarm came by the end.

The robots' reward is the env's: +1 per task served, -1 per alarm naming the robot, plus
``--info-reward`` times the information gathered. Every number comes from this run; the learned
rows give the mean and the range over the training seeds.

    pip install -e '.[supersuit]'
    .venv/bin/python benchmarks/learned_defenders.py [--plan thesis_6_6_admm] [--seeds 3]
        [--timesteps 50000] [--episodes 1000] [--attackers honest,oracle,bold,random]
"""

from __future__ import annotations

import argparse
import sys
import time

import numpy as np

try:
    import supersuit as ss
except ImportError:  # a missing library must not print a number
    sys.exit("supersuit is not installed: pip install -e '.[supersuit]' (the training needs it)")


def play(plan: str, attacker: str, policy, episodes: int, seed: int) -> dict[str, float]:
    """The four measures over ``episodes`` episodes (module docstring); ``policy`` ``None``:
    the built-in defender drives the robots."""
    import secenv
    from secenv.mapping import InformationField

    env = secenv.robots_env(plan=plan, attacker=attacker)
    field = InformationField.from_scenario(env.plan.scenario)
    tasks = info = false_alarm = undetected = 0.0
    for k in range(episodes):
        obs, _ = env.reset(seed=seed + k)
        alarms = intrusions = 0
        driven = False
        while env.agents:
            if policy is None:
                actions = {}
            else:
                agents = list(obs)
                act, _ = policy.predict(np.stack([obs[a] for a in agents]), deterministic=True)
                actions = dict(zip(agents, act, strict=True))
            obs, _, _, _, infos = env.step(actions)
            tasks += sum(i["tasks_served"] for i in infos.values())
            driven |= any(i["driven"] for i in infos.values())
            att = env.attacker_info()
            alarms += att["alarms"]
            intrusions += att["intrusions"]
            pos = env.env._env.state.pos  # (1, N, 2)
            info += float(field.measure(pos).mean(axis=-1).sum())
        false_alarm += alarms > 0 and not driven
        undetected += intrusions > 0 and alarms == 0
    n = float(episodes)
    return {
        "tasks": tasks / n,
        "info": info / n,
        "false_alarms": false_alarm / n,
        "undetected": undetected / n,
    }


def train(plan: str, attacker: str, timesteps: int, seed: int, info_reward: float):
    from stable_baselines3 import PPO
    from stable_baselines3.common.utils import set_random_seed

    import secenv

    env = secenv.robots_env(plan=plan, attacker=attacker, info_reward=info_reward)
    vec = ss.concat_vec_envs_v1(
        ss.pettingzoo_env_to_vec_env_v1(env), 1, num_cpus=0, base_class="stable_baselines3"
    )
    set_random_seed(seed)
    model = PPO("MlpPolicy", vec, n_steps=128, batch_size=128, verbose=0)
    model.learn(timesteps)
    return model


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--plan", default="thesis_6_6_admm")
    ap.add_argument("--seeds", type=int, default=3)
    ap.add_argument("--timesteps", type=int, default=50_000)
    ap.add_argument("--episodes", type=int, default=1000)
    ap.add_argument("--attackers", default="honest,oracle,bold,random")
    ap.add_argument("--train-attacker", default="honest", help="the attacker while training")
    ap.add_argument("--info-reward", type=float, default=0.0)
    args = ap.parse_args()
    attackers = args.attackers.split(",")
    t0 = time.perf_counter()
    models = [
        train(args.plan, args.train_attacker, args.timesteps, s, args.info_reward)
        for s in range(args.seeds)
    ]
    t_train = time.perf_counter() - t0
    print(
        f"{args.plan}: robots trained with one shared PPO policy, {args.timesteps} timesteps x "
        f"{args.seeds} seeds in {t_train:.0f} s (attacker while training: "
        f"{args.train_attacker}); {args.episodes} episodes per cell\n"
    )
    head = f"{'defender':<22}{'attacker':<9}{'tasks':>20}{'info':>22}{'false alarms':>22}"
    print(head + f"{'undetected':>22}")
    for att in attackers:
        rows = {"AssignmentDefender": [play(args.plan, att, None, args.episodes, 10_000)]}
        rows["learned (PPO shared)"] = [
            play(args.plan, att, m, args.episodes, 10_000) for m in models
        ]
        for who, runs in rows.items():
            cells = []
            for key, fmt in (
                ("tasks", "{:.2f}"),
                ("info", "{:.3f}"),
                ("false_alarms", "{:.1%}"),
                ("undetected", "{:.1%}"),
            ):
                v = np.array([r[key] for r in runs])
                text = fmt.format(v.mean())
                if len(v) > 1:
                    text += f" [{fmt.format(v.min())}-{fmt.format(v.max())}]"
                cells.append(f"{text:>22}" if key != "tasks" else f"{text:>20}")
            print(f"{who:<22}{att:<9}" + "".join(cells))
    print(f"\ntotal {time.perf_counter() - t0:.0f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
