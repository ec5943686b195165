"""ADMM planner vs scipy SLSQP on the same problems: the Sec. 3.4 scenario (velocity
constraints) and a small secured problem (co-observations and reachability).

Same objective (smooth-min information, analytic gradient), same constraints with the planner's
margins (speed limit, workspace bounds, fixed start/goal), same straight-line initialization.
SLSQP gets the velocity constraints as ``L^2 - |q_j - q_{j-1}|^2 >= 0`` with their exact
Jacobian. The secured problem (:data:`SECURED`: two teams, three co-observations, one forbidden
square) adds co-observations as ``d^2 - |q_a - q_b|^2 >= 0`` and reachability as
``|p - f1| + |p - f2| - 2a >= 0`` at 64 points ``p`` on the region's boundary for every window
ellipse (foci ``f1, f2``, semi-major axis ``a`` with the audit's slack and the planner's margin;
for a convex region this is the ellipse-disjointness test of the ADMM's reachability map, at
sampled points). Its region-avoidance constraint is inactive at both solutions and is left to
the independent check. Both results are checked by
:func:`~baselines.planners.admm.check.violations` and, secured, by the audit. Prints both
times, both objectives and the ratios.

    python benchmarks/planner.py [--scenario thesis_3_4_free] [--maxiter 300]
"""

from __future__ import annotations

import argparse
import time

import numpy as np
from scipy.optimize import minimize

from baselines.planners.admm import Margins, plan_admm, straight_lines
from baselines.planners.admm.check import violations
from baselines.planners.admm.planner import reachability_windows
from baselines.planners.admm.problems import SMALL_SECURED
from secenv.mapping import InformationField
from secenv.plan import Plan
from secenv.scenario import Scenario, load_scenario
from secenv.security import audit

#: the secured problem (a copy with its own name: the tests plan the same one)
SECURED = {**SMALL_SECURED, "name": "secured_small"}


def _boundary(vertices: np.ndarray, n: int = 64) -> np.ndarray:
    """``n`` points spread along a polygon's boundary (its vertices among them)."""
    v = np.asarray(vertices, dtype=np.float64)
    edges = np.roll(v, -1, axis=0) - v
    lengths = np.linalg.norm(edges, axis=1)
    s = np.linspace(0.0, lengths.sum(), n, endpoint=False)
    k = np.minimum(np.searchsorted(np.cumsum(lengths), s, side="right"), len(v) - 1)
    before = np.concatenate([[0.0], np.cumsum(lengths)[:-1]])[k]
    pts = v[k] + ((s - before) / lengths[k])[:, None] * edges[k]
    return np.vstack([pts, v])


def _secured_rows(scenario, X0: np.ndarray):
    """Constraint function and Jacobian (over all of ``X``) of co-observations and sampled
    reachability, for SLSQP."""
    schedule = [{"teams": list(c.teams), "t": c.t} for c in scenario.schedule]
    m = Margins()
    d = scenario.d_max * (1 - m.coobservation)
    pairs = [(c["teams"][0] - 1, c["teams"][1] - 1, c["t"]) for c in schedule]
    windows = reachability_windows(scenario, schedule, m.reach)
    samples = np.vstack([_boundary(p.vertices) for p in scenario.forbidden_polygons()])
    shape = X0.shape

    def focus(X, f):
        return X[f.team, f.t] if f.team >= 0 else np.asarray(f.point, dtype=np.float64)

    def fun(X):
        rows = [d**2 - np.sum((X[a, t] - X[b, t]) ** 2) for a, b, t in pairs]
        for f1, f2, a in windows:
            p1, p2 = focus(X, f1), focus(X, f2)
            dist = np.linalg.norm(samples - p1, axis=1) + np.linalg.norm(samples - p2, axis=1)
            rows.extend(dist - 2 * a)
        return np.array(rows)

    def jac(X):
        J = []
        for a, b, t in pairs:
            row = np.zeros(shape)
            row[a, t] = -2 * (X[a, t] - X[b, t])
            row[b, t] = 2 * (X[a, t] - X[b, t])
            J.append(row.ravel())
        for f1, f2, _ in windows:
            block = np.zeros((len(samples), *shape))
            for f in (f1, f2):
                if f.team >= 0:
                    diff = X[f.team, f.t] - samples
                    block[:, f.team, f.t] += diff / np.linalg.norm(diff, axis=1, keepdims=True)
            J.extend(block.reshape(len(samples), -1))
        return np.array(J)

    return fun, jac


