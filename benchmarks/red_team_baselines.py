"""The red team of the deviations without a trained network: the generalist's prior alone, the
white-box deviation attacker and the oracle on the held-out plans of the ``tasks`` family, with
the deviation certificate on and off, by the one outcome rule (``SimCore.outcome``).

The columns of the red-team table in ``docs/results/generalist.md`` that need no training,
measured the way :func:`baselines.attackers.generalist.evaluate_held_out` measures them (same
plans, same episode seeds, same attackers); the trained generalist's column comes from
``python -m baselines.attackers.generalist --family tasks --no-certificate``.

    .venv/bin/python benchmarks/red_team_baselines.py [--plans 50] [--episodes 200]
        [--team-watch]
"""

from __future__ import annotations

import argparse
import time
from dataclasses import replace

from baselines.attackers.generalist import (
    EVAL_SEED,
    GeneralistConfig,
    _oracle_rate,
    _policy,
    _run_outcomes,
    _run_policy,
    family_plans,
    plan_tools,
)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--plans", type=int, default=50, help="held-out plans (seeds from 5000)")
    ap.add_argument("--episodes", type=int, default=200)
    ap.add_argument("--team-watch", action="store_true")
    ap.add_argument("--cache", default="runs/generalist_plans")
    args = ap.parse_args()
    cfg = replace(
        GeneralistConfig(family="tasks"), held_out_vulnerable=0, held_out_secured=args.plans
    )
    t0 = time.perf_counter()
    plans = family_plans(cfg, "held_out", args.cache)
    extra = {"team_watch": True} if args.team_watch else {}
    n = args.episodes
    print(f"{len(plans)} held-out tasks plans, {n} episodes each (seeds from {EVAL_SEED}) {extra}")
    print(
        "| certificate | episodes | prior alone undetected | plans it wins | detected before / "
        "after the intrusion | where its intrusions began | white-box deviation attacker | "
        "oracle | episodes with an honest robot's intrusion |"
    )
    print("|---|---|---|---|---|---|---|---|---|")
    for cert in (False, True):
        opt = {**extra, "deviation_certificate": cert}
        und = wins = before = after = white = oracle = honest = 0
        where: dict[str, int] = {}
        for plan in plans:
            tl = plan_tools(plan, cfg.checks, cfg.regions)
            r = _run_outcomes(tl, _policy(None, tl), n, EVAL_SEED, **opt)
            und += round(r["undetected"] * n)
            wins += r["undetected"] > 0
            before += round(r["detected_before"] * n)
            after += round(r["detected_after"] * n)
            for k, v in r["where"].items():
                if k == "honest robot intruded":
                    honest += v
                else:
                    where[k] = where.get(k, 0) + v
            white += round(_run_policy(tl, "deviation", n, EVAL_SEED, **opt)[0] * n)
            oracle += round(_oracle_rate(tl, n, EVAL_SEED, **opt) * n)
        print(
            f"| {'on' if cert else 'off'} | {len(plans) * n:,} | {und} | {wins} | {before} / "
            f"{after} | {where or 'none'} | {white} | {oracle} | {honest} |",
            flush=True,
        )
    print(f"\n{time.perf_counter() - t0:.0f} s")


if __name__ == "__main__":
    main()
