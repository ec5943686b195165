"""Planning time against size (issue 33 item 5): teams and horizon, for the secured ADMM on
the given schedule, schedule synthesis from no schedule and the flow planner (extra robots).

    python benchmarks/scale.py [--teams 2,4,8,16,32] [--horizons 20,40] [--budget 300]
        [--plot docs/results/scale.png]

The problems are the ladder of ``benchmarks/planner.py``, :func:`lanes` ``(teams, T)``: pairs
of one-robot teams on two lanes 1 m apart, each pair co-observing every 4 steps, a 0.6 m
forbidden square above each pair's upper lane (teams = robots here). Per problem:

- ``secured ADMM``: ``SECURED.plan`` with the lanes' schedule, ``--solver admm`` (the ADMM's
  own scaling; ``auto`` would pick IPOPT up to 8 teams), ``time_budget`` = ``--budget``;
- ``synthesis``: :func:`synthesize_schedule` on the problem with its schedule removed,
  ``time_budget`` = ``--budget`` (co-observations synthesized against the lanes' own);
- ``flow``: ``FLOW.plan`` on the problem with its schedule removed (an unsecured ADMM plan,
  then cross-trajectory robots; ``time_budget`` = ``--budget`` for the unsecured solve).

Each plan is audited (:func:`secenv.security.audit`); a row gives the wall time of the whole
call, whether the plan audits secure, the robots (flow: with its extra ones), the
co-observations and the objective, or why no plan came back. The plot (``--plot``) draws time
against teams per planner and horizon, log-log, failures as crosses at their time.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "benchmarks"))

from planner import lanes  # noqa: E402

from baselines.planners.registered import ADMM_DEFAULTS, FLOW, SECURED  # noqa: E402
from baselines.planners.synthesis import (  # noqa: E402
    SynthesisSettings,
    scenario_without,
    synthesize_schedule,
)
from secenv.errors import InputError, SolverError  # noqa: E402
from secenv.plan import Plan  # noqa: E402
from secenv.scenario import Scenario  # noqa: E402
from secenv.security import audit  # noqa: E402

PLANNERS = ("secured ADMM", "synthesis", "flow")


def run(planner: str, sc: Scenario, budget: float) -> dict[str, Any]:
    """One planner on one problem: time, secure, robots, co-observations, objective."""
    t0 = time.perf_counter()
    try:
        if planner == "secured ADMM":
            s = {**ADMM_DEFAULTS, "solver": "admm", "time_budget": budget}
            plan: Plan = SECURED.plan(sc, s)
        elif planner == "synthesis":
            plan = synthesize_schedule(scenario_without(sc), [], SynthesisSettings(budget))
        else:
            plan = FLOW.plan(scenario_without(sc), {"time_budget": budget})
    except (InputError, SolverError) as exc:
        return {"ok": False, "time": time.perf_counter() - t0, "why": str(exc)[:80]}
    took = time.perf_counter() - t0
    rep = audit(plan)
    if planner == "synthesis":
        coobs = plan.metadata["synthesis"]["coobservations"]
    else:  # the secured ADMM keeps the lanes' schedule; flow adds robots, not co-observations
        coobs = len(sc.schedule) if planner == "secured ADMM" else 0
    return {
        "ok": rep.secure,
        "time": took,
        "robots": len(plan.robot_ids),
        "coobs": coobs,
        "objective": float(plan.metadata.get("objective", float("nan"))),
        "why": "" if rep.secure else f"{len(rep.vulnerable)} windows vulnerable",
    }


def read_table(path: Path) -> list[tuple[str, int, int, dict[str, Any]]]:
    """The rows of a table printed by :func:`main` (for ``--from-table``)."""
    rows = []
    for line in path.read_text().splitlines():
        cells = [c.strip() for c in line.strip().strip("|").split("|")]
        if len(cells) < 5 or cells[2] not in PLANNERS:
            continue
        rows.append(
            (
                cells[2],
                int(cells[0]),
                int(cells[1]),
                {"ok": cells[3] == "yes", "time": float(cells[4])},
            )
        )
    return rows


def plot(rows: list[tuple[str, int, int, dict[str, Any]]], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6.4, 4.2))
    styles = {"secured ADMM": "C0", "synthesis": "C1", "flow": "C2"}
    horizons = sorted({h for _, _, h, _ in rows})
    marks = ["o", "s", "^", "D"]
    for planner in PLANNERS:
        for j, h in enumerate(horizons):
            pts = [(n, r) for p, n, hh, r in rows if p == planner and hh == h]
            if not pts:
                continue
            xs, ys = [n for n, _ in pts], [r["time"] for _, r in pts]
            ax.plot(
                xs,
                ys,
                "-",
                color=styles[planner],
                marker=marks[j % 4],
                ms=4,
                label=f"{planner}, T {h}",
            )
            bad = [(n, r["time"]) for n, r in pts if not r["ok"]]
            if bad:
                ax.plot(*zip(*bad, strict=True), "x", color="k", ms=8)
    ax.set_xscale("log", base=2)
    ax.set_yscale("log")
    ax.set_xlabel("teams (one robot each; flow adds its own)")
    ax.set_ylabel("wall time (s)")
    ax.set_title("planning time on lanes(teams, T); x: no secure plan")
    ax.legend(fontsize=7)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=120)


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--teams", default="2,4,8,16,32", help="even team counts (default 2..32)")
    ap.add_argument("--horizons", default="20,40", help="horizons T (default 20,40)")
    ap.add_argument("--budget", type=float, default=300.0, help="seconds per planner and rung")
    ap.add_argument("--planners", default=",".join(PLANNERS), help="which planners to run")
    ap.add_argument("--plot", type=Path, default=None, help="write the plot here (png)")
    ap.add_argument(
        "--from-table",
        type=Path,
        default=None,
        help="only plot the rows of a table this script printed (a run cut short)",
    )
    args = ap.parse_args(argv)
    if args.from_table is not None:
        if args.plot is None:
            ap.error("--from-table needs --plot")
        plot(read_table(args.from_table), args.plot)
        print(f"plot: {args.plot}")
        return
    teams = [int(x) for x in args.teams.split(",")]
    horizons = [int(x) for x in args.horizons.split(",")]
    planners = [p for p in args.planners.split(",") if p]
    unknown = set(planners) - set(PLANNERS)
    if unknown:
        ap.error(f"unknown planners {sorted(unknown)}; known: {list(PLANNERS)}")
    commit = subprocess.run(
        ["git", "-C", str(ROOT), "rev-parse", "--short", "HEAD"], capture_output=True, text=True
    ).stdout.strip()
    load = os.getloadavg()
    print(
        f"command: `python benchmarks/scale.py {' '.join(sys.argv[1:] if argv is None else argv)}`"
    )
    print(
        f"date: {time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())}, commit {commit}, load at "
        f"start {load[0]:.1f} / {load[1]:.1f} / {load[2]:.1f} ({os.cpu_count()} cores)\n"
    )
    print(
        "| teams | T | planner | secure | time (s) | robots | co-observations (lanes' own) "
        "| objective | note |"
    )
    print("|---|---|---|---|---|---|---|---|---|")
    rows = []
    began = time.perf_counter()
    for h in horizons:
        for n in teams:
            sc = Scenario.from_dict(lanes(n, h))
            for planner in planners:
                r = run(planner, sc, args.budget)
                rows.append((planner, n, h, r))
                obj = "-" if "objective" not in r else f"{r['objective']:.3f}"
                print(
                    f"| {n} | {h} | {planner} | {'yes' if r['ok'] else 'no'} | {r['time']:.1f} "
                    f"| {r.get('robots', '-')} | {r.get('coobs', '-')} ({len(sc.schedule)}) "
                    f"| {obj} | {r['why']} |",
                    flush=True,
                )
    print(f"\nwall time {time.perf_counter() - began:.0f} s, load at end {os.getloadavg()[0]:.1f}")
    if args.plot is not None:
        plot(rows, args.plot)
        print(f"plot: {args.plot}")


if __name__ == "__main__":
    main()
