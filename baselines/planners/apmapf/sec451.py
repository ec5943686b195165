"""Sec. 4.5.1 rerun the thesis's way: APMAPF on the grid gives the schedule and the initial
trajectories, and the secured ADMM plans from them.

    .venv/bin/python -m baselines.planners.apmapf.sec451 [--cell 1.0 [--visit]] [--out FIG.png]
        [--plan-out PLAN.json]

The thesis (Sec. 4.5.1, Fig. 4-6) solves Wardega et al.'s grid problem on a grid version of
``thesis_4_5_1``, reads the meetings of its plan as the co-observation schedule, and hands
schedule and trajectories to the ADMM planner with reachability constraints. This does the
same, with nothing read from the scenario's schedule:

1. the grid of :func:`~baselines.planners.apmapf.pipeline.discretize` (``--cell``, default 1 m
   = ``2 v_max dt``, the thesis's 8 x 8 grid; 0.5 m = ``v_max dt`` gives a 16 x 16 grid whose
   moves keep the speed limit);
2. an attack-proof plan against Wardega's attacker (:func:`~baselines.planners.apmapf.grid.
   find_attack`, checked) of ``T + 1`` positions, grid time one to one with the scenario's
   steps as in the thesis (meetings at t = 8, 14, 18 of T = 20), ending at the goals
   (``--visit``: visiting them at some time, Wardega's definition); the minimal horizon is
   printed too;
3. its meetings as the schedule (:func:`~baselines.planners.apmapf.pipeline.
   schedule_from_plan`: each run of meetings one co-observation, at its last step), its cell
   centres as the initialization of the secured ADMM;
4. the exact audit of the result, and the same for the shipped plan of the thesis's schedule
   (``thesis_4_5_1_admm``) for comparison: schedules, objective, audit.

Wardega's attacker is weaker than the continuous one, so the grid plan alone proves nothing in
the continuous world; security comes from the ADMM's reachability constraints under the
synthesized schedule, and the audit is the judge, as for any plan.

Without ``--cell`` it runs six variants (1 m cells with one or two scenario steps per grid
step, 0.5 m cells with one; goals ended at or visited) and prints what each stage gives: the
grid plan (or the SAT solver's proof that none exists), then the ADMM's plan (or its
feasibility check's proof that the synthesized schedule has no continuous plan, with the
reasons). On ``thesis_4_5_1`` no variant reaches a plan. With 1 m cells and one step per grid
step the grid moves twice as fast as the robots, so its meetings come at times the robots
cannot keep; with two steps per grid step and at 0.5 m cells no plan ends at the goals
(UNSAT), and the plans that only visit them meet where the continuous plan cannot (teams at
goals 2.5 m apart at ``t = T``). Issue 20's covering attacker
(:func:`~baselines.planners.apmapf.pipeline.plan_grid`) is UNSAT there too.
"""

from __future__ import annotations

import argparse
import sys
import time
from typing import Any

import numpy as np

from secenv.outputs import save_figure
from secenv.plan import Plan
from secenv.scenario import Scenario


