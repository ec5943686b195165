"""Schedule synthesis on worlds with no schedule (issue 33 item 1's Must show): does
``--schedule auto`` give a secure plan, how fast, with how many co-observations?

    python benchmarks/synthesis.py [--worlds 30] [--seeds 0:400] [--budget 90]
        [--named-budget 400] [--only named|generated|compare|sweep] [--repeat]
        [--out runs/synthesis]

Worlds, each with its co-observation schedule removed (:func:`scenario_without`), planned by
:func:`synthesize_schedule` from no schedule (what ``secenv plan SCENARIO --schedule fresh``
runs, the API of ``--schedule auto``):

- the named ones: the yard (``examples/yard.yaml``), ``thesis_4_5_1``, ``thesis_6_6`` and
  ``thesis_5_7`` (``--named-budget`` seconds each);
- ``--worlds N`` generated ones (``--budget`` seconds each): :func:`secenv.worlds.random_world`
  from two families taken in turn, ``default`` (``random_world(seed)``: 1-3 teams of 1-3
  robots, cameras, an obstacle or none) and ``meet`` (``random_world(seed, teams=3,
  cameras=False, meet=1.0, obstacles=0)``: every team routed to meet an earlier one), seeds in
  increasing order from ``--seeds``, keeping a world when it has at least two teams, a
  forbidden region and a non-empty generator schedule. The generator's plan with its schedule
  audits secure (:func:`random_world` keeps only such worlds), so a secure plan exists for
  each; ``needed`` says whether the generator's own trajectories are insecure without their
  schedule (the worlds where a co-observation is needed at all).

Each plan is checked twice: :func:`secenv.security.audit` (``secure``) and the independent
chain check ``chain``: :func:`tests.brute_force.grid_attack`, which propagates a compromised
robot's reachable set through the monitor's check disks on a grid (written from the monitor's
rules, sharing no code with :mod:`secenv.security`; an inner approximation, so ``ok`` means no
attack found at ``h`` = 0.05 m). Printed per world: both verdicts, the time, the co-observations
synthesized against the schedule's (named) or the generator's, and the objective; then the
success rate (secure by both), the median and spread of the time.

The comparison (with the named worlds, or ``--only compare``): the ``thesis_6_6`` schedule
(synthesis from its own schedule and from none, against the shipped plan's grid-searched
``--coobs 2,3,5 --coobs 1,3,13``, re-solved here) and the Sec. 4.5.1 rerun (synthesis from no
schedule against the thesis's hand schedule), objective and co-observations side by side.
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from baselines.planners.registered import ADMM_DEFAULTS, SECURED  # noqa: E402
from baselines.planners.synthesis import (  # noqa: E402
    SynthesisSettings,
    scenario_without,
    synthesize_schedule,
)
from secenv.errors import SolverError  # noqa: E402
from secenv.outputs import atomic_write_text  # noqa: E402
from secenv.plan import Plan, load_plan  # noqa: E402
from secenv.scenario import Scenario, load_scenario  # noqa: E402
from secenv.security import audit  # noqa: E402
from secenv.worlds import random_world  # noqa: E402
from tests.brute_force import grid_attack  # noqa: E402

NAMED = {
    "yard": ROOT / "examples" / "yard.yaml",
    "thesis_4_5_1": ROOT / "configs" / "scenarios" / "thesis_4_5_1.yaml",
    "thesis_6_6": ROOT / "configs" / "scenarios" / "thesis_6_6.yaml",
    "thesis_5_7": ROOT / "configs" / "scenarios" / "thesis_5_7.yaml",
}
FAMILIES: dict[str, dict[str, Any]] = {
    "default": {},
    "meet": {"teams": 3, "cameras": False, "meet": 1.0, "obstacles": 0},
}
H = 0.05  # grid step of the chain check (metres)
#: the shipped thesis_6_6 secured plan's extra co-observations (a 4 x 4 grid search) and how it
#: was solved (configs/plans/thesis_6_6_admm.json's metadata["command"])
SHIPPED_6_6 = [(2, 3, 5), (1, 3, 13)]


def chain_check(plan: Plan) -> str:
    """``ok`` when the grid attack search finds no undetected intrusion of any robot, else the
    first robot, step and point it finds."""
    for rid in plan.robot_ids:
        hit = grid_attack(plan, rid, h=H)
        if hit is not None:
            t, p = hit
            return f"attack: {rid} at t = {t} ({p[0]:.2f}, {p[1]:.2f})"
    return "ok"


#: the unsecured start's initialization (``--start``: SynthesisSettings.start)
INIT: dict[str, Any] = {"start": "detour", "repeat": False}
#: with ``--repeat``: per synthesis, whether its rerun gave the same schedule and trajectories
REPEATS: list[bool] = []


def synthesize(sc: Scenario, budget: float, start: list[dict[str, Any]] | None = None) -> dict:
    """One synthesis from ``start`` (default none), both checks, the numbers of the table."""
    t0 = time.perf_counter()
    settings = SynthesisSettings(time_budget=budget, start=INIT["start"])
    try:
        plan = synthesize_schedule(sc, start or [], settings)
    except SolverError as exc:
        failed = time.perf_counter() - t0
        if INIT.get("repeat"):
            try:
                synthesize_schedule(sc, start or [], settings)
            except SolverError as again:
                mine = (getattr(exc, "partial", None) or {}).get("schedule")
                REPEATS.append((getattr(again, "partial", None) or {}).get("schedule") == mine)
            else:
                REPEATS.append(False)
        rounds = (getattr(exc, "partial", None) or {}).get("rounds", [])
        reached = len((getattr(exc, "partial", None) or {}).get("schedule", []))
        return {
            "secure": False,
            "chain": "-",
            "time": failed,
            "coobs": None,
            "objective": None,
            "rounds": len(rounds),
            "why": f"{type(exc).__name__}: {len(rounds)} rounds, {reached} co-observations "
            f"reached: {str(exc)[:90]}",
        }
    took = time.perf_counter() - t0
    syn = plan.metadata["synthesis"]
    if INIT.get("repeat"):  # the same synthesis once more: repeatable means identical
        try:
            again = synthesize_schedule(sc, start or [], settings)
        except SolverError:
            REPEATS.append(False)
        else:
            same = again.metadata["synthesis"]["schedule"] == syn["schedule"]
            REPEATS.append(
                same and np.array_equal(np.asarray(again.trajectories), plan.trajectories)
            )
    return {
        "secure": audit(plan).secure,
        "chain": chain_check(plan),
        "time": took,
        "coobs": syn["coobservations"],
        "schedule": syn["schedule"],
        "objective": float(plan.metadata["objective"]),
        "rounds": len(syn["rounds"]),
        "why": "",
    }


def generated(n: int, seeds: range) -> list[tuple[str, int, Plan, bool]]:
    """The first ``n`` kept worlds, the families in turn (module docstring)."""
    out: list[tuple[str, int, Plan, bool]] = []
    names = list(FAMILIES)
    cursor = {f: iter(seeds) for f in names}
    k = 0
    while len(out) < n and cursor:
        fam = names[k % len(names)]
        k += 1
        if fam not in cursor:
            continue
        for seed in cursor[fam]:
            world = random_world(seed, **FAMILIES[fam])
            sc = world.scenario
            if len(sc.teams) < 2 or not sc.forbidden or not sc.schedule:
                continue
            bare = Plan.from_simple(scenario_without(sc), world.trajectories, [])
            out.append((fam, seed, world, not audit(bare).secure))
            break
        else:
            del cursor[fam]
    return out


def fmt(x: float | None, spec: str = ".3f") -> str:
    return "-" if x is None else format(x, spec)


def row(name: str, r: dict, theirs: str, needed: str = "") -> str:
    ok = r["secure"] and r["chain"] == "ok"
    coobs = "-" if r["coobs"] is None else str(r["coobs"])
    cells = [
        name,
        needed,
        "yes" if r["secure"] else "no",
        r["chain"],
        f"{r['time']:.1f}",
        str(r["rounds"]),
        f"{coobs} vs {theirs}",
        fmt(r["objective"]),
        "" if ok else r["why"],
    ]
    return "| " + " | ".join(cells) + " |"


HEAD = (
    "| world | needed | secure (audit) | chain check | time (s) | rounds | co-observations "
    "(synthesized vs given) | objective | note |\n|---|---|---|---|---|---|---|---|---|"
)


def summary(label: str, results: list[dict]) -> list[str]:
    if not results:
        return []
    good = sum(1 for r in results if r["secure"] and r["chain"] == "ok")
    times = sorted(r["time"] for r in results)
    q = np.percentile(times, [25, 75])
    return [
        f"- {label}: {good} of {len(results)} secure by the audit and the chain check "
        f"({100 * good / len(results):.0f}%); time median {statistics.median(times):.1f} s, "
        f"quartiles {q[0]:.1f}-{q[1]:.1f} s, min {times[0]:.1f} s, max {times[-1]:.1f} s"
    ]


def named_part(budget: float) -> tuple[list[str], dict[str, dict]]:
    lines, results = [HEAD], {}
    for name, path in NAMED.items():
        sc = load_scenario(path)
        r = synthesize(scenario_without(sc), budget)
        results[name] = r
        lines.append(row(name, r, str(len(sc.schedule)) + " (the scenario's)"))
        print(lines[-1], flush=True)
    return lines, results


def generated_part(n: int, seeds: range, budget: float) -> tuple[list[str], list[dict]]:
    t0 = time.perf_counter()
    worlds = generated(n, seeds)
    print(f"{len(worlds)} worlds drawn in {time.perf_counter() - t0:.1f} s", flush=True)
    lines, results, theirs_all, mine_all = [HEAD], [], 0, 0
    needed_results = []
    for fam, seed, world, needed in worlds:
        sc = world.scenario
        r = synthesize(scenario_without(sc), budget)
        results.append(r)
        if needed:
            needed_results.append(r)
        theirs_all += len(sc.schedule)
        mine_all += r["coobs"] or 0
        name = (
            f"{fam} {seed} ({len(sc.teams)} teams, {len(sc.forbidden)} forbidden, T {sc.horizon})"
        )
        lines.append(row(name, r, str(len(sc.schedule)), "yes" if needed else "no"))
        print(lines[-1], flush=True)
    lines.append("")
    lines += summary("all generated", results)
    lines += summary("those whose generator trajectories need their schedule", needed_results)
    lines.append(
        f"- co-observations in all: {mine_all} synthesized (on the secure ones) against the "
        f"generator's {theirs_all}"
    )
    return lines, results


def secured(sc: Scenario, coobs: list[tuple[int, int, int]], init: Plan | None, rho: float):
    """The secured ADMM with a fixed schedule (the scenario's plus ``coobs``)."""
    s = {**ADMM_DEFAULTS, "coobs": coobs, "init": init, "rho": rho, "time_budget": 600.0}
    t0 = time.perf_counter()
    try:
        plan = SECURED.plan(sc, s, progress=None)
    except SolverError as exc:
        return None, time.perf_counter() - t0, str(exc)[:100]
    return plan, time.perf_counter() - t0, ""


def compare_part(budget: float, fresh: dict[str, dict] | None = None) -> list[str]:
    """The comparison table; ``fresh``: the named part's syntheses from no schedule (run here
    when not given)."""
    lines = [
        "| world | schedule | co-observations | secure (audit) | chain check | time (s) | "
        "objective |",
        "|---|---|---|---|---|---|---|",
    ]

    def add(world: str, how: str, n: Any, plan: Plan | None, took: float, why: str) -> None:
        if plan is None:
            lines.append(f"| {world} | {how} | {n} | no | - | {took:.1f} | - ({why}) |")
        else:
            sec = "yes" if audit(plan).secure else "no"
            obj = float(plan.metadata["objective"])
            lines.append(
                f"| {world} | {how} | {n} | {sec} | {chain_check(plan)} | {took:.1f} | {obj:.3f} |"
            )
        print(lines[-1], flush=True)

    def syn(world: str, how: str, sc: Scenario, start: list[dict[str, Any]]) -> None:
        done = (fresh or {}).get(world) if not start else None
        r = done if done is not None else synthesize(sc, budget, start)
        sched = " ".join(f"({a},{b},{t})" for a, b, t in r.get("schedule", []))
        if r["coobs"] is None:
            lines.append(f"| {world} | {how} | - | no | - | {r['time']:.1f} | - ({r['why']}) |")
        else:
            lines.append(
                f"| {world} | {how}: {sched} | {r['coobs']} | "
                f"{'yes' if r['secure'] else 'no'} | {r['chain']} | {r['time']:.1f} | "
                f"{r['objective']:.3f} |"
            )
        print(lines[-1], flush=True)

    if "thesis_6_6" in NAMED:
        compare_6_6(syn, add)
    if "thesis_4_5_1" in NAMED:
        sc451 = load_scenario(NAMED["thesis_4_5_1"])
        plan, took, why = secured(sc451, [], None, 1.0)
        hand = " ".join(f"({a},{b},{c.t})" for c in sc451.schedule for a, b in [sorted(c.teams)])
        add("thesis_4_5_1", f"the thesis's hand schedule {hand}, secured ADMM", 3, plan, took, why)
        syn("thesis_4_5_1", "synthesis from none (`--schedule fresh`)", scenario_without(sc451), [])
    return lines


def compare_6_6(syn: Any, add: Any) -> None:
    """The thesis_6_6 rows of the comparison."""
    sc66 = load_scenario(NAMED["thesis_6_6"])
    given66 = [{"teams": list(c.teams), "t": c.t} for c in sc66.schedule]
    init = load_plan(ROOT / "configs" / "plans" / "thesis_6_6_admm_unsecured.json")
    for rho in (0.1, 1.0):
        plan, took, why = secured(sc66, SHIPPED_6_6, init, rho)
        add(
            "thesis_6_6",
            f"shipped: its 3 + grid-searched (2,3,5) (1,3,13), secured ADMM rho {rho:g} from "
            "the shipped unsecured plan",
            5,
            plan,
            took,
            why,
        )
    syn("thesis_6_6", "synthesis from its 3 (`--schedule auto`)", scenario_without(sc66), given66)
    syn("thesis_6_6", "synthesis from none (`--schedule fresh`)", scenario_without(sc66), [])


def header(argv: list[str]) -> list[str]:
    commit = subprocess.run(
        ["git", "-C", str(ROOT), "rev-parse", "--short", "HEAD"], capture_output=True, text=True
    ).stdout.strip()
    load = os.getloadavg()
    return [
        f"command: `python benchmarks/synthesis.py {' '.join(argv)}`",
        f"date: {time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())}, commit {commit}, "
        f"load at start {load[0]:.1f} / {load[1]:.1f} / {load[2]:.1f} ({os.cpu_count()} cores)",
        "",
    ]


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--worlds", type=int, default=30, help="generated worlds (default 30)")
    ap.add_argument("--seeds", default="0:400", help="seed range A:B of the generated worlds")
    ap.add_argument("--budget", type=float, default=90.0, help="seconds per generated world")
    ap.add_argument("--named-budget", type=float, default=400.0, help="seconds per named world")
    ap.add_argument(
        "--only",
        choices=("named", "generated", "compare", "sweep"),
        default=None,
        help="named: the named worlds and the comparison; generated: the generated worlds; "
        "compare: the comparison alone; sweep: the named and the generated worlds, no "
        "comparison (default: all)",
    )
    ap.add_argument("--out", type=Path, default=ROOT / "runs" / "synthesis")
    ap.add_argument(
        "--start",
        choices=("detour", "straight"),
        default="detour",
        help="the unsecured start's initialization (SynthesisSettings.start)",
    )
    ap.add_argument(
        "--repeat",
        action="store_true",
        help="run every synthesis twice and count the reruns that give the same schedule and "
        "trajectories (repeatability; the table's time is the first run's)",
    )
    ap.add_argument(
        "--names", default=None, help="comma-separated named worlds to run (default: all four)"
    )
    args = ap.parse_args(argv)
    INIT["start"], INIT["repeat"] = args.start, args.repeat
    if args.names:
        keep = args.names.split(",")
        for name in list(NAMED):
            if name not in keep:
                del NAMED[name]
    a, b = (int(x) for x in args.seeds.split(":"))
    lines = header(sys.argv[1:] if argv is None else argv)
    began = time.perf_counter()
    every: list[dict] = []
    fresh: dict[str, dict] | None = None
    if args.only in (None, "named", "sweep"):
        lines += ["### Named worlds, schedule removed", ""]
        part, fresh = named_part(args.named_budget)
        lines += [*part, "", *summary("named", list(fresh.values())), ""]
        every += list(fresh.values())
    if args.only in (None, "generated", "sweep"):
        lines += ["### Generated worlds, schedule removed", ""]
        part, res = generated_part(args.worlds, range(a, b), args.budget)
        lines += [*part, ""]
        every += res
    if args.only in (None, "sweep"):
        lines += [*summary("all worlds", every), ""]
    if args.only in (None, "named", "compare"):
        lines += ["### The thesis_6_6 schedule and the Sec. 4.5.1 rerun", ""]
        lines += [*compare_part(args.named_budget, fresh), ""]
    if REPEATS:
        lines.append(
            f"reruns identical (schedule, trajectories; a failure: the schedule reached): "
            f"{sum(REPEATS)} of {len(REPEATS)}"
        )
    lines.append(
        f"wall time {time.perf_counter() - began:.0f} s, load at end {os.getloadavg()[0]:.1f}"
    )
    text = "\n".join(lines) + "\n"
    print(text)
    args.out.mkdir(parents=True, exist_ok=True)
    atomic_write_text(args.out / f"table_{args.only or 'all'}.md", text)


if __name__ == "__main__":
    main()
