"""APMAPF synthesis: our one-SAT-per-horizon encoding against an exists-forall z3 encoding.

Both search the same horizons upward from the reference's lower bound and must agree on the
minimal horizon; z3 solves ``exists plan . valid(plan) and forall attack . not attack(plan)``
(our own encoding, written from the definition in ``baselines/planners/apmapf/grid.py``, as
the reference does through pysmt). Instances: ``small.dat`` of the reference, then seeded
random worlds growing to 16 x 16 with 4 robots (a wall with gaps, safe cells in some gaps).
Every time is wall-clock to the minimal horizon (all smaller horizons proven infeasible);
z3 stops at ``--budget`` seconds per instance.

    pip install -e '.[bench]'          # z3-solver; the script stops when it is missing
    .venv/bin/python benchmarks/apmapf.py [--budget 60] [--sizes 8 10 12 16]
"""

from __future__ import annotations

import argparse
import sys
import time

import numpy as np

from baselines.planners.apmapf import SMALL, GridInstance, find_attack, synthesize
from baselines.planners.apmapf.grid import bfs_distances
from baselines.planners.apmapf.synth import reference_lower_bound

try:
    import z3
except ImportError:  # a missing reference must not print a number
    sys.exit("z3-solver is not installed: pip install -e '.[bench]' (this comparison needs it)")


def z3_horizon(inst: GridInstance, H: int, timeout_s: float) -> str:
    """``"sat"``, ``"unsat"`` or ``"unknown"`` (timeout) for horizon ``H``."""
    R = inst.robots
    P = [[(z3.Int(f"p{i}_{t}_x"), z3.Int(f"p{i}_{t}_y")) for t in range(H)] for i in range(R)]

    def same(a, b):
        return z3.And(a[0] == b[0], a[1] == b[1])

    def on_grid(a):
        return z3.And(a[0] >= 0, a[1] >= 0, a[0] < inst.size, a[1] < inst.size)

    def absz(v):
        return z3.If(v >= 0, v, -v)

    def near(a, b):
        return absz(a[0] - b[0]) + absz(a[1] - b[1]) <= 1

    def cell(c):
        return (z3.IntVal(c[0]), z3.IntVal(c[1]))

    blocked = [cell(c) for c in (*inst.obstacles, *inst.safes)]
    walls = [cell(c) for c in inst.obstacles]
    safes = [cell(c) for c in inst.safes]
    valid = []
    for i in range(R):
        valid.append(same(P[i][0], cell(inst.starts[i])))
        valid.append(z3.Or([same(P[i][t], cell(inst.goals[i])) for t in range(H)]))
        for t in range(H):
            valid.append(on_grid(P[i][t]))
            valid += [z3.Not(same(P[i][t], b)) for b in blocked]
            if t:
                valid.append(near(P[i][t - 1], P[i][t]))
    for t in range(H):
        for i in range(R):
            for j in range(i + 1, R):
                valid.append(z3.Not(same(P[i][t], P[j][t])))
    proof = []
    for i in range(R):
        A = [(z3.Int(f"a{i}_{t}_x"), z3.Int(f"a{i}_{t}_y")) for t in range(H)]
        attack = [same(A[0], cell(inst.starts[i]))]
        attack.append(z3.Or([same(A[t], s) for t in range(H) for s in safes]))
        for t in range(H):
            attack.append(on_grid(A[t]))
            attack += [z3.Not(same(A[t], w)) for w in walls]
            if t:
                attack.append(near(A[t - 1], A[t]))
            for j in range(R):
                if j == i:
                    continue
                attack.append(z3.Not(same(A[t], P[j][t])))
                seen = z3.Or(near(P[j][t], P[i][t]), near(A[t], P[j][t]))
                attack.append(z3.Implies(seen, same(A[t], P[i][t])))
        proof.append(z3.ForAll([v for a in A for v in a], z3.Not(z3.And(attack))))
    s = z3.Solver()
    s.set("timeout", max(1, int(timeout_s * 1000)))
    s.add(*valid, *proof)
    return str(s.check())


