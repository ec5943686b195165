"""Flow problem of the sub-team planner (Secs. 5.5-5.6): MILP (5.2) vs min-cost flow, same K.

Random layered checkpoint graphs: ``P`` sub-teams, each a chain of vertices at increasing steps
from 0 to ``T``; random forward cross edges (from a vertex to a vertex of another sub-team at most
``T / 10`` steps later) from half of the vertices; about 80 % of the vertices are checkpoints,
starts and ends always. ``rho = min(0.01, 0.9 rho_limit)`` keeps every flow's cost positive
(Sec. 5.6) while making cross edges worth extra robots. ``K`` is the one :func:`plan_flows` picks
with ``mcf``; both methods then solve (5.2) at that ``K``. Times are wall times of the whole call
(model building, solve, path decomposition), after a warm-up solve of each method.

    python benchmarks/flow.py [--sizes 50 200 500 1000 2000] [--ip-time-limit 60] [--seed 0]
"""

from __future__ import annotations

import argparse
import math

import numpy as np

from baselines.planners.flow.problem import (
    CheckpointGraph,
    FlowSolution,
    plan_flows,
    rho_limit,
    solve_ip,
    solve_mcf,
)


def layered_graph(
    rng: np.random.Generator,
    n_vertices: int,
    n_teams: int,
    cross_prob: float = 0.5,
    checkpoint_frac: float = 0.8,
) -> CheckpointGraph:
    """A random layered checkpoint graph (see the module docstring)."""
    if n_teams < 2 or n_vertices < 2 * n_teams:
        raise ValueError(f"need >= 2 teams of >= 2 vertices, got {n_vertices} for {n_teams}")
    sizes = np.full(n_teams, n_vertices // n_teams)
    sizes[: n_vertices % n_teams] += 1
    T = 4 * int(sizes.max())
    team, tim = [], []
    for p, n in enumerate(sizes, start=1):
        inner = np.sort(rng.choice(np.arange(1, T), size=n - 2, replace=False))
        team.append(np.full(n, p))
        tim.append(np.r_[0, inner, T])
    team_a, time_a = np.concatenate(team), np.concatenate(tim)
    first = np.r_[0, np.cumsum(sizes)[:-1]]
    chain = np.concatenate([np.arange(f, f + n - 1) for f, n in zip(first, sizes, strict=True)])
    edges = [np.c_[chain, chain + 1]]
    window = max(2, T // 10)
    cross = []
    for u in np.flatnonzero(rng.random(n_vertices) < cross_prob):
        r = rng.choice(np.setdiff1d(np.arange(1, n_teams + 1), [team_a[u]]))
        cand = np.flatnonzero((team_a == r) & (time_a > time_a[u]) & (time_a <= time_a[u] + window))
        if cand.size:
            cross.append((u, rng.choice(cand)))
    if cross:
        edges.append(np.array(cross))
    cp_mask = rng.random(n_vertices) < checkpoint_frac
    cp_mask[first] = True
    cp_mask[first + sizes - 1] = True
    return CheckpointGraph(team_a, time_a, cp_mask, np.unique(np.concatenate(edges), axis=0))


def _fmt_time(s: FlowSolution, limit: float | None) -> str:
    if s.status == "time_limit":
        return f"> {limit:g}"
    return f"{s.solve_time:.3f}"


def _fmt_obj(s: FlowSolution) -> str:
    if s.status == "time_limit":
        inc = f"{s.objective:.4f}" if math.isfinite(s.objective) else "-"
        bnd = f"{s.bound:.4f}" if math.isfinite(s.bound) else "-"
        return f"{inc} (bound {bnd})"
    return f"{s.objective:.4f}" if s.feasible else "infeasible"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--sizes", type=int, nargs="+", default=[50, 200, 500, 1000, 2000])
    ap.add_argument("--ip-time-limit", type=float, default=60.0, help="seconds per IP solve")
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    warm = layered_graph(np.random.default_rng(1), 12, 3)
    solve_ip(warm, 3)
    solve_mcf(warm, 3)
    print(
        "Problem (5.2) at the K plan_flows(method='mcf') picks: MILP with K binary commodities "
        f"(cvxpy + HiGHS, gap 0, time limit {args.ip_time_limit:g} s) vs single-commodity "
        "min-cost flow (LP, highs-ds); times in seconds, whole call.\n"
    )
    cols = ["vertices", "edges", "teams", "rho", "K", "IP time", "MCF time", "IP/MCF"]
    cols += ["IP objective", "MCF objective"]
    print("| " + " | ".join(cols) + " |")
    print("|" + "---:|" * len(cols))
    rng = np.random.default_rng(args.seed)
    for n in args.sizes:
        P = int(np.clip(round(math.sqrt(n) / 5), 3, 8))
        g = layered_graph(rng, n, P)
        rho = min(0.01, 0.9 * rho_limit(g))
        chosen, _ = plan_flows(g, rho=rho, method="mcf")
        K = chosen.K
        mcf = solve_mcf(g, K, rho=rho)
        ip = solve_ip(g, K, rho=rho, time_limit=args.ip_time_limit)
        ratio = "-" if ip.status == "time_limit" else f"{ip.solve_time / mcf.solve_time:.1f}"
        row = [g.n_vertices, g.n_edges, P, f"{rho:.4g}", K, _fmt_time(ip, args.ip_time_limit)]
        row += [_fmt_time(mcf, None), ratio, _fmt_obj(ip), _fmt_obj(mcf)]
        print("| " + " | ".join(map(str, row)) + " |", flush=True)


if __name__ == "__main__":
    main()
