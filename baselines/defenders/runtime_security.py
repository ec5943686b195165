"""Run-time security with online tasks: honest false alarms and attacks under deviations.

    python -m baselines.defenders.runtime_security [--out runs/runtime] [--honest 160]
        [--episodes 1000] [--worlds 20]

1. **False alarms**: honest episodes (no attacker) with the default defender, over every shipped
   plan (``configs/plans``, plus the secured ``thesis_4_5_1`` plan with team 1 of three robots)
   x ``team_watch`` off / on x online tasks: scripted (the scenario's own, or four tasks near the
   trajectories drawn from a fixed seed) and Poisson at rates 0.3, 1 and 3 per step. The
   flow-secured Sec. 5.7 plan (``thesis_5_7_flow.json``) is one of the shipped plans. Every
   alarm is a false alarm here.
2. **Security under deviations**: the secured Sec. 6.6 plan (``thesis_6_6_admm.json`` when it
   ships, else the unsecured one, marked), the flow-secured Sec. 5.7 plan with Poisson tasks
   (rate 1) and ``--worlds`` generated worlds (:mod:`secenv.worlds`, half
   :func:`~secenv.worlds.random_world`, half :func:`~secenv.worlds.departure_probe_world`),
   against the audit's oracle, the deviation attacker (window departure -> regroup, exactly,
   with the oracle for the static windows), its bold variant (attacks every deviation) and the
   bold attacker (straight at the nearest region from the start), ``--episodes`` episodes each,
   with the tasks served per episode (against ``defender="track"``: the cost of security).

Writes ``table.md`` under ``--out`` and prints every row as it is measured.
"""

from __future__ import annotations

import argparse
import time
from collections import Counter
from pathlib import Path

import numpy as np

from baselines.attackers import BoldAttacker, HonestAttacker, OracleAttacker
from baselines.attackers.deviation import DeviationAttacker
from baselines.defenders.experiments import with_spares
from secenv.env import BatchedEnv, StepOutput
from secenv.evaluate.rollout import rollout
from secenv.outputs import atomic_write_text
from secenv.plan import Plan, load_plan
from secenv.scenario import CONFIG_DIR, ScriptedTasks
from secenv.security import audit
from secenv.sim.tasks import SERVED
from secenv.worlds import departure_probe_world, random_world

PLANS = CONFIG_DIR / "plans"
RATES = (0.3, 1.0, 3.0)


def with_tasks(plan: Plan, tasks: dict) -> Plan:
    """The same plan (trajectories, events, flows) in its scenario with ``tasks`` instead."""
    d = plan.to_dict()
    d["scenario"]["tasks"] = tasks
    d["scenario"]["name"] = f"{d['scenario']['name']}_tasks"
    return Plan.from_dict(d, source=f"{plan.scenario.name} + tasks")


def scripted_near(plan: Plan, n: int = 4, seed: int = 0) -> dict:
    """``n`` scripted tasks near the team trajectories at random steps (a fixed seed)."""
    rng = np.random.default_rng(seed)
    sc = plan.scenario
    (x0, y0), (x1, y1) = sc.bounds
    items = []
    for _ in range(n):
        p = int(rng.integers(len(sc.teams)))
        t = int(rng.integers(1, max(2, sc.horizon - 2)))
        pos = plan.trajectories[p, t] + rng.uniform(-1.5, 1.5, 2)
        pos = np.clip(pos, [x0, y0], [x1, y1])
        items.append({"t": t, "position": pos.tolist(), "radius": 0.3, "lifetime": 6})
    return {"kind": "scripted", "items": items}


def shipped_plans() -> dict[str, Plan]:
    """Every plan under ``configs/plans`` and the secured Sec. 4.5.1 plan with spare robots."""
    out = {p.stem: load_plan(p) for p in sorted(PLANS.glob("*.json"))}
    out.update({p.stem: load_plan(p) for p in sorted(PLANS.glob("*.yaml"))})
    out["thesis_4_5_1_admm+spares"] = with_spares(out["thesis_4_5_1_admm"], 1, 3, None)
    return out


def task_variants(plan: Plan) -> dict[str, dict]:
    own = plan.scenario.tasks
    scripted = (
        own.model_dump() if isinstance(own, ScriptedTasks) and own.items else scripted_near(plan)
    )
    out = {"scripted": scripted}
    for rate in RATES:
        out[f"poisson {rate:g}"] = {"kind": "poisson", "rate": rate, "radius": 0.3, "lifetime": 6}
    return out


def _episodes(env: BatchedEnv, n: int, attacker=None) -> tuple[BatchedEnv, Counter, np.ndarray]:
    """Episodes of seeds ``0 .. n-1`` through the evaluation's rollout
    (:func:`secenv.evaluate.rollout.rollout`; ``attacker`` an ``obs -> actions`` policy, none:
    the honest attacker): the env after them, the alarms by kind, and which episodes raised
    one."""
    kinds: Counter = Counter()
    alarmed = np.zeros(n, dtype=bool)

    def count(out: StepOutput) -> None:
        for a in out.alarms:
            kinds[a.kind] += 1
            alarmed[a.batch] = True

    policy = HonestAttacker(env.plan) if attacker is None else attacker
    rollout(env, policy, range(n), mission=False, on_step=count)
    return env, kinds, alarmed


