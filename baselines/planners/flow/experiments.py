"""Thesis Sec. 5.7: secure the Sec. 3.4 plan with forbidden regions by cross-trajectory robots.

    python -m baselines.planners.flow.experiments [--out runs/flow] [--replan]

Input: ``configs/plans/thesis_5_7_unsecured.json``, the ADMM plan of Fig. 3-2 for
``thesis_5_7`` (same workspace, regions, horizon and speed as Sec. 3.4; ``d_max`` 0.25 m),
planned without security constraints and with waypoints kept ``d_max + v_max dt / 2 + 0.1`` m
from the regions (closer waypoints cannot be secured by any checkpoint spacing under the audit's
sensing-radius slack). ``--replan`` recomputes it from the Fig. 3-1 initialization.

Runs the checkpoint graph once (w_c = 10, w_t = 1, rho = 0.01 as in the thesis), solves the flow
problem for K = 1, 2, ... with both methods (min-cost flow and the K-commodity integer program),
and writes under ``--out``: the table (``table.md``), for K = 3 and K = 4 the checkpoint graph
with its flows (like Figs. 5-6, 5-8) and the flows in the workspace (like Figs. 5-7, 5-9), the
secured plan (``flow_plan.json``), its audit figure, and an environment check (honest, oracle and
bold attackers, seeded episodes) of the input and the secured plan.
"""

from __future__ import annotations

import argparse
import itertools
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np
from matplotlib.axes import Axes

from baselines.planners.flow.graph import GraphBuild, build_graph, drive
from baselines.planners.flow.planner import FlowSettings, plan_flow
from baselines.planners.flow.problem import FlowSolution, solve_ip, solve_mcf
from secenv.outputs import atomic_write_text, save_figure
from secenv.plan import Plan, load_plan
from secenv.scenario import CONFIG_DIR, load_scenario
from secenv.security import audit
from secenv.viz.plotting import TEAM_COLORS, draw_scenario, figure

INPUT = CONFIG_DIR / "plans" / "thesis_5_7_unsecured.json"
FLOW_COLORS = ["tab:red", "tab:green", "tab:purple", "tab:orange", "tab:cyan", "tab:brown"]


def replan_input(path: Path = INPUT) -> Plan:
    """The unsecured input: Fig. 3-1's initialization, ADMM without security constraints."""
    from baselines.planners.admm import Margins, plan_admm

    sc = load_scenario("thesis_5_7")
    free = plan_admm(load_scenario("thesis_3_4_free"), secured=False)
    plan = plan_admm(
        sc, init=free.trajectories, secured=False, margins=Margins(region=sc.d_max + 0.1)
    )
    plan.save(path)
    return plan


def draw_checkpoint_graph(ax: Axes, build: GraphBuild, sol: FlowSolution) -> None:
    """Vertices in one column per sub-team (time downwards), edges grey, flows coloured."""
    g = build.graph
    x = g.team.astype(float)
    y = g.time.astype(float)
    for u, v in g.edges:
        ax.plot([x[u], x[v]], [y[u], y[v]], "-", color="0.8", lw=0.7, zorder=1)
    for k, path in enumerate(sol.paths):
        c = FLOW_COLORS[k % len(FLOW_COLORS)]
        off = 0.06 * (k - (len(sol.paths) - 1) / 2)
        ax.plot(x[list(path)] + off, y[list(path)], "-", color=c, lw=2, zorder=2, label=f"flow {k}")
    cp = g.checkpoint
    ax.scatter(x[cp], y[cp], s=28, c="k", zorder=3, label="checkpoint")
    ax.scatter(x[~cp], y[~cp], s=36, marker="^", c="0.4", zorder=3, label="arrival/departure")
    for v in np.flatnonzero(cp):
        ax.annotate(
            str(g.time[v]), (x[v], y[v]), xytext=(5, -3), textcoords="offset points", fontsize=6
        )
    ax.set_xticks(range(1, int(g.team.max()) + 1))
    ax.set_xlabel("sub-team (trajectory)")
    ax.set_ylabel("time step")
    ax.invert_yaxis()
    ax.legend(fontsize=7, loc="lower right")


