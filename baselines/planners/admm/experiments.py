"""The thesis's ADMM experiments (Secs. 3.4, 4.5, 4.5.1) from the shipped scenarios.

    python -m baselines.planners.admm.experiments [--out runs/admm]

Runs, in order (each initialized as in the thesis):

- Fig. 3-1: ``thesis_3_4_free``, velocity only, from straight lines;
- Fig. 3-2: ``thesis_3_4_forbidden``, forbidden regions added, from the Fig. 3-1 result;
- Fig. 4-5: ``thesis_4_5``, waypoint and co-observations added, from the Fig. 3-2 result;
- Fig. 4-7: ``thesis_4_5_1``, schedule + camera with reachability constraints (secured), from
  straight lines, and the same without reachability (unsecured) for comparison. These two start
  with the penalty ``rho = 0.01`` (the others with 1): on this problem a small initial penalty
  lets the first iterations spread the robots out and gives a much better local optimum.

Writes one figure per run (trajectories, regions, information contour and, where there is a
co-observation schedule, the window regions: safe outlined, vulnerable filled red) and a
Markdown table with min/max of ``diag(Y_T)`` next to the thesis's figures, the audit result,
iterations and solve time.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from baselines.planners.admm import ADMMSettings, plan_admm
from secenv.plan import atomic_write_text
from secenv.scenario import load_scenario
from secenv.security import audit
from secenv.viz.plotting import figure

#: (figure, scenario, secured, initialize from, initial penalty, thesis (max, min) of diag(Y_T))
RUNS = [
    ("fig_3_1", "thesis_3_4_free", False, None, 1.0, (5.5, 1.8)),
    ("fig_3_2", "thesis_3_4_forbidden", False, "fig_3_1", 1.0, (7.2, 1.4)),
    ("fig_4_5", "thesis_4_5", False, "fig_3_2", 1.0, (10.0, 1.3)),
    ("fig_4_7", "thesis_4_5_1", True, None, 0.01, None),
    ("fig_4_7_unsecured", "thesis_4_5_1", False, None, 0.01, None),
]


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--out", default="runs/admm", help="output folder")
    args = ap.parse_args(argv)
    out = Path(args.out)
    plans = {}
    rows = [
        "| figure | scenario | secured | rho0 | diag(Y_T) max / min | thesis max / min | "
        "vulnerable windows | iterations | time [s] |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for name, scen, secured, init, rho, thesis in RUNS:
        sc = load_scenario(scen)
        plan = plan_admm(sc, init=plans.get(init), secured=secured, settings=ADMMSettings(rho=rho))
        plans[name] = plan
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
            f"| {name} | {scen} | {secured} | {rho:g} | {m['info_max']:.2f} / {m['info_min']:.2f} "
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
