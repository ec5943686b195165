"""Exact window-vs-polygon minimum: our batched numpy routine vs the same SOCP through cvxpy.

The audit's inner loop is ``min_{p in F} dist(p, D1) + dist(p, D2)`` for every window and every
forbidden polygon (secenv.geometry.min_disk_distance_sum). This script times it on random
windows against cvxpy (Clarabel) solving the identical convex program one window at a time,
checks that both agree, and prints the side-by-side ratio.

    .venv/bin/python benchmarks/audit_windows.py [--windows 2000] [--cvxpy-windows 100]
"""

from __future__ import annotations

import argparse
import time

import cvxpy as cp
import numpy as np

from secenv.geometry import halfspaces, min_disk_distance_sum
from secenv.plan import load_plan
from secenv.scenario import CONFIG_DIR
from secenv.security import audit


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--windows", type=int, default=2000)
    ap.add_argument("--cvxpy-windows", type=int, default=100)
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    rng = np.random.default_rng(args.seed)
    poly = np.array([[3.0, 3.0], [5.0, 3.0], [5.5, 4.0], [5.0, 4.5], [3.0, 4.5]])
    n = args.windows
    c1, c2 = rng.uniform(0, 8, (n, 2)), rng.uniform(0, 8, (n, 2))
    r1, r2 = rng.uniform(0, 1, n), rng.uniform(0, 1, n)

    min_disk_distance_sum(poly, c1[:10], r1[:10], c2[:10], r2[:10])  # warm-up
    t0 = time.perf_counter()
    ours, _ = min_disk_distance_sum(poly, c1, r1, c2, r2)
    t_ours = (time.perf_counter() - t0) / n

    a, b = halfspaces(poly)
    p = cp.Variable(2)
    pc1, pc2 = cp.Parameter(2), cp.Parameter(2)
    pr1, pr2 = cp.Parameter(nonneg=True), cp.Parameter(nonneg=True)
    obj = cp.pos(cp.norm(p - pc1) - pr1) + cp.pos(cp.norm(p - pc2) - pr2)
    prob = cp.Problem(cp.Minimize(obj), [a @ p <= b])
    m = min(args.cvxpy_windows, n)
    ref = np.empty(m)
    t0 = time.perf_counter()
    for i in range(m):
        pc1.value, pc2.value, pr1.value, pr2.value = c1[i], c2[i], r1[i], r2[i]
        prob.solve(solver=cp.CLARABEL)
        ref[i] = prob.value
    t_cvx = (time.perf_counter() - t0) / m

    err = np.abs(ours[:m] - ref).max()
    print(f"windows: {n} (ours, one batch), {m} (cvxpy+Clarabel, parametrized, one by one)")
    print(f"{'method':<28} {'us/window':>12}")
    print(f"{'secenv (numpy, batched)':<28} {t_ours * 1e6:>12.1f}")
    print(f"{'cvxpy + Clarabel':<28} {t_cvx * 1e6:>12.1f}")
    print(f"speed-up: {t_cvx / t_ours:.0f}x   max |difference|: {err:.2e} m")

    # the whole audit of the shipped example plan (stages 2-3 solve SOCPs for flagged windows)
    plan = load_plan(CONFIG_DIR / "plans" / "thesis_4_5_1_naive.yaml")
    t0 = time.perf_counter()
    report = audit(plan)
    print(
        f"full audit of thesis_4_5_1_naive: {time.perf_counter() - t0:.2f} s, "
        f"{len(report.windows)} windows, {len(report.vulnerable)} not proven safe"
    )


if __name__ == "__main__":
    main()
