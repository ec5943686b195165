"""Deviation decisions and the environment with online tasks, side by side.

* **Time per deviation decision**: the latest certified regroup step for a robot, verifier and
  departure step, by the fast path (:class:`secenv.runtime.DeviationTable`, stage-1 tables)
  and by the exact certifier (:func:`secenv.runtime.certify` on the realized chain, tried
  from the latest candidate step down), on the secured Sec. 6.6 plan and the flow-secured
  Sec. 5.7 plan. Also how often the exact certifier grants a later step than the fast path
  (what the fast path's conservatism costs), and the one-time cost of building the tables.
* **Environment throughput** with online tasks on (Poisson, rate 1 per step, default defender:
  assignments and deviations) and off (the same plan without tasks), single env and B = 64.

    .venv/bin/python benchmarks/deviation.py [--steps 400]

Fails loudly when a shipped plan it measures is missing.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from secenv.env import BatchedEnv
from secenv.plan import Plan, load_plan
from secenv.runtime import Deviation, DeviationTable, certify
from secenv.scenario import CONFIG_DIR

PLANS = {
    "thesis_6_6_admm": CONFIG_DIR / "plans" / "thesis_6_6_admm.json",
    "thesis_5_7_flow": CONFIG_DIR / "plans" / "thesis_5_7_flow.json",
}


def with_tasks(plan: Plan, tasks: dict | None) -> Plan:
    d = plan.to_dict()
    d["scenario"]["tasks"] = tasks
    return Plan.from_dict(d)


def exact_latest(plan: Plan, table: DeviationTable, i: int, v: int, t_d: int) -> int:
    """The latest regroup step the exact certifier certifies (honest-feasible candidates)."""
    ids = plan.robot_ids
    cand = np.flatnonzero(table.together[i, v, t_d + 1 :]) + t_d + 1
    if not table.together[i, v, t_d]:
        return -1
    for t_r in cand[::-1]:
        if certify(plan, [Deviation(ids[i], t_d, int(t_r), ids[v])]).certified:
            return int(t_r)
    return -1


def decisions(name: str, plan: Plan, max_exact: int) -> None:
    t0 = time.perf_counter()
    table = DeviationTable(plan)
    pairs = [
        (i, v)
        for i in range(len(plan.robots))
        for v in range(len(plan.robots))
        if table.together[i, v].any()
    ]
    for i, v in pairs:
        table._tables(i, v)
    build = time.perf_counter() - t0
    T = plan.scenario.horizon
    queries = [(i, v, t) for i, v in pairs for t in range(T) if table.together[i, v, t]]
    t0 = time.perf_counter()
    fast = [table.latest_regroup(i, v, t) for i, v, t in queries]
    t_fast = (time.perf_counter() - t0) / len(queries)
    rng = np.random.default_rng(0)
    pick = rng.permutation(len(queries))[:max_exact]
    t0 = time.perf_counter()
    exact = [exact_latest(plan, table, *queries[k]) for k in pick]
    t_exact = (time.perf_counter() - t0) / len(pick)
    later = sum(e > fast[k] for e, k in zip(exact, pick, strict=True))
    wrong = sum(fast[k] > e for e, k in zip(exact, pick, strict=True))
    print(
        f"{name}: {len(pairs)} robot/verifier pairs, tables built in {build * 1e3:.1f} ms; "
        f"{len(queries)} decisions"
    )
    print(f"  fast path        {t_fast * 1e6:10.1f} us per decision")
    print(
        f"  exact certifier  {t_exact * 1e6:10.1f} us per decision ({len(pick)} sampled): "
        f"{t_exact / t_fast:,.0f}x the fast path"
    )
    print(
        f"  exact grants a later regroup in {later} of {len(pick)}; fast path later than exact "
        f"(must be 0): {wrong}"
    )
    if wrong:
        raise SystemExit("the fast path granted a step the exact certifier refuses")


def throughput(name: str, plan: Plan, steps: int) -> None:
    tasks = {"kind": "poisson", "rate": 1.0, "radius": 0.3, "lifetime": 6}
    for b in (1, 64):
        rates = []
        for label, spec in (("tasks off", None), ("tasks on", tasks)):
            env = BatchedEnv(plan=with_tasks(plan, spec), batch_size=b, compromised=None)
            out = env.reset(list(range(b)))
            t0 = time.perf_counter()
            k = 0
            for k in range(steps):
                out = env.step(None, None)
                if out.done.all():
                    out = env.reset(list(range(k * b, (k + 1) * b)))
            rates.append((label, b * steps / (time.perf_counter() - t0)))
        (l0, r0), (l1, r1) = rates
        print(
            f"{name} B={b:<3d} env-steps/s: {l0} {r0:9,.0f} | {l1} {r1:9,.0f} | ratio {r1 / r0:.2f}"
        )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--steps", type=int, default=400, help="env steps per measurement")
    ap.add_argument("--exact", type=int, default=40, help="decisions timed with the certifier")
    args = ap.parse_args()
    missing = [str(p) for p in PLANS.values() if not p.exists()]
    if missing:
        raise SystemExit(f"missing reference plans: {missing}")
    plans = {name: load_plan(path) for name, path in PLANS.items()}
    for name, plan in plans.items():
        decisions(name, plan, args.exact)
    for name, plan in plans.items():
        throughput(name, plan, args.steps)


if __name__ == "__main__":
    main()
