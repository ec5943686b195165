"""Generated worlds: how long one takes, and a figure of twelve of them.

Times :func:`secenv.worlds.random_world` (default sizes, and 3 teams of 2 robots) and
:func:`secenv.worlds.vulnerable_world` over ``--seeds`` seeds each, every world with its plan
(the generator's keyframe plan, audited as it is built), and prints the median and the 90th
percentile. ``--figure PATH`` draws twelve worlds (six secured, six vulnerable) with their
plans and audited windows (vulnerable windows in red).

``--secured K`` also times the secured plans of K worlds per planner, as the shipped suites
make them: the secured ADMM planner on the scenario of ``random_world(seed, teams=3,
robots_per_team=1, clearance=0.35)`` (suite ``admm-20``), and the flow planner on the plan of
``vulnerable_world(seed, securable=True)`` (suite ``flow-20``). Every plan is audited; a
planner error counts as a failure and is printed.

    .venv/bin/python benchmarks/worlds.py [--seeds 30] [--secured 10] [--figure PATH]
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
    ap.add_argument("--secured", type=int, default=0, metavar="K")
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
    if args.secured:
        secured_plans(args.secured)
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


def secured_plans(k: int) -> None:
    """Time and audit the secured plans of ``k`` worlds per planner (module docstring)."""
    from secenv import registry

    cases = [
        (
            "admm (secured) on random_world(seed, teams=3, clearance=0.35)",
            "admm",
            lambda s: random_world(s, teams=3, robots_per_team=1, clearance=0.35).scenario,
        ),
        (
            "flow on vulnerable_world(seed, securable=True)",
            "flow",
            lambda s: vulnerable_world(s, securable=True),
        ),
    ]
    print(f"\n{'secured plans':<62}{'ok':>6}{'median s':>10}{'p90 s':>8}{'max s':>8}")
    for name, planner, source in cases:
        times, ok = [], 0
        for s in range(k):
            start = source(s)
            t0 = time.perf_counter()
            try:
                plan = registry.planners.get(planner).plan(start, {})
            except Exception as exc:  # a failure is a result here: print it and go on
                print(f"  seed {s}: {type(exc).__name__}: {str(exc)[:160]}")
                continue
            finally:
                times.append(time.perf_counter() - t0)
            ok += audit(plan).secure
        t = np.array(times)
        row = f"{np.median(t):>10.2f}{np.quantile(t, 0.9):>8.2f}{t.max():>8.2f}"
        print(f"{name:<62}{f'{ok}/{k}':>6}{row}")


if __name__ == "__main__":
    sys.exit(main())