def honest_table(episodes: int) -> list[str]:
    rows = [
        f"## False alarms: honest episodes ({episodes} per row, default defender)",
        "",
        "| plan | team_watch | tasks | episodes | with alarms | alarms by kind | "
        "deviations / ep | tasks served / ep |",
        "|---|---|---|---|---|---|---|---|",
    ]
    total = alarms = 0
    for name, base in shipped_plans().items():
        for label, tasks in task_variants(base).items():
            plan = with_tasks(base, tasks)
            for watch in (False, True):
                env = BatchedEnv(plan=plan, batch_size=episodes, compromised=None, team_watch=watch)
                env, kinds, alarmed = _episodes(env, episodes)
                served = (env.state.tasks.status == SERVED).sum() / episodes
                total += episodes
                alarms += int(alarmed.sum())
                rows.append(
                    f"| {name} | {'on' if watch else 'off'} | {label} | {episodes} | "
                    f"{int(alarmed.sum())} | {dict(kinds) or '-'} | "
                    f"{len(env.defender.decisions) / episodes:.2f} | {served:.2f} |"
                )
                print(rows[-1], flush=True)
    rows += ["", f"**{alarms} of {total} honest episodes raised an alarm.**", ""]
    return rows


def _attackers(plan: Plan) -> dict:
    oracle = OracleAttacker(plan)

    def oracle_only(env):
        return oracle

    def deviation(bold: bool):
        def make(env):
            dev = DeviationAttacker(env, bold=bold)

            def act(obs):
                a = dev()
                static = np.asarray(oracle(obs), dtype=np.float64)
                idle = a[:, 2] <= 0
                a[idle] = static[idle]
                return a

            return act

        return make

    def bold(env):
        return BoldAttacker(plan)

    return {
        "oracle": oracle_only,
        "deviation": deviation(False),
        "deviation, bold while away": deviation(True),
        "bold": bold,
    }


def attack_targets(worlds: int) -> dict[str, Plan]:
    secured = PLANS / "thesis_6_6_admm.json"
    out = {}
    if secured.exists():
        out["thesis_6_6_admm"] = load_plan(secured)
    else:
        out["thesis_6_6_admm_unsecured (no secured plan shipped)"] = load_plan(
            PLANS / "thesis_6_6_admm_unsecured.json"
        )
    flow = load_plan(PLANS / "thesis_5_7_flow.json")
    out["thesis_5_7_flow + poisson 1"] = with_tasks(
        flow, {"kind": "poisson", "rate": 1.0, "radius": 0.3, "lifetime": 6}
    )
    for s in range(worlds):
        if s % 2 == 0:
            out[f"random_world({s // 2})"] = random_world(s // 2)
        else:
            out[f"departure_probe_world({s // 2})"] = departure_probe_world(s // 2)
    return out


def attack_table(episodes: int, worlds: int) -> list[str]:
    rows = [
        f"## Security under deviations ({episodes} episodes per row; compromised robot drawn "
        "per episode from the scenario's attackable robots)",
        "",
        "| plan | audit | attacker | undetected | intrusions | detected | deviations / ep | "
        "tasks served / ep (track) |",
        "|---|---|---|---|---|---|---|---|",
    ]
    worst = 0
    for name, plan in attack_targets(worlds).items():
        secure = audit(plan).secure
        env = BatchedEnv(plan=plan, batch_size=episodes, defender="track", compromised=None)
        env, _, _ = _episodes(env, episodes)
        track = (env.state.tasks.status == SERVED).sum() / episodes
        for label, make in _attackers(plan).items():
            env = BatchedEnv(plan=plan, batch_size=episodes)
            env, _, alarmed = _episodes(env, episodes, make(env))
            st = env.state
            und = int(env.core.undetected_intrusion(st).sum())
            intr = int((st.first_intrusion >= 0).any(axis=1).sum())
            served = (st.tasks.status == SERVED).sum() / episodes
            if secure:
                worst = max(worst, und)
            rows.append(
                f"| {name} | {'secure' if secure else 'NOT secure'} | {label} | {und} | {intr} | "
                f"{int((alarmed & ((st.first_intrusion >= 0).any(axis=1))).sum())} | "
                f"{len(env.defender.decisions) / episodes:.2f} | {served:.2f} ({track:.2f}) |"
            )
            print(rows[-1], flush=True)
    rows += ["", f"**Most undetected intrusions on a secure plan in one row: {worst}.**", ""]
    return rows


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--out", default="runs/runtime", help="output folder")
    ap.add_argument("--honest", type=int, default=160, help="honest episodes per row")
    ap.add_argument("--episodes", type=int, default=1000, help="attacked episodes per row")
    ap.add_argument("--worlds", type=int, default=20, help="generated worlds attacked")
    ap.add_argument("--skip-honest", action="store_true", help="only the attack table")
    args = ap.parse_args(argv)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    rows = [] if args.skip_honest else honest_table(args.honest)
    rows += attack_table(args.episodes, args.worlds)
    rows.append(f"Wall time: {time.perf_counter() - t0:.0f} s.")
    atomic_write_text(out / "table.md", "\n".join(rows) + "\n")
    print(f"wrote {out / 'table.md'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