def slsqp(scenario, maxiter: int, secured: bool = False):
    T, P = scenario.horizon, len(scenario.teams)
    X0 = straight_lines(scenario)
    field = InformationField.from_scenario(scenario)
    limit = scenario.step_length * (1 - Margins().velocity)
    free = np.zeros_like(X0, dtype=bool)
    free[:, 1:T] = True
    (x0b, y0b), (x1b, y1b) = scenario.bounds
    m = Margins().bounds
    lo = np.broadcast_to([x0b + m, y0b + m], X0.shape)[free]
    hi = np.broadcast_to([x1b - m, y1b - m], X0.shape)[free]

    def full(x):
        X = X0.copy()
        X[free] = x
        return X

    def fun(x):
        v, g = field.value_and_gradient(full(x))
        return -v, -g[free]

    def cons(x):
        d = np.diff(full(x), axis=1)
        return limit**2 - np.einsum("ptk,ptk->pt", d, d).ravel()

    def cons_jac(x):
        d = np.diff(full(x), axis=1)  # (P, T, 2)
        J = np.zeros((P, T, P, T + 1, 2))
        for p in range(P):
            for t in range(T):
                J[p, t, p, t + 1] = -2 * d[p, t]
                J[p, t, p, t] = 2 * d[p, t]
        return J.reshape(P * T, -1)[:, free.ravel()]

    constraints = [{"type": "ineq", "fun": cons, "jac": cons_jac}]
    if secured:
        g, g_jac = _secured_rows(scenario, X0)
        constraints.append(
            {
                "type": "ineq",
                "fun": lambda x: g(full(x)),
                "jac": lambda x: g_jac(full(x))[:, free.ravel()],
            }
        )
    t0 = time.perf_counter()
    res = minimize(
        fun,
        X0[free],
        jac=True,
        method="SLSQP",
        bounds=list(zip(lo, hi, strict=True)),
        constraints=constraints,
        options={"maxiter": maxiter, "ftol": 1e-9},
    )
    return full(res.x), time.perf_counter() - t0, res


def compare(sc, maxiter: int, secured: bool) -> None:
    """Both solvers on one problem, side by side."""
    field = InformationField.from_scenario(sc)
    t0 = time.perf_counter()
    plan = plan_admm(sc, secured=secured)
    t_admm = time.perf_counter() - t0
    X_s, t_slsqp, res = slsqp(sc, maxiter, secured)
    phi_a, phi_s = field.objective(plan.trajectories), field.objective(X_s)
    viol_a = max(violations(sc, plan.trajectories, secured=secured).values())
    viol_s = max(violations(sc, X_s, secured=secured).values())
    n = int(np.prod(plan.trajectories[:, 1:-1].shape))
    what = "velocity" if not secured else "velocity, co-observation and reachability"
    print(f"\nscenario {sc.name}: {n} variables, {what} constraints")
    print(f"{'solver':<8} {'time [s]':>9} {'objective':>10} {'max viol':>9}  notes")
    notes = f"{plan.metadata['iterations']} outer iterations ({plan.metadata['strategy']})"
    if secured:
        notes += f", audit: {len(audit(plan).vulnerable)} vulnerable windows"
    print(f"{'ADMM':<8} {t_admm:>9.2f} {phi_a:>10.4f} {viol_a:>9.1e}  {notes}")
    notes = f"{res.nit} iterations, status {res.status}: {res.message}"
    if secured:
        vuln = audit(Plan.from_simple(sc, X_s, plan.metadata["schedule"])).vulnerable
        notes += f", audit: {len(vuln)} vulnerable windows"
    print(f"{'SLSQP':<8} {t_slsqp:>9.2f} {phi_s:>10.4f} {viol_s:>9.1e}  {notes}")
    print(
        f"time ratio SLSQP/ADMM = {t_slsqp / t_admm:.3g}x; "
        f"objective ADMM/SLSQP = {phi_a / phi_s:.4f} ({100 * (phi_a / phi_s - 1):+.2f}%)"
    )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--scenario", default="thesis_3_4_free", help="a velocity-only scenario")
    ap.add_argument("--maxiter", type=int, default=300, help="SLSQP iteration limit")
    args = ap.parse_args()
    sc = load_scenario(args.scenario)
    if sc.forbidden or sc.obstacles or sc.schedule or sc.waypoints or sc.cameras:
        raise SystemExit("this benchmark compares velocity-only problems (e.g. thesis_3_4_free)")
    compare(sc, args.maxiter, secured=False)
    compare(Scenario.from_dict(SECURED), args.maxiter, secured=True)


if __name__ == "__main__":
    main()
