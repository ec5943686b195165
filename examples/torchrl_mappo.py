"""MAPPO for the robots with TorchRL (a shared actor, a centralized critic), then a comparison
with the built-in defender.

    python examples/torchrl_mappo.py [--plan thesis_6_6_admm] [--iterations 20] [--ippo]

The training is :func:`baselines.defenders.mappo.train_mappo`: the robots' own view
(:func:`secenv.robots_env`, the attacker played by ``--attacker``) through TorchRL's
``PettingZooWrapper``, all robots in one group (no wrapper of ours); a ``MultiAgentMLP`` actor
with shared parameters and a centralized ``MultiAgentMLP`` critic (``--ippo``: a critic per
robot), TorchRL's ``ClipPPOLoss`` with GAE. Each iteration prints the robots' mean reward per
step and the losses. The trained robots then play ``--episodes`` episodes
(:func:`secenv.evaluate.rollout.run_batch` with ``robots=``), as does the built-in defender,
and the script prints tasks served, alarms and undetected intrusions of both. Needs the ``dev``
extra (torchrl). The same robots as a BenchMARL task: :mod:`baselines.defenders.benchmarl_task`.
"""

from __future__ import annotations

import argparse


def main(argv: list[str] | None = None) -> list[dict[str, float]]:
    from baselines.defenders.mappo import MappoConfig, train_mappo
    from secenv import registry
    from secenv.env.batched import resolve
    from secenv.evaluate.rollout import run_batch

    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--plan", default="thesis_6_6_admm", help="a plan or its name")
    ap.add_argument("--attacker", default="oracle", help="a registered attacker")
    ap.add_argument("--iterations", type=int, default=20)
    ap.add_argument("--frames", type=int, default=400, help="env steps per iteration")
    ap.add_argument("--epochs", type=int, default=4)
    ap.add_argument("--minibatch", type=int, default=100)
    ap.add_argument("--ippo", action="store_true", help="a critic per robot's own observation")
    ap.add_argument("--episodes", type=int, default=100, help="evaluation episodes")
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args(argv)
    cfg = MappoConfig(
        attacker=args.attacker,
        iterations=args.iterations,
        frames=args.frames,
        epochs=args.epochs,
        minibatch=args.minibatch,
        centralised=not args.ippo,
        seed=args.seed,
    )
    plan = resolve(None, args.plan)
    robots, history = train_mappo(plan, cfg)
    for row in history:
        print(
            f"iteration {row['iteration']:3d}: robots' mean reward per step {row['reward']:+.4f}, "
            f"policy loss {row['loss_objective']:+.4f}, critic loss {row['loss_critic']:.4f}"
        )
    attacker = registry.attackers.get(args.attacker)(plan)
    seeds = list(range(10**6, 10**6 + args.episodes))
    for who, policy in (("built-in defender", None), (robots.name, robots)):
        runs = run_batch(plan, attacker, seeds, robots=policy)
        alarmed = (runs.first_alarm >= 0).mean()
        print(
            f"{who:<18} vs {args.attacker}: tasks served {runs.served.mean():.2f} per episode, "
            f"episodes with an alarm {alarmed:.1%}, undetected {runs.undetected.mean():.1%} "
            f"({args.episodes} episodes)"
        )
    n = robots.shape[0]
    print(f"TorchRL {robots.name.split()[0]}: {n} robots, one shared actor, trained on {args.plan}")
    return history


if __name__ == "__main__":
    main()