def rerun(
    cell: float = 1.0, end_at_goal: bool = True, stride: int = 1, scenario: str = "thesis_4_5_1"
) -> dict:
    """The pipeline of the module docstring for one grid variant: ``stride`` scenario steps per
    grid step (2 with 1 m cells keeps the speed limit: the grid plan has ``T / 2 + 1``
    positions, its meeting times are doubled and the initialization interpolates between cell
    centres). Returns its stages' results:
    ``grid`` (a :class:`~baselines.planners.apmapf.pipeline.GridPlan`, ``None`` when the SAT
    solver proves that no attack-proof plan exists), ``plan`` (``None`` when the ADMM finds
    none) and ``error`` (why not, in words), with timings and the minimal horizon."""
    from baselines.planners.admm import ADMMError, plan_admm
    from baselines.planners.admm.feasibility import InfeasibleError
    from baselines.planners.apmapf.grid import find_attack
    from baselines.planners.apmapf.pipeline import (
        GridPlan,
        discretize,
        initial_trajectories,
        schedule_from_plan,
    )
    from baselines.planners.apmapf.synth import solve_horizon, synthesize
    from secenv.scenario import load_scenario

    base = load_scenario(scenario)
    sc = Scenario.from_dict({**base.to_dict(), "schedule": []}, source=base.name)
    if stride < 1 or sc.horizon % stride:
        raise ValueError(f"stride {stride} does not divide the horizon {sc.horizon}")
    inst, grid = discretize(sc, cell)
    H = sc.horizon // stride + 1
    out: dict[str, Any] = {
        "stride": stride,
        "scenario": sc,
        "cell": grid.cell,
        "size": inst.size,
        "positions": H,
        "end_at_goal": end_at_goal,
        "minimal": synthesize(inst).horizon,
        "grid": None,
        "plan": None,
        "error": None,
    }
    t0 = time.perf_counter()
    cells, stats = solve_horizon(inst, H, end_at_goal=end_at_goal)
    out["t_grid"] = time.perf_counter() - t0
    if cells is None:
        how = "ending at" if end_at_goal else "visiting"
        out["error"] = f"no attack-proof grid plan of {H} positions {how} the goals (UNSAT)"
        return out
    if any(find_attack(inst, cells, i) for i in range(inst.robots)):
        raise AssertionError("the SAT plan has an attack")  # pragma: no cover
    schedule = [{**c, "t": c["t"] * stride} for c in schedule_from_plan(cells)]
    grid_times = [{**c, "t": c["t"] // stride} for c in schedule]
    # the grid stage only: its cells do not keep the speed limit at 1 m, so no plan is made
    out["grid"] = GridPlan(inst, grid, cells, grid_times, None, stats)  # type: ignore[arg-type]
    if stride == 1:
        X0 = initial_trajectories(cells, grid, sc)
    else:  # cell centres every ``stride`` steps, straight in between
        C = np.array([[grid.centre(c) for c in path] for path in cells])  # (P, H, 2)
        t = np.arange(sc.horizon + 1) / stride
        X0 = np.stack(
            [[np.interp(t, np.arange(H), C[p, :, d]) for d in (0, 1)] for p in range(len(C))]
        )
        X0 = np.swapaxes(X0, 1, 2)
    t0 = time.perf_counter()
    try:
        plan = plan_admm(sc, schedule=schedule, init=X0, secured=True)
    except (InfeasibleError, ADMMError) as exc:
        out["error"] = f"ADMM: {exc}"
        return out
    finally:
        out["t_admm"] = time.perf_counter() - t0
    plan.metadata["planner"] = "apmapf(wardega)+admm"
    plan.metadata["apmapf"] = {
        "attacker": "wardega",
        "cell": grid.cell,
        "grid": inst.size,
        "positions": H,
        "end_at_goal": end_at_goal,
        "stride": stride,
        "grid_plan": [list(p) for p in cells],
        "schedule": schedule,
        "sat_s": stats["encode_s"] + stats["solve_s"],
    }
    out["plan"] = plan
    return out


def _describe(plan: Plan, schedule: list[dict]) -> dict[str, Any]:
    from secenv.security import audit

    report = audit(plan)
    return {
        "schedule": sorted((tuple(c["teams"]), c["t"]) for c in schedule),
        "objective": plan.metadata.get("objective"),
        "secure": report.secure,
        "vulnerable": len(report.vulnerable),
    }


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cell", type=float, default=None, help="grid cell, metres (default: all)")
    ap.add_argument("--visit", action="store_true", help="goals visited, not ended at")
    ap.add_argument("--stride", type=int, default=1, help="scenario steps per grid step")
    ap.add_argument("--out", default=None, help="a figure like Fig. 4-6 / 4-7 (with --cell)")
    ap.add_argument("--plan-out", default=None, help="where to write the plan (with --cell)")
    args = ap.parse_args(argv)
    if args.cell is None and (args.visit or args.stride != 1 or args.out or args.plan_out):
        ap.error("--visit, --stride, --out and --plan-out need --cell (one variant)")
    if args.stride < 1 or 20 % args.stride:  # thesis_4_5_1 has T = 20
        ap.error(f"--stride must divide the horizon T = 20, got {args.stride}")
    from secenv.env.batched import resolve

    variants = (
        [(args.cell, not args.visit, args.stride)]
        if args.cell is not None
        else [(c, e, k) for c, k in ((1.0, 1), (1.0, 2), (0.5, 1)) for e in (True, False)]
    )
    ref = resolve(None, "thesis_4_5_1_admm")
    shipped = _describe(ref, [{"teams": c.teams, "t": c.t} for c in ref.scenario.schedule])
    for cell, end, stride in variants:
        r = rerun(cell, end_at_goal=end, stride=stride)
        how = "ending at" if end else "visiting"
        print(
            f"\ngrid {r['size']} x {r['size']} of {r['cell']:g} m, {stride} step(s) per grid "
            f"step, {r['positions']} positions "
            f"{how} the goals (minimal horizon visiting them: {r['minimal']}): "
            + ("no plan" if r["grid"] is None else f"attack-proof plan in {r['t_grid']:.1f} s")
        )
        if r["grid"] is not None:
            sched = ", ".join(
                f"{c['teams'][0]}-{c['teams'][1]}@{c['t']}" for c in r["grid"].schedule
            )
            print(f"  meetings as the schedule: {sched}")
        if r["plan"] is None:
            print(f"  {r['error']}")
            continue
        ours = _describe(r["plan"], r["plan"].metadata["apmapf"]["schedule"])
        word = "secure" if ours["secure"] else f"{ours['vulnerable']} vulnerable windows"
        print(f"  secured ADMM in {r['t_admm']:.1f} s: objective {ours['objective']:.4f}, {word}")
        if args.plan_out:
            r["plan"].save(args.plan_out)
        if args.out:
            from baselines.planners.apmapf.figure import draw_pipeline

            save_figure(draw_pipeline(r["scenario"], r["grid"], r["plan"]), args.out, dpi=110)
            print(f"  figure: {args.out}")
    sched = ", ".join(f"{a}-{b}@{t}" for (a, b), t in shipped["schedule"])
    word = "secure" if shipped["secure"] else f"{shipped['vulnerable']} vulnerable windows"
    print(
        f"\nshipped thesis_4_5_1_admm (the thesis's schedule {sched}): objective "
        f"{shipped['objective']:.4f}, {word}"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
