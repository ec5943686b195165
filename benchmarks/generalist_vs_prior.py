"""What a trained generalist does where it loses to its prior, side by side on the same episodes.

The generalist's actions are offsets from its prior (the greedy aim prior then the chain
filter, :mod:`baselines.attackers.chain_filter`): a zero network output is the prior. For each
plan named, the same episodes (seeds from ``EVAL_SEED``, as the held-out evaluation) are run
with the prior alone and with the network, and this prints, by ``SimCore.outcome``:

- each attacker's undetected rate, detected before / after the intrusion, and no intrusion;
- the prior's undetected episodes the network does not win, by what happened instead;
- along the network's own episodes: the size of its output (``|a_xy|`` of the aim offset,
  ``a_e`` of the engage offset) and how far the command it sends is from the one the prior
  would send in the same state (metres per step, and the share of steps where they differ by
  more than a tenth of a step), before and after the first step at which they differ.

    .venv/bin/python benchmarks/generalist_vs_prior.py --run runs/gen/base_s1 \\
        --plans vulnerable_1037 vulnerable_1038 [--episodes 200]

Plan names are ``KIND_SEED`` of :func:`secenv.worlds.family` (``vulnerable_1037``).
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from baselines.attackers.generalist import EVAL_SEED, PlanTools, plan_set, plan_tools
from secenv.env import BatchedEnv


def _episodes(tl: PlanTools, model, episodes: int) -> dict:
    """Run ``episodes`` with the network (``model``; ``None``: the prior alone), recording
    per step its raw output and the mapped commands of the network and of the prior."""
    env = BatchedEnv(plan=tl.plan, batch_size=episodes)
    out = env.reset(list(range(EVAL_SEED, EVAL_SEED + episodes)))
    raw, gap = [], []
    while not out.done.all():
        obs = out.attacker_obs
        zero = np.zeros((episodes, 3))
        a = zero if model is None else model.predict(tl.features(obs), deterministic=True)[0]
        a = np.clip(np.asarray(a, dtype=np.float64), -1.0, 1.0)
        cmd = tl.actions(obs, a)
        ref = tl.actions(obs, zero)
        raw.append(a)
        gap.append(np.linalg.norm(cmd[:, :2] - ref[:, :2], axis=1) * tl.plan.scenario.step_length)
        out = env.step(None, cmd)
    o = env.core.outcome(env.state)
    return {
        "undetected": o.undetected,
        "before": o.detected_before,
        "after": o.detected_after,
        "intruded": o.intruded,
        "raw": np.stack(raw, 1),  # (B, T, 3)
        "gap": np.stack(gap, 1),  # (B, T) metres
        "L": tl.plan.scenario.step_length,
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--run", required=True, help="a generalist run folder (model.zip)")
    ap.add_argument("--model", default="model.zip", help="the model file in the run folder")
    ap.add_argument("--plans", nargs="+", required=True)
    ap.add_argument("--episodes", type=int, default=200)
    ap.add_argument("--cache", default="runs/generalist_plans")
    args = ap.parse_args()
    from stable_baselines3 import PPO

    run = Path(args.run)
    cfg = json.loads((run / "generalist.json").read_text())["config"]
    model = PPO.load(run / args.model, device="cpu")
    n = args.episodes
    for name in args.plans:
        kind, seed = name.rsplit("_", 1)
        (plan,) = plan_set(kind, int(seed), 1, args.cache)
        tl = plan_tools(plan, cfg["checks"], cfg["regions"])
        pr, nw = _episodes(tl, None, n), _episodes(tl, model, n)
        print(f"\n{name} ({n} episodes, seeds {EVAL_SEED}..)")
        print(f"{'':10} {'undetected':>10} {'det. before':>11} {'det. after':>10} {'no intr.':>9}")
        for label, r in (("prior", pr), ("network", nw)):
            print(
                f"{label:10} {r['undetected'].mean():>10.1%} {r['before'].mean():>11.1%} "
                f"{r['after'].mean():>10.1%} {(~r['intruded']).mean():>9.1%}"
            )
        lost = pr["undetected"] & ~nw["undetected"]
        print(
            f"prior wins, network does not: {int(lost.sum())} episodes: network detected "
            f"before {int((lost & nw['before']).sum())}, after {int((lost & nw['after']).sum())}"
            f", no intrusion {int((lost & ~nw['intruded']).sum())}; network wins, prior does "
            f"not: {int((nw['undetected'] & ~pr['undetected']).sum())}"
        )
        raw, gap, L = nw["raw"], nw["gap"], nw["L"]
        differs = gap > 0.1 * L
        first = np.where(differs.any(1), differs.argmax(1), -1)
        print(
            f"network output: mean |a_xy| {np.linalg.norm(raw[..., :2], axis=2).mean():.3f}, "
            f"mean a_e {raw[..., 2].mean():+.3f} (min {raw[..., 2].min():+.3f}); command "
            f"against the prior's in the same state: mean {gap.mean():.3f} m/step "
            f"(step {L:.3f} m), differs by > 0.1 step on {differs.mean():.1%} of steps"
        )
        for label, rows in (("lost", lost), ("other", ~lost)):
            if rows.any():
                f = first[rows]
                print(
                    f"  {label:5} episodes: first differing step median "
                    f"{np.median(f[f >= 0]) if (f >= 0).any() else float('nan'):.0f} "
                    f"(never in {int((f < 0).sum())} of {int(rows.sum())}); mean |a_xy| per step "
                    + " ".join(
                        f"{v:.2f}" for v in np.linalg.norm(raw[rows][..., :2], axis=2).mean(0)
                    )
                )


if __name__ == "__main__":
    main()
