"""The thesis's ADMM experiments (Secs. 3.4, 4.5, 4.5.1) from the shipped scenarios.

    python -m baselines.planners.admm.experiments [--out runs/admm]

Runs, each from the planner's defaults (straight lines, the ``continuation`` strategy, whose
stages follow the thesis's own chain Fig. 3-1 -> 3-2 -> 4-5 inside one call, so no run needs
another's result):

- Fig. 3-1: ``thesis_3_4_free``, velocity only;
- Fig. 3-2: ``thesis_3_4_forbidden``, forbidden regions added;
- Fig. 4-5: ``thesis_4_5``, waypoint and co-observations added;
- Fig. 4-7: ``thesis_4_5_1``, schedule + camera with reachability constraints (secured), and
  the same without reachability (unsecured) for comparison.

Writes one figure per run (trajectories, regions, information contour and, where there is a
co-observation schedule, the window regions: safe outlined, vulnerable filled red) and a
Markdown table with min/max of ``diag(Y_T)`` next to the thesis's figures, the audit result,
iterations and solve time.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from baselines.planners.admm import plan_admm
from secenv.outputs import atomic_write_text
from secenv.scenario import load_scenario
from secenv.security import audit
from secenv.viz.plotting import figure

#: (figure, scenario, secured, thesis (max, min) of diag(Y_T))
RUNS = [
    ("fig_3_1", "thesis_3_4_free", False, (5.5, 1.8)),
    ("fig_3_2", "thesis_3_4_forbidden", False, (7.2, 1.4)),
    ("fig_4_5", "thesis_4_5", False, (10.0, 1.3)),
    ("fig_4_7", "thesis_4_5_1", True, None),
    ("fig_4_7_unsecured", "thesis_4_5_1", False, None),
]


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--out", default="runs/admm", help="output folder")
    args = ap.parse_args(argv)
    out = Path(args.out)
    rows = [
        "| figure | scenario | secured | stages | diag(Y_T) max / min | thesis max / min | "
        "vulnerable windows | iterations | time [s] |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for name, scen, secured, thesis in RUNS:
        sc = load_scenario(scen)
        plan = plan_admm(sc, secured=secured)
        rep = audit(plan)
        m = plan.metadata
        plan.save(out / f"{name}.json")
        figure(
            plan,
            out / f"{name}.png",
            rep if sc.schedule else None,  # windows of start-to-goal only would cover the map
            information=True,
            title=f"{name}: {scen} ({m['planner']})\ndiag(Y_T) max {m['info_max']:.2f} "
            f"min {m['info_min']:.2f}, {len(rep.vulnerable)} vulnerable windows",
        )
        th = f"{thesis[0]} / {thesis[1]}" if thesis else "-"
        rows.append(
            f"| {name} | {scen} | {secured} | {' -> '.join(st['stage'] for st in m['stages'])} "
            f"| {m['info_max']:.2f} / {m['info_min']:.2f} "
            f"| {th} | "
            f"{len(rep.vulnerable)} of {len(rep.windows)} | {m['iterations']} | "
            f"{m['solve_time_s']:.1f} |"
        )
        print(rows[-1], flush=True)
    atomic_write_text(out / "table.md", "\n".join(rows) + "\n")
    print(f"wrote {out}/table.md and one figure and plan per run")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
