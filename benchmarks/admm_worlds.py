"""Does the ADMM planner converge from its defaults? The default strategy (``continuation``)
side by side with the single-shot solve it replaced, on every shipped scenario and on generated
worlds that admit a plan.

    python benchmarks/admm_worlds.py [--worlds 30] [--first 0] [--out runs/admm_worlds]

Shipped scenarios: each planned unsecured and, where the schedule admits a secure plan,
secured; where :func:`~baselines.planners.admm.feasibility.infeasibilities` proves that none
exists, the proof is printed instead. ``thesis_6_6`` is also planned secured with the two extra
co-observations of its shipped secured plan (``--coobs 2,3,5 --coobs 1,3,13``). Every plan is
checked independently (:func:`~baselines.planners.admm.check.violations`: speed, regions,
co-observations, waypoints and cameras, reachability) and audited; ``diag(Y_T)`` is shown next to
the thesis's figures where it gives them.

Generated worlds: :func:`secenv.worlds.random_world` with three teams (``--teams``) and a
clearance of 0.35 m (``--clearance``; above the planner's 0.27 m region margin). Its
trajectories are a witness that the planner's own problem, margins included, has a solution: a
world counts only when every constraint map of
:func:`~baselines.planners.admm.planner.build_constraints` holds at the witness (checked here).
A solve succeeds when it returns a plan that meets every true constraint (and, secured, audits
with no vulnerable window). Prints a Markdown table per part and the success rates with 95%
Wilson intervals; writes them to ``OUT/table.md``.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path
from typing import Any

import numpy as np

from baselines.planners.admm import ADMMSettings, Margins, plan_admm
from baselines.planners.admm.check import violations
from baselines.planners.admm.feasibility import infeasibilities
from baselines.planners.admm.planner import FEASIBILITY_TOL, build_constraints
from baselines.planners.admm.solver import ADMMError, family_violations
from secenv.evaluate.metrics import wilson
from secenv.outputs import atomic_write_text
from secenv.plan import Plan
from secenv.scenario import Scenario, load_scenario
from secenv.security import audit
from secenv.worlds import random_world

SHIPPED = [
    "thesis_3_4_free",
    "thesis_3_4_forbidden",
    "thesis_4_5",
    "thesis_4_5_1",
    "thesis_5_7",
    "thesis_6_6",
]
#: the thesis's max / min of diag(Y_T) where it prints them (Secs. 3.4, 4.5)
THESIS = {
    "thesis_3_4_free": (5.5, 1.8),
    "thesis_3_4_forbidden": (7.2, 1.4),
    "thesis_4_5": (10.0, 1.3),
}
#: (label, strategy, settle_after): the default, the single-shot solve with today's solver,
#: and the single-shot solve as it was before (the penalty free to fall at any iteration, and
#: a plan only when the last iterate is feasible)
STRATEGIES = (
    ("continuation", "continuation", 100),
    ("single", "single", 100),
    ("single, before", "single", None),
)
CLEARANCE = 0.35
BUDGET = 600.0  # seconds per solve


def solve(
    sc: Scenario,
    secured: bool,
    how: tuple[str, str, int | None],
    schedule: list[dict[str, Any]] | None = None,
) -> dict[str, Any]:
    """One planner call, checked independently and audited."""
    items = (
        schedule
        if schedule is not None
        else [{"teams": list(c.teams), "t": c.t} for c in sc.schedule]
    )
    t0 = time.perf_counter()
    try:
        plan = plan_admm(
            sc,
            schedule=items,
            secured=secured,
            strategy=how[1],
            settings=ADMMSettings(time_budget=BUDGET, settle_after=how[2]),
        )
    except ADMMError as exc:
        return {
            "ok": False,
            "time": time.perf_counter() - t0,
            "why": str(exc)[:120],
            "iterations": None,
        }
    elapsed = time.perf_counter() - t0
    m = plan.metadata
    worst = max(violations(sc, np.array(plan.trajectories), items, secured).values())
    rep = audit(plan)
    why = ""
    if worst > FEASIBILITY_TOL:
        why = f"a true constraint violated by {worst:.2e} m"
    elif secured and not rep.secure:
        why = f"{len(rep.vulnerable)} vulnerable windows"
    if how[2] is None and not why:  # before: a feasible iterate that was not the last was no plan
        last_feasible = m["log"][-1][m["log_columns"].index("feasible")] == 1.0
        if not (m["converged"] or last_feasible):
            why = f"the last iterate (of {m['iterations']}) infeasible: no plan before"
    clean = not why
    return {
        "ok": clean,
        "time": elapsed,
        "iterations": m["iterations"],
        "converged": m["converged"],
        "objective": m["objective"],
        "info": (m["info_max"], m["info_min"]),
        "violation": worst,
        "vulnerable": f"{len(rep.vulnerable)} of {len(rep.windows)}",
        "fallback": m["fallback"],
        "why": why,
    }


def witness_holds(world: Plan) -> bool:
    """The generator's trajectories meet the planner's margined secured problem."""
    sc = world.scenario
    X = np.stack(
        [
            world.positions(next(r.id for r in world.robots if r.team == p + 1))
            for p in range(len(sc.teams))
        ]
    )
    items = [{"teams": list(c.teams), "t": c.t} for c in sc.schedule]
    fam = family_violations(build_constraints(sc, items, True, Margins()), X)
    return max(fam.values(), default=0.0) <= 0.0


def _row(r: dict[str, Any]) -> str:
    if not r["ok"]:
        return f"failed ({r['why']}) | - | {r['time']:.1f} | - | - | -"
    conv = "yes" if r["converged"] else "no (best feasible kept)"
    fb = ", fallback" if r["fallback"] else ""
    return (
        f"plan{fb} | {r['objective']:.3f} | {r['time']:.1f} | {r['iterations']} | {conv} | "
        f"{r['violation']:.1e} / {r['vulnerable']}"
    )


def shipped(lines: list[str]) -> None:
    lines += [
        "| scenario | secured | strategy | result | objective | time [s] | iterations | converged "
        "| max violation / vulnerable windows | diag(Y_T) max / min | thesis |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    runs: list[tuple[str, bool, list[dict[str, Any]] | None, str]] = []
    for name in SHIPPED:
        runs.append((name, False, None, name))
        runs.append((name, True, None, name))
    extra = [{"teams": [1, 2], "t": 8}, {"teams": [1, 2], "t": 14}, {"teams": [2, 3], "t": 18}]
    extra += [{"teams": [2, 3], "t": 5}, {"teams": [1, 3], "t": 13}]
    runs.append(("thesis_6_6", True, extra, "thesis_6_6 + coobs 2,3,5 1,3,13"))
    for name, secured, schedule, label in runs:
        sc = load_scenario(name)
        if secured and schedule is None:
            proofs = infeasibilities(sc)
            if proofs:
                lines.append(
                    f"| {label} | yes | - | no secure plan exists (proved: {proofs[0][:90]}...) "
                    "| - | - | - | - | - | - | - |"
                )
                print(lines[-1], flush=True)
                continue
        for how in STRATEGIES:
            strategy = how[0]
            r = solve(sc, secured, how, schedule)
            info = f"{r['info'][0]:.2f} / {r['info'][1]:.2f}" if r["ok"] else "-"
            th = "{} / {}".format(*THESIS[name]) if name in THESIS else "-"
            sec = "yes" if secured else "no"
            lines.append(f"| {label} | {sec} | {strategy} | {_row(r)} | {info} | {th} |")
            print(lines[-1], flush=True)


def generated(
    lines: list[str],
    first: int,
    count: int,
    teams: int = 3,
    clearance: float = CLEARANCE,
    modes: tuple[bool, ...] = (False, True),
) -> None:
    lines += [
        "",
        "| world | T | forbidden | co-obs | cameras | secured | strategy | result | objective | "
        "time [s] | iterations | converged | max violation / vulnerable |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    tally: dict[tuple[bool, str], list[dict[str, Any]]] = {}
    seed, used, skipped = first, 0, []
    while used < count:
        world = random_world(seed, teams=teams, robots_per_team=1, clearance=clearance)
        if not witness_holds(world):
            skipped.append(seed)
            seed += 1
            continue
        sc = world.scenario
        for secured in modes:
            for how in STRATEGIES:
                strategy = how[0]
                r = solve(sc, secured, how)
                tally.setdefault((secured, strategy), []).append(r)
                lines.append(
                    f"| {seed} | {sc.horizon} | {len(sc.forbidden)} | {len(sc.schedule)} | "
                    f"{len(sc.cameras)} | {'yes' if secured else 'no'} | {strategy} | {_row(r)} |"
                )
                print(lines[-1], flush=True)
        used += 1
        seed += 1
    lines += [
        "",
        f"{used} worlds (seeds {first} to {seed - 1}; witness not feasible for the margined "
        f"problem, skipped: {skipped or 'none'})",
        "",
        "| secured | strategy | success [95% CI] | converged | median iterations | median time "
        "[s] | total time [s] |",
        "|---|---|---|---|---|---|---|",
    ]
    for (secured, strategy), rs in tally.items():
        ok = sum(r["ok"] for r in rs)
        lo, hi = wilson(ok, len(rs))
        conv = sum(bool(r.get("converged")) for r in rs if r["ok"])
        its = [r["iterations"] for r in rs if r["iterations"] is not None]
        lines.append(
            f"| {'yes' if secured else 'no'} | {strategy} | {ok}/{len(rs)} = {ok / len(rs):.0%} "
            f"[{lo:.0%}, {hi:.0%}] | {conv} | {np.median(its) if its else '-'} | "
            f"{np.median([r['time'] for r in rs]):.1f} | {sum(r['time'] for r in rs):.0f} |"
        )
        print(lines[-1], flush=True)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--worlds", type=int, default=30, help="generated worlds to plan")
    ap.add_argument("--first", type=int, default=0, help="first seed")
    ap.add_argument("--skip-shipped", action="store_true", help="only the generated worlds")
    ap.add_argument("--teams", type=int, default=3, help="teams per generated world")
    ap.add_argument("--clearance", type=float, default=CLEARANCE, help="metres (above 0.27)")
    ap.add_argument("--secured-only", action="store_true", help="generated: secured solves only")
    ap.add_argument("--out", default="runs/admm_worlds", help="output folder")
    args = ap.parse_args(argv)
    lines: list[str] = []
    if not args.skip_shipped:
        shipped(lines)
    modes = (True,) if args.secured_only else (False, True)
    generated(lines, args.first, args.worlds, args.teams, args.clearance, modes)
    out = Path(args.out)
    atomic_write_text(out / "table.md", "\n".join(lines) + "\n")
    print(f"wrote {out}/table.md")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
