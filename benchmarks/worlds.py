"""Generated worlds: how long one takes, and a figure of twelve of them.

Times :func:`secenv.worlds.random_world` (default sizes, and 3 teams of 2 robots) and
:func:`secenv.worlds.vulnerable_world` over ``--seeds`` seeds each, every world with its plan
(the generator's keyframe plan, audited as it is built), and prints the median and the 90th
percentile. ``--figure PATH`` draws twelve worlds (six secured, six vulnerable) with their
plans and audited windows (vulnerable windows in red).

    .venv/bin/python benchmarks/worlds.py [--seeds 30] [--figure docs/results/worlds.png]
"""

from __future__ import annotations

import argparse
import sys
import time

import numpy as np

from secenv.security import audit
from secenv.worlds import random_world, vulnerable_world


def timed(make, seeds: int) -> list[float]:
    out = []
    for s in range(seeds):
        t0 = time.perf_counter()
        make(s)
        out.append(time.perf_counter() - t0)
    return out


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=30)
    ap.add_argument("--figure", default=None)
    args = ap.parse_args()
    makers = [
        ("random_world(seed)", random_world),
        (
            "random_world(seed, teams=3, robots_per_team=2)",
            lambda s: random_world(s, teams=3, robots_per_team=2),
        ),
        ("vulnerable_world(seed)", vulnerable_world),
    ]
    print(f"{'generator':<50}{'median s':>10}{'p90 s':>8}{'max s':>8}  ({args.seeds} seeds)")
    for name, make in makers:
        t = np.array(timed(make, args.seeds))
        print(f"{name:<50}{np.median(t):>10.2f}{np.quantile(t, 0.9):>8.2f}{t.max():>8.2f}")
    if args.figure:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        from secenv.viz.plotting import draw_plan, draw_scenario

        fig, axes = plt.subplots(3, 4, figsize=(16, 12))
        plans = [random_world(s) for s in range(6)] + [vulnerable_world(s) for s in range(6)]
        for ax, plan in zip(axes.ravel(), plans, strict=True):
            report = audit(plan)
            draw_scenario(ax, plan.scenario)
            draw_plan(ax, plan, report)  # draw_scenario set the limits: the whole workspace
            kind = "secure" if report.secure else f"{len(report.vulnerable)} vulnerable"
            ax.set_title(f"{plan.scenario.name}: {len(plan.robots)} robots, {kind}", fontsize=9)
            if ax.get_legend() is not None:
                ax.get_legend().remove()
        fig.tight_layout()
        fig.savefig(args.figure, dpi=70)
        print(f"wrote {args.figure}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
