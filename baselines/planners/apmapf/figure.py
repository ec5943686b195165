"""Figures like the thesis's Fig. 4-6 and 4-7: the grid plan and its meetings next to the
continuous plan the secured ADMM makes of it, with its audited windows.

    .venv/bin/python -m baselines.planners.apmapf.figure [--out docs/results/apmapf_pipeline.png]
        [--plan-out PLAN.json]

draws the pipeline on the generated world of ``docs/planners.md`` (three forbidden regions, no
schedule): ``random_world(6, teams=2, robots_per_team=1, cameras=False, meet=1.0,
forbidden=3, clearance=0.5)``, or on a scenario file given with ``--scenario``. It prints the
grid stage (SAT time, co-observations) and the ADMM stage (time, iterations, objective, audit);
``--plan-out`` keeps the plan, for ``secenv evaluate`` (the 1,000-episode figures of
``docs/planners.md``).
"""

from __future__ import annotations

import argparse
import sys
from typing import Any

from secenv.outputs import save_figure
from secenv.plan import Plan
from secenv.scenario import Scenario

#: the world of docs/planners.md (see the module docstring)
WORLD: dict[str, Any] = {
    "seed": 6,
    "teams": 2,
    "robots_per_team": 1,
    "cameras": False,
    "meet": 1.0,
    "forbidden": 3,
    "clearance": 0.5,
}


def draw_pipeline(scenario: Scenario, grid: Any, plan: Plan) -> Any:
    """A figure of two panels: the grid plan (``grid``: a
    :class:`~baselines.planners.apmapf.pipeline.GridPlan`), obstacle cells grey, safe cells
    red, each robot's path with its meetings ringed and labelled by step; and the continuous
    ``plan`` over the scenario with its audited windows."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.patches import Rectangle

    from secenv.security import audit
    from secenv.viz.plotting import draw_plan, draw_scenario

    fig, (left, right) = plt.subplots(1, 2, figsize=(13, 6.2))
    g, inst = grid.grid, grid.instance
    for i in range(inst.size):
        for j in range(inst.size):
            sq = g.square((i, j))
            colour = "0.45" if (i, j) in inst.obstacles else "#e06666"
            if (i, j) in inst.obstacles or (i, j) in inst.safes:
                left.add_patch(Rectangle(sq[0], g.cell, g.cell, color=colour, lw=0))
            else:
                left.add_patch(Rectangle(sq[0], g.cell, g.cell, fill=False, lw=0.3, ec="0.85"))
    colours = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    for k, path in enumerate(grid.cells):
        xy = [g.centre(c) for c in path]
        left.plot(*zip(*xy, strict=True), "-o", ms=3, color=colours[k % 10], label=f"team {k + 1}")
    for c in grid.schedule:
        a, b, t = c["teams"][0] - 1, c["teams"][1] - 1, c["t"]
        for r in (a, b):
            x, y = g.centre(grid.cells[r][t])
            left.plot(x, y, "o", ms=11, mfc="none", mec="k", mew=1.2)
        x, y = g.centre(grid.cells[a][t])
        left.annotate(f"{t}", (x, y), xytext=(5, 5), textcoords="offset points", fontsize=7)
    (x0, y0), (x1, y1) = scenario.bounds
    left.set_xlim(x0, x1)
    left.set_ylim(y0, y1)
    left.set_aspect("equal")
    left.legend(loc="upper right", fontsize=8)
    left.set_title(
        f"grid plan: {inst.size} x {inst.size} cells of {g.cell:g} m, "
        f"{len(grid.schedule)} meetings (ringed, step)",
        fontsize=10,
    )
    report = audit(plan)
    draw_scenario(right, scenario)
    draw_plan(right, plan, report)
    kind = "secure" if report.secure else f"{len(report.vulnerable)} vulnerable windows"
    right.set_title(
        f"secured ADMM from it: objective {plan.metadata['objective']:.3f}, audit {kind}",
        fontsize=10,
    )
    fig.tight_layout()
    return fig


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default="docs/results/apmapf_pipeline.png")
    ap.add_argument("--scenario", default=None, help="a scenario file or shipped name")
    ap.add_argument("--plan-out", default=None, help="where to write the secured plan")
    args = ap.parse_args(argv)
    from baselines.planners.apmapf.pipeline import plan_apmapf_admm, plan_grid
    from secenv.scenario import load_scenario
    from secenv.worlds import random_world

    if args.scenario is None:
        seed = WORLD["seed"]
        scenario = random_world(seed, **{k: v for k, v in WORLD.items() if k != "seed"}).scenario
    else:
        scenario = load_scenario(args.scenario)
    import time

    from secenv.security import audit

    t0 = time.perf_counter()
    grid = plan_grid(scenario)
    t1 = time.perf_counter()
    plan = plan_apmapf_admm(scenario, grid=grid)
    t2 = time.perf_counter()
    m = plan.metadata
    print(
        f"grid plan: {grid.instance.size} x {grid.instance.size} cells, SAT in {t1 - t0:.1f} s, "
        f"{len(grid.schedule)} co-observations; ADMM: {t2 - t1:.1f} s, {m['iterations']} "
        f"iterations, converged {m['converged']}, objective {m['objective']:.3f}; audit "
        f"{'secure' if audit(plan).secure else 'NOT SECURE'}"
    )
    save_figure(draw_pipeline(scenario, grid, plan), args.out, dpi=80)
    print(f"wrote {args.out}")
    if args.plan_out:
        print(f"wrote {plan.save(args.plan_out)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
