"""Distributed consensus-ADMM task assignment vs the centralized LP (scipy HiGHS), side by side.

For team sizes A and online-task counts K, over random instances (positions in an 8 x 8 m
world, random connected communication graphs): time per assignment of both, ADMM iterations
(one local QP and ``inner = 5`` Laplacian communication rounds each) and how often the
distributed result reaches the LP optimum.

    python benchmarks/assignment.py [--instances 50]
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from secenv.defenders.assignment import assign, assign_centralized, square_problem


def instance(rng: np.random.Generator, A: int, K: int):
    while True:
        adj = np.triu(rng.random((A, A)) < 0.4, 1)
        adj = adj | adj.T
        try:
            return square_problem(
                rng.uniform(0, 8, (A, 2)), rng.uniform(0, 8, 2), rng.uniform(0, 8, (K, 2)), adj
            )
        except ValueError:
            continue


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--instances", type=int, default=50)
    args = ap.parse_args()
    rng = np.random.default_rng(0)
    print(
        f"{'A':>3} {'K':>3} {'ADMM ms':>9} {'LP ms':>8} {'ratio':>6} {'iters med':>9} "
        f"{'iters max':>9} {'rounds med':>10} {'optimal':>8}"
    )
    for A, K in [(2, 1), (3, 2), (5, 3), (5, 8), (10, 4), (10, 10)]:
        ta, tl, its, good = [], [], [], 0
        for _ in range(args.instances):
            pr = instance(rng, A, K)
            t0 = time.perf_counter()
            res = assign(pr)
            ta.append(time.perf_counter() - t0)
            t0 = time.perf_counter()
            ref, _ = assign_centralized(pr)
            tl.append(time.perf_counter() - t0)
            its.append(res.iterations)
            good += abs(res.objective - ref) <= 1e-7 * max(1.0, abs(ref))
        a_ms, l_ms = 1e3 * np.mean(ta), 1e3 * np.mean(tl)
        print(
            f"{A:>3} {K:>3} {a_ms:>9.2f} {l_ms:>8.2f} {a_ms / l_ms:>6.1f} "
            f"{np.median(its):>9.0f} {np.max(its):>9d} {5 * np.median(its):>10.0f} "
            f"{good:>4d}/{args.instances}"
        )
    print("ADMM time is the whole team simulated on one core; on robots each agent does 1/A of it")


if __name__ == "__main__":
    main()