def draw_flows(ax: Axes, plan: Plan, build: GraphBuild, sol: FlowSolution) -> None:
    """Trajectories with checkpoints, and every flow's cross-trajectory transits as arrows."""
    sc = plan.scenario
    draw_scenario(ax, sc)
    g = build.graph
    for p in range(1, len(sc.teams) + 1):
        q = plan.trajectories[p - 1]
        c = TEAM_COLORS[(p - 1) % len(TEAM_COLORS)]
        ax.plot(q[:, 0], q[:, 1], "-", color=c, lw=1.4, label=f"team {p}")
        cps = build.checkpoints[p]
        ax.plot(q[cps, 0], q[cps, 1], "o", color=c, ms=3.5)
    for k, path in enumerate(sol.paths):
        c = FLOW_COLORS[k % len(FLOW_COLORS)]
        for a, b in itertools.pairwise(path):
            if g.team[a] == g.team[b]:
                continue
            tr = build.transits[(a, b)]
            pos = drive(tr.path, int(g.time[b] - g.time[a]), sc.step_length)
            ax.plot(pos[:, 0], pos[:, 1], "-.", color=c, lw=1.5)
            ax.annotate("", tr.path[-1], tr.path[-2], arrowprops={"arrowstyle": "->", "color": c})
            mid = tr.path[len(tr.path) // 2]
            ax.annotate(f"{g.time[a]}->{g.time[b]}", mid, fontsize=6, color=c)
    ax.legend(fontsize=7, loc="upper right")


def _save(fig: plt.Figure, path: Path) -> None:
    fig.tight_layout()
    save_figure(fig, path, dpi=120)  # (the folder made, removed again on a failure)
    plt.close(fig)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--out", default="runs/flow", help="output folder")
    ap.add_argument("--replan", action="store_true", help="recompute the unsecured input plan")
    ap.add_argument("--episodes", type=int, default=1000, help="episodes per env check")
    args = ap.parse_args(argv)
    out = Path(args.out)
    plan = replan_input() if args.replan else load_plan(INPUT)
    settings = FlowSettings()
    print("building the checkpoint graph (RRT*) ...", flush=True)
    build = build_graph(plan, settings.rrt, settings.margin, settings.cover_ends)
    st = build.stats
    rows = [
        f"Input: {INPUT.name} ({plan.metadata.get('planner')}), "
        f"{len(audit(plan).vulnerable)} vulnerable windows.",
        f"Checkpoint graph: {st['checkpoints']} checkpoints "
        f"({', '.join(f'team {p}: {len(c)}' for p, c in build.checkpoints.items())}), "
        f"{st['vertices']} vertices, {st['cross_edges']} cross-trajectory edges, "
        f"{st['trajectory_edges']} in-trajectory edges; RRT* {build.rrt_time:.1f} s "
        f"({st['rrt_trees']} trees of {settings.rrt.iterations} samples).",
        "",
        "| K | status | objective (MCF) | objective (IP) | non-empty flows | cross edges "
        "covered | MCF time [s] | IP time [s] |",
        "|---|---|---|---|---|---|---|---|",
    ]
    solutions: dict[int, FlowSolution] = {}
    prev = np.inf
    for K in range(1, st["checkpoints"] + 2):
        mcf = solve_mcf(build.graph, K, settings.w_t, settings.w_c, settings.rho)
        ip = solve_ip(build.graph, K, settings.w_t, settings.w_c, settings.rho)
        solutions[K] = mcf
        rows.append(
            f"| {K} | {mcf.status} | {mcf.objective:.4f} | {ip.objective:.4f} | {mcf.n_flows} "
            f"| {mcf.cross_edges_covered} | {mcf.solve_time:.3f} | {ip.solve_time:.3f} |"
        )
        print(rows[-1], flush=True)
        if mcf.feasible and (mcf.empty > 0 or mcf.objective >= prev - 1e-9 * abs(prev)):
            break
        prev = mcf.objective
    for K, sol in solutions.items():
        if not sol.feasible or K < 3:
            continue
        fig, ax = plt.subplots(figsize=(5, 8))
        draw_checkpoint_graph(ax, build, sol)
        ax.set_title(
            f"checkpoint graph, K = {K}: {sol.n_flows} flows, "
            f"{sol.cross_edges_covered} cross edges",
            fontsize=9,
        )
        _save(fig, out / f"graph_K{K}.png")
        fig, ax = plt.subplots(figsize=(7, 7))
        draw_flows(ax, plan, build, sol)
        ax.set_title(f"flows in the workspace, K = {K}", fontsize=9)
        _save(fig, out / f"flows_K{K}.png")
    secured = plan_flow(plan, settings, build=build)
    secured.save(out / "flow_plan.json")
    rep = audit(secured)
    figure(
        secured,
        out / "flow_plan.png",
        rep,
        title=f"flow plan: {len(rep.vulnerable)} of {len(rep.windows)} windows vulnerable",
    )
    rows += [
        "",
        f"Chosen: K = {secured.metadata['K']} ({secured.metadata['flows']} cross-trajectory "
        f"robots), audit: {len(rep.vulnerable)} vulnerable windows of {len(rep.windows)}.",
        "",
        "| plan | attacker | episodes | undetected | attempted | detected | false alarms |",
        "|---|---|---|---|---|---|---|",
    ]
    from baselines.attackers import BoldAttacker, HonestAttacker, OracleAttacker
    from secenv.evaluate import evaluate_cell

    for name, p in (("unsecured input", plan), ("flow plan", secured)):
        for attacker, cls in (
            ("honest", HonestAttacker),
            ("oracle", OracleAttacker),
            ("bold", BoldAttacker),
        ):
            c = evaluate_cell(p, name, attacker, cls(p), args.episodes)
            rows.append(
                f"| {name} | {attacker} | {c.episodes} | {c.undetected:.1%} | {c.attempt:.1%} "
                f"| {c.detected:.1%} | {c.false_alarm:.1%} |"
            )
            print(rows[-1], flush=True)
    atomic_write_text(out / "table.md", "\n".join(rows) + "\n")
    print(f"wrote {out}/table.md, figures and flow_plan.json")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