def z3_minimal(inst: GridInstance, budget_s: float) -> tuple[int | None, float]:
    """The minimal horizon by z3 (``None``: budget spent first) and the time taken."""
    t0 = time.perf_counter()
    H = reference_lower_bound(inst)
    while True:
        left = budget_s - (time.perf_counter() - t0)
        if left <= 0:
            return None, time.perf_counter() - t0
        answer = z3_horizon(inst, H, left)
        if answer == "sat":
            return H, time.perf_counter() - t0
        if answer == "unknown":
            return None, time.perf_counter() - t0
        H += 1


def random_instance(seed: int, n: int, robots: int) -> GridInstance:
    """A wall across the grid with a few gaps, safe cells in some gaps, robots on both sides."""
    rng = np.random.default_rng(seed)
    for _ in range(200):
        col = int(rng.integers(n // 3, n - n // 3))
        gaps = set(rng.choice(n, size=max(2, n // 4), replace=False).tolist())
        safes = {(col, int(y)) for y in list(gaps)[: max(1, len(gaps) // 2)]}
        obstacles = {(col, y) for y in range(n) if y not in gaps}
        left = [(x, y) for x in range(col) for y in range(n)]
        right = [(x, y) for x in range(col + 1, n) for y in range(n)]
        starts = [left[k] for k in rng.choice(len(left), robots, replace=False)]
        goals = [right[k] for k in rng.choice(len(right), robots, replace=False)]
        try:
            inst = GridInstance(
                n, tuple(starts), tuple(goals), frozenset(obstacles), frozenset(safes)
            )
        except ValueError:
            continue
        if all(inst.goals[i] in bfs_distances(inst, inst.starts[i]) for i in range(robots)):
            return inst
    raise RuntimeError(f"no instance for seed {seed}")  # pragma: no cover


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--budget", type=float, default=60.0, help="z3 seconds per instance")
    ap.add_argument("--sizes", type=int, nargs="+", default=[6, 8, 10, 12, 16])
    ap.add_argument("--seeds", type=int, default=2, help="random instances per size")
    args = ap.parse_args()
    cases = [("small.dat", SMALL)]
    for n in args.sizes:
        for s in range(args.seeds):
            robots = 2 if n <= 8 else (3 if n <= 12 else 4)
            cases.append((f"random n={n} R={robots} seed={s}", random_instance(s, n, robots)))
    print(f"z3 {z3.get_version_string()}, budget {args.budget:.0f} s per instance")
    head = (
        f"{'instance':<28}{'H':>5}{'all-SAT s':>10}{'ours s':>9}{'z3 H':>6}{'z3 s':>9}{'ratio':>9}"
    )
    print(head)
    for name, inst in cases:
        t0 = time.perf_counter()
        every = synthesize(inst, h_min=reference_lower_bound(inst))  # the solver on every H
        t_every = time.perf_counter() - t0
        t0 = time.perf_counter()
        ours = synthesize(inst)  # the default: the reachability bound first
        t_ours = time.perf_counter() - t0
        assert every.horizon == ours.horizon
        assert ours.plan is not None and all(
            find_attack(inst, ours.plan, i) is None for i in range(inst.robots)
        )
        h_z3, t_z3 = z3_minimal(inst, args.budget)
        if h_z3 is not None and h_z3 != ours.horizon:
            raise SystemExit(f"{name}: z3 says H={h_z3}, ours H={ours.horizon}")
        if h_z3:
            z3_cell = f"{h_z3:>6}{t_z3:>9.2f}{t_z3 / t_ours:>8.1f}x"
        else:
            over = ">" + format(t_z3 / t_ours, ".0f") + "x"
            z3_cell = f"{'-':>6}{'>' + format(t_z3, '.0f'):>9}{over:>9}"
        print(f"{name:<28}{ours.horizon:>5}{t_every:>10.2f}{t_ours:>9.2f}{z3_cell}")
    print(
        "H: minimal horizon (positions); all-SAT: our solver on every horizon from the "
        "reference's bound; ours: the default (horizons below the exact reachability bound "
        "proven by it, the rest by the solver); ratio: z3 time / ours; '-': z3 out of budget"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
