"""Robots and attacker as two RLlib policies, trained together with PPO (multi-agent).

    python examples/rllib_multiagent.py [--plan thesis_6_6_admm] [--iterations 5]

The PettingZoo parallel env goes to RLlib through RLlib's own ``ParallelPettingZooEnv`` and the
usual ``register_env`` (no wrapper of ours). Two policies: ``robots``, shared by every robot
(they have one observation and action space), and ``attacker``. Each training iteration prints
the mean episode return of each policy and the env steps sampled so far. Needs the ``rllib``
extra (``pip install -e '.[rllib]'``: ``ray[rllib]`` 2.61, which pins gymnasium 1.2.2).

Everything runs in this process (no remote env runners: ``--runners 0``); ``ray.init`` is
local, with ``--cpus`` CPUs.
"""

from __future__ import annotations

import argparse
from typing import Any


def policy_of(agent_id: str, *args: Any, **kwargs: Any) -> str:
    """RLlib's policy mapping: the attacker agent to ``attacker``, every robot to ``robots``."""
    return "attacker" if agent_id == "attacker" else "robots"


def make_env(config: dict) -> Any:
    """The env creator for ``register_env``: secenv's parallel env in RLlib's wrapper."""
    from ray.rllib.env.wrappers.pettingzoo_env import ParallelPettingZooEnv

    import secenv

    return ParallelPettingZooEnv(secenv.parallel_env(plan=config.get("plan", "thesis_6_6_admm")))


def main(argv: list[str] | None = None) -> list[dict[str, float]]:
    import warnings

    import ray
    from ray.rllib.algorithms.ppo import PPOConfig
    from ray.rllib.core.rl_module.multi_rl_module import MultiRLModuleSpec
    from ray.rllib.core.rl_module.rl_module import RLModuleSpec
    from ray.tune.registry import register_env

    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--plan", default="thesis_6_6_admm", help="a plan or its name")
    ap.add_argument("--iterations", type=int, default=5)
    ap.add_argument("--batch", type=int, default=400, help="env steps per training iteration")
    ap.add_argument("--runners", type=int, default=0, help="remote env runners (0: in process)")
    ap.add_argument("--cpus", type=int, default=1)
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args(argv)
    warnings.filterwarnings("ignore", category=DeprecationWarning)
    ray.init(num_cpus=args.cpus, include_dashboard=False, log_to_driver=False)
    try:
        register_env("secenv", make_env)
        config = (
            PPOConfig()
            .environment("secenv", env_config={"plan": args.plan})
            .env_runners(num_env_runners=args.runners, rollout_fragment_length="auto")
            .multi_agent(policies={"robots", "attacker"}, policy_mapping_fn=policy_of)
            .rl_module(
                rl_module_spec=MultiRLModuleSpec(
                    rl_module_specs={"robots": RLModuleSpec(), "attacker": RLModuleSpec()}
                )
            )
            .training(
                train_batch_size_per_learner=args.batch,
                minibatch_size=min(128, args.batch),
                num_epochs=2,
            )
            .debugging(seed=args.seed)
        )
        algo = config.build_algo()
        rows = []
        for it in range(args.iterations):
            result = algo.train()
            runners = result["env_runners"]
            returns = runners.get("module_episode_returns_mean", {})
            row = {
                "iteration": it,
                "robots": float(returns.get("robots", float("nan"))),
                "attacker": float(returns.get("attacker", float("nan"))),
                "steps": int(result.get("num_env_steps_sampled_lifetime", 0)),
            }
            rows.append(row)
            print(
                f"iteration {it:3d}: robots return {row['robots']:+.3f}, attacker return "
                f"{row['attacker']:+.3f}, {row['steps']} env steps"
            )
        algo.stop()
    finally:
        ray.shutdown()
    print(f"RLlib PPO: policies robots and attacker trained on {args.plan}")
    return rows


if __name__ == "__main__":
    main()
