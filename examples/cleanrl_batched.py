"""A CleanRL-style loop over ``BatchedEnv``: REINFORCE for the attacker, in plain torch.

    python examples/cleanrl_batched.py [--plan thesis_4_5_1_admm_unsecured] [--iterations 50]

``BatchedEnv`` steps ``--batch`` episodes of one plan together as arrays (no autoreset: every
entry ends at the horizon ``T`` together, so one iteration is one batch of whole episodes). The
robots follow the built-in defender (robot actions ``None``). The policy is a Gaussian over the
attacker's ``[vx, vy, engage]``; the loss is REINFORCE with the batch's mean return as baseline.
Prints the mean return and the share of undetected intrusions (+1 rewards) per iteration.
"""

from __future__ import annotations

import argparse

import numpy as np


def main(argv: list[str] | None = None) -> list[dict[str, float]]:
    import torch

    from secenv.env.batched import BatchedEnv

    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--plan", default="thesis_4_5_1_admm_unsecured", help="a plan or its name")
    ap.add_argument("--batch", type=int, default=256, help="episodes per iteration")
    ap.add_argument("--iterations", type=int, default=50)
    ap.add_argument("--lr", type=float, default=3e-3)
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args(argv)
    torch.manual_seed(args.seed)
    env = BatchedEnv(plan=args.plan, batch_size=args.batch, attacker_shaping=0.01)
    out = env.reset([args.seed * 1_000_000 + k for k in range(args.batch)])
    dim = out.attacker_obs.shape[1]
    net = torch.nn.Sequential(torch.nn.Linear(dim, 64), torch.nn.Tanh(), torch.nn.Linear(64, 3))
    log_std = torch.nn.Parameter(torch.full((3,), -0.5))
    opt = torch.optim.Adam([*net.parameters(), log_std], lr=args.lr)
    scale = 1.0 / env.obs_bound
    history = []
    for it in range(args.iterations):
        seeds = [(args.seed * 1_000 + it + 1) * 1_000_000 + k for k in range(args.batch)]
        out = env.reset(seeds)
        logp = torch.zeros(args.batch)
        ret = np.zeros(args.batch)
        final = np.zeros(args.batch)
        while not out.done.all():
            obs = torch.as_tensor(out.attacker_obs * scale)
            dist = torch.distributions.Normal(net(obs), log_std.exp())
            act = dist.sample()
            logp = logp + dist.log_prob(act).sum(-1)
            out = env.step(None, act.numpy().astype(np.float32))
            ret += out.attacker_reward
            final = np.where(out.done, out.attacker_reward, final)
        adv = torch.as_tensor(ret - ret.mean(), dtype=torch.float32)
        loss = -(logp * adv).mean()
        opt.zero_grad()
        loss.backward()
        opt.step()
        row = {
            "iteration": it,
            "return": float(ret.mean()),
            "undetected": float(np.mean(final > 0.5)),
        }
        history.append(row)
        print(
            f"iteration {it:3d}: mean return {row['return']:+.3f}, "
            f"undetected intrusions {row['undetected']:.1%}"
        )
    return history


if __name__ == "__main__":
    main()
