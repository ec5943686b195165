"""The APMAPF -> ADMM pipeline on generated worlds with no schedule: how often, how fast, secure?

For each seed, the world ``random_world(seed, teams=2, robots_per_team=1, meet=1.0,
forbidden=4, clearance=0.5)`` (two teams, up to four forbidden boxes, cameras) loses its
schedule. Its cameras stay: the grid ignores them, so they only add checks that the audit
counts. :func:`~baselines.planners.apmapf.pipeline.plan_grid` looks for a covering grid plan of
``T + 1`` positions (SAT, or UNSAT: proven none), and where there is one the secured ADMM
starts from it (:func:`~baselines.planners.apmapf.pipeline.plan_apmapf_admm`). Prints one row
per world (regions, grid answer and time, co-observations, grid plan audit, ADMM time,
converged, audit, objective) and the totals.

    .venv/bin/python benchmarks/apmapf_pipeline.py [--seeds 20]
"""

from __future__ import annotations

import argparse
import sys
import time

from baselines.planners.admm import ADMMError
from baselines.planners.apmapf.pipeline import plan_apmapf_admm, plan_grid
from secenv.errors import InputError
from secenv.security import audit
from secenv.worlds import random_world

WORLD = {"teams": 2, "robots_per_team": 1, "meet": 1.0, "forbidden": 4, "clearance": 0.5}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=20)
    args = ap.parse_args()
    print(
        f"{'seed':>4} {'regions':>7} {'grid':>6} {'grid s':>7} {'coobs':>5} {'grid plan':>10} "
        f"{'admm s':>7} {'converged':>9} {'audit':>8} {'objective':>9}"
    )
    tally = {"worlds": 0, "with regions": 0, "grid SAT": 0, "secured": 0}
    for seed in range(args.seeds):
        world = random_world(seed, **WORLD).scenario
        sc = type(world).from_dict({**world.to_dict(), "schedule": []}, source=world.name)
        tally["worlds"] += 1
        tally["with regions"] += bool(sc.forbidden)
        t0 = time.perf_counter()
        try:
            grid = plan_grid(sc)
        except InputError:
            print(f"{seed:>4} {len(sc.forbidden):>7} {'UNSAT':>6} {time.perf_counter() - t0:>7.1f}")
            continue
        t_grid = time.perf_counter() - t0
        tally["grid SAT"] += 1
        grid_ok = "secure" if audit(grid.plan).secure else "VULN"
        t1 = time.perf_counter()
        try:
            plan = plan_apmapf_admm(sc)
        except ADMMError as exc:
            print(
                f"{seed:>4} {len(sc.forbidden):>7} {'SAT':>6} {t_grid:>7.1f} "
                f"{len(grid.schedule):>5} {grid_ok:>10} admm failed: {str(exc)[:60]}"
            )
            continue
        t_admm = time.perf_counter() - t1
        secure = audit(plan).secure
        tally["secured"] += secure
        print(
            f"{seed:>4} {len(sc.forbidden):>7} {'SAT':>6} {t_grid:>7.1f} {len(grid.schedule):>5} "
            f"{grid_ok:>10} {t_admm:>7.1f} {plan.metadata['converged']!s:>9} "
            f"{'secure' if secure else 'VULN':>8} {plan.metadata['objective']:>9.3f}"
        )
    print(", ".join(f"{k}: {v}" for k, v in tally.items()))
    return 0


if __name__ == "__main__":
    sys.exit(main())
