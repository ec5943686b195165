"""APMAPF synthesis: our one-SAT-per-horizon encoding against an exists-forall z3 encoding.

Both search the same horizons upward from the reference's lower bound and must agree on the
minimal horizon; z3 solves ``exists plan . valid(plan) and forall attack . not attack(plan)``
(our own encoding, written from the definition in ``baselines/planners/apmapf/grid.py``, as
the reference does through pysmt). Instances: ``small.dat`` of the reference, then seeded
random worlds growing to 16 x 16 with 4 robots (a wall with gaps, safe cells in some gaps).
Every time is wall-clock to the minimal horizon (all smaller horizons proven infeasible);
z3 stops at ``--budget`` seconds per instance.

With ``--largest``, each solver then walks a ladder of growing instances (the table's sizes,
then ours alone on 20 x 20 up to 64 x 64 with more robots) until one is not finished within
``--budget``, and the largest finished instance of each is printed. Ours runs in a child
process that is killed at the budget; z3 stops at its own timeout.

    pip install -e '.[bench]'          # z3-solver; the script stops when it is missing
    .venv/bin/python benchmarks/apmapf.py [--budget 60] [--sizes 8 10 12 16] [--largest]
"""

from __future__ import annotations

import argparse
import multiprocessing as mp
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


def robots_for(n: int) -> int:
    """Robots in the random instance of side ``n``: 2 up to 8, 3 up to 12, then one per 4 cells."""
    return 2 if n <= 8 else (3 if n <= 12 else max(4, n // 4))


def _ours_child(inst: GridInstance, out: mp.Queue) -> None:
    t0 = time.perf_counter()
    result = synthesize(inst)
    out.put((result.horizon, time.perf_counter() - t0))


def ours_within(inst: GridInstance, budget_s: float) -> tuple[int | None, float]:
    """Our minimal horizon (``None``: not finished in ``budget_s``) and the time taken."""
    queue: mp.Queue = mp.get_context("fork").Queue()
    child = mp.get_context("fork").Process(target=_ours_child, args=(inst, queue))
    t0 = time.perf_counter()
    child.start()
    child.join(budget_s)
    if child.is_alive():
        child.kill()
        child.join()
        return None, time.perf_counter() - t0
    if queue.empty():
        raise SystemExit(f"our synthesizer failed (exit code {child.exitcode})")
    return queue.get()


def largest(ladder: list[int], budget_s: float, known: dict) -> None:
    """Walk ``ladder`` (grid sides, seed 0) per solver until one instance is not finished.

    ``known`` maps ``(solver, n)`` to a ``(horizon, seconds)`` already measured in the table.
    """
    print(f"\nlargest instance finished within {budget_s:.0f} s (seed 0 of each size)")
    for solver in ("ours", "z3"):
        best = None
        for n in ladder:
            if solver == "z3" and n > 16:
                break  # z3 is not run past the table's largest size
            R = robots_for(n)
            inst = random_instance(0, n, R)
            run = ours_within if solver == "ours" else z3_minimal
            H, took = known[(solver, n)] if (solver, n) in known else run(inst, budget_s)
            if took > budget_s:
                H = None
            done = "H=" + str(H) if H is not None else "not finished"
            print(f"  {solver:<5} n={n:<3} R={R:<3} {done:<14} {took:8.1f} s", flush=True)
            if H is None:
                break
            best = (n, R, H, took)
        if best is None:
            print(f"  {solver}: none finished")
        else:
            n, R, H, took = best
            print(f"  {solver}: largest finished {n} x {n}, {R} robots, H={H} in {took:.1f} s")


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--budget", type=float, default=60.0, help="z3 seconds per instance")
    ap.add_argument("--sizes", type=int, nargs="+", default=[6, 8, 10, 12, 16])
    ap.add_argument("--seeds", type=int, default=2, help="random instances per size")
    ap.add_argument("--largest", action="store_true", help="walk the growing ladder too")
    args = ap.parse_args()
    cases = [("small.dat", SMALL, None)]
    for n in args.sizes:
        for s in range(args.seeds):
            robots = robots_for(n)
            inst = random_instance(s, n, robots)
            cases.append((f"random n={n} R={robots} seed={s}", inst, n if s == 0 else None))
    known: dict = {}  # (solver, side) -> (horizon, seconds), seed 0, for the ladder
    print(f"z3 {z3.get_version_string()}, budget {args.budget:.0f} s per instance")
    head = (
        f"{'instance':<28}{'H':>5}{'all-SAT s':>10}{'ours s':>9}{'z3 H':>6}{'z3 s':>9}{'ratio':>9}"
    )
    print(head)
    for name, inst, side in cases:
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
        if side is not None:
            known[("ours", side)] = (ours.horizon, t_ours)
            known[("z3", side)] = (h_z3, t_z3)
        if h_z3 is not None and h_z3 != ours.horizon:
            raise SystemExit(f"{name}: z3 says H={h_z3}, ours H={ours.horizon}")
        if h_z3:
            z3_cell = f"{h_z3:>6}{t_z3:>9.2f}{t_z3 / t_ours:>8.1f}x"
        else:
            over = ">" + format(t_z3 / t_ours, ".0f") + "x"
            z3_cell = f"{'-':>6}{'>' + format(t_z3, '.0f'):>9}{over:>9}"
        print(f"{name:<28}{ours.horizon:>5}{t_every:>10.2f}{t_ours:>9.2f}{z3_cell}", flush=True)
    print(
        "H: minimal horizon (positions); all-SAT: our solver on every horizon from the "
        "reference's bound; ours: the default (horizons below the exact reachability bound "
        "proven by it, the rest by the solver); ratio: z3 time / ours; '-': z3 out of budget"
    )
    if args.largest:
        ladder = sorted({*args.sizes, 20, 24, 32, 40, 48, 64})
        largest(ladder, args.budget, known)
    return 0


if __name__ == "__main__":
    sys.exit(main())
