"""ADMM planner vs scipy SLSQP on the same problem (Sec. 3.4 scenario, velocity constraints).

Same objective (smooth-min information, analytic gradient), same constraints (speed limit with
the planner's margin, workspace bounds, fixed start/goal), same straight-line initialization.
SLSQP gets the velocity constraints as ``L^2 - |q_j - q_{j-1}|^2 >= 0`` with their exact
Jacobian. Prints both times, both objectives and the ratios.

    python benchmarks/planner.py [--scenario thesis_3_4_free] [--maxiter 300]
"""

from __future__ import annotations

import argparse
import time

import numpy as np
from scipy.optimize import minimize

from baselines.planners.admm import Margins, plan_admm, straight_lines
from baselines.planners.admm.check import violations
from secenv.mapping import InformationField
from secenv.scenario import load_scenario


def slsqp(scenario, maxiter: int):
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

    t0 = time.perf_counter()
    res = minimize(
        fun,
        X0[free],
        jac=True,
        method="SLSQP",
        bounds=list(zip(lo, hi, strict=True)),
        constraints=[{"type": "ineq", "fun": cons, "jac": cons_jac}],
        options={"maxiter": maxiter, "ftol": 1e-9},
    )
    return full(res.x), time.perf_counter() - t0, res


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--scenario", default="thesis_3_4_free")
    ap.add_argument("--maxiter", type=int, default=300, help="SLSQP iteration limit")
    args = ap.parse_args()
    sc = load_scenario(args.scenario)
    if sc.forbidden or sc.obstacles or sc.schedule or sc.waypoints or sc.cameras:
        raise SystemExit("this benchmark compares velocity-only problems (e.g. thesis_3_4_free)")
    field = InformationField.from_scenario(sc)
    t0 = time.perf_counter()
    plan = plan_admm(sc, secured=False)
    t_admm = time.perf_counter() - t0
    X_s, t_slsqp, res = slsqp(sc, args.maxiter)
    phi_a, phi_s = field.objective(plan.trajectories), field.objective(X_s)
    viol_s = max(violations(sc, X_s, secured=False).values())
    n = int(np.prod(plan.trajectories[:, 1:-1].shape))
    print(f"scenario {sc.name}: {n} variables, {sc.horizon * len(sc.teams)} velocity constraints")
    print(f"{'solver':<8} {'time [s]':>9} {'objective':>10} {'max viol':>9}  notes")
    print(
        f"{'ADMM':<8} {t_admm:>9.2f} {phi_a:>10.4f} {0.0:>9.1e}  "
        f"{plan.metadata['iterations']} outer iterations"
    )
    print(
        f"{'SLSQP':<8} {t_slsqp:>9.2f} {phi_s:>10.4f} {viol_s:>9.1e}  "
        f"{res.nit} iterations, status {res.status}: {res.message}"
    )
    print(
        f"time ratio SLSQP/ADMM = {t_slsqp / t_admm:.1f}x; "
        f"objective ADMM/SLSQP = {phi_a / phi_s:.4f} ({100 * (phi_a / phi_s - 1):+.2f}%)"
    )


if __name__ == "__main__":
    main()
