"""Robots and attacker as two TorchRL groups (one shared robot policy, no padding).

    python examples/torchrl_groups.py [--plan thesis_6_6_admm] [--steps 20]

Wraps the PettingZoo parallel env with TorchRL's ``PettingZooWrapper`` (no wrapper of ours),
runs TorchRL's ``check_env_specs``, and rolls out ``--steps`` steps with random actions. Prints
the groups' observation and action shapes and the rewards summed per group: the shapes a MAPPO
or IPPO trainer (BenchMARL, TorchRL's own) would see. Needs the ``dev`` extra (torchrl).
"""

from __future__ import annotations

import argparse


def main(argv: list[str] | None = None) -> dict[str, tuple]:
    import warnings

    from torchrl.envs.libs.pettingzoo import PettingZooWrapper
    from torchrl.envs.utils import check_env_specs

    import secenv

    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--plan", default="thesis_6_6_admm", help="a plan or its name")
    ap.add_argument("--steps", type=int, default=20)
    args = ap.parse_args(argv)
    pz = secenv.parallel_env(plan=args.plan)
    robots = [a for a in pz.possible_agents if a != "attacker"]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)  # TorchRL's PettingZoo version notice
        env = PettingZooWrapper(
            env=pz,
            group_map={"robots": robots, "attacker": ["attacker"]},
            use_mask=False,
            categorical_actions=False,
        )
    check_env_specs(env)
    roll = env.rollout(args.steps)
    shapes = {
        group: (tuple(roll[group, "observation"].shape), tuple(roll[group, "action"].shape))
        for group in ("robots", "attacker")
    }
    for group, (obs, act) in shapes.items():
        reward = float(roll["next", group, "reward"].sum())
        print(f"group {group}: observation {obs}, action {act}, reward summed {reward:+.3f}")
    print(f"check_env_specs passed; {args.steps} random steps on {args.plan}")
    return shapes


if __name__ == "__main__":
    main()
