"""Thesis Sec. 6.6 and the security check under deviations (Ch. 6).

    python -m baselines.defenders.experiments [--out runs/defenders] [--episodes 1000]

1. **Sec. 6.6** on ``thesis_6_6`` with the shipped secured plan
   ``configs/plans/thesis_6_6_admm.json`` (0 vulnerable windows): one episode with the default
   defender (:class:`~secenv.defenders.policy.AssignmentDefender`). Writes a table of the
   four tasks (eligible steps, assignment, regroup, service), snapshots like Figs. 6-3 to 6-5
   (``t = 12``, ``t = 17``, final) and the latest certified regroup step per departure step of
   team 1's spare robots (:class:`secenv.runtime.DeviationTable`) next to the team-level table
   of eq. (6.2), which leaves out the window from the last check to the departure.
2. **Security under deviations**: the shipped *secured* ``thesis_4_5_1`` plan with team 1 made
   of three robots and Poisson online tasks (:func:`with_spares`). For every robot as the
   compromised one, ``--episodes`` episodes against the audit's oracle combined with the
   deviation attacker (:mod:`baselines.attackers.deviation`), as many without attack, and for
   team 1's robots a bold variant that attacks every deviation. Reports undetected intrusions,
   attacks tried, intrusions, alarms, deviations and tasks served.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np

from baselines.attackers import HonestAttacker, OracleAttacker
from baselines.attackers.deviation import DeviationAttacker
from secenv.defenders.eligibility import eligibility
from secenv.env import BatchedEnv, StepOutput
from secenv.evaluate.rollout import rollout
from secenv.outputs import atomic_write_text, save_figure
from secenv.plan import Plan, load_plan
from secenv.runtime import DeviationTable
from secenv.scenario import CONFIG_DIR, Scenario
from secenv.security import audit, regroup_table
from secenv.sim.tasks import ACTIVE, EXPIRED, SERVED
from secenv.viz.plotting import TEAM_COLORS, draw_scenario

PLAN_6_6 = CONFIG_DIR / "plans" / "thesis_6_6_admm.json"
SECURED = CONFIG_DIR / "plans" / "thesis_4_5_1_admm.json"
POISSON = {"kind": "poisson", "rate": 0.3, "radius": 0.3, "lifetime": 6}


def with_spares(plan: Plan, team: int, robots: int, tasks: dict) -> Plan:
    """The same trajectories and schedule with ``robots`` robots in ``team`` and online tasks.

    Every robot of the team gets the team's events; the first one stays the co-observer of the
    other teams (:meth:`Plan.from_simple`), so the others are the spare robots.
    """
    d = plan.scenario.to_dict()
    d["teams"][team - 1]["robots"] = robots
    d["tasks"] = tasks
    d["name"] = f"{d['name']}_team{team}x{robots}_tasks"
    sc = Scenario.from_dict(d)
    co = [{"teams": list(c.teams), "t": c.t} for c in sc.schedule]
    meta = {**plan.metadata, "derived": f"{plan.scenario.name}: team {team} of {robots} robots"}
    return Plan.from_simple(sc, plan.trajectories, co, metadata=meta).validate()


def run_episode(plan: Plan, seed: int = 0) -> tuple[BatchedEnv, np.ndarray, tuple]:
    """One honest episode with the default defender, through the evaluation's rollout
    (:func:`secenv.evaluate.rollout.rollout`): env, positions ``(T+1, N, 2)``, alarms
    ``(step, robot index)``."""
    env = BatchedEnv(plan=plan, batch_size=1)
    episode = rollout(env, HonestAttacker(plan), [seed], mission=False).examples[0]
    return env, episode.positions, episode.alarms


def snapshot(ax, plan: Plan, env: BatchedEnv, pos: np.ndarray, t: int) -> None:
    """The world at step ``t``: trajectories, paths so far, robots, tasks and deviations."""
    sc = plan.scenario
    draw_scenario(ax, sc.model_copy(update={"tasks": None}))
    for p in range(1, len(sc.teams) + 1):
        q = plan.trajectories[p - 1]
        ax.plot(q[:, 0], q[:, 1], "-", color=TEAM_COLORS[p - 1], lw=4, alpha=0.2)
    ids = env.robot_ids
    for i, rid in enumerate(ids):
        c = TEAM_COLORS[(plan.robot(rid).team - 1) % len(TEAM_COLORS)]
        ls = "-" if rid.endswith("_1") else "--"
        ax.plot(pos[: t + 1, i, 0], pos[: t + 1, i, 1], ls, color=c, lw=1.2)
        ax.plot(*pos[t, i], "o", color=c, ms=6, mec="k")
        ax.annotate(
            rid.removeprefix("robot_"),
            pos[t, i],
            xytext=(4, 4),
            textcoords="offset points",
            fontsize=7,
        )
    tasks = env.state.tasks
    for m in range(tasks.position.shape[1]):
        if tasks.appear[0, m] > t:
            continue
        served = tasks.served_at[0, m]
        state = "served" if 0 <= served <= t else ("expired" if tasks.expire[0, m] <= t else "open")
        color = {"served": "tab:green", "expired": "0.5", "open": "tab:purple"}[state]
        ax.plot(*tasks.position[0, m], "P", color=color, ms=10)
        ax.annotate(
            f"task {m + 1} ({state})",
            tasks.position[0, m],
            xytext=(5, -10),
            textcoords="offset points",
            fontsize=7,
            color=color,
        )
    for d in env.defender.decisions:
        if d.t <= t <= d.regroup:
            q = plan.trajectories[d.team - 1][d.regroup]
            ax.plot(*q, "s", mfc="none", mec="red", ms=9)
            ax.annotate(
                f"{d.robot.removeprefix('robot_')} regroup t={d.regroup}",
                q,
                xytext=(5, 5),
                textcoords="offset points",
                fontsize=7,
                color="red",
            )
    ax.set_title(f"t = {t}", fontsize=10)


def sec_6_6(out: Path) -> list[str]:
    plan = load_plan(PLAN_6_6)
    sc = plan.scenario
    env, pos, alarms = run_episode(plan)
    table = DeviationTable(plan)
    tasks = env.state.tasks
    rows = [
        f"Plan: {PLAN_6_6.name} ({len(audit(plan).vulnerable)} vulnerable windows); "
        f"one episode, alarms: {len(alarms)}.",
        "",
        "| task | appears | position | eligible at (team 1) | assigned | regroup | served |",
        "|---|---|---|---|---|---|---|",
    ]
    for m, item in enumerate(sc.tasks.items):
        life = item.lifetime or sc.horizon + 1
        steps = [
            t
            for t in range(item.t, min(item.t + life, sc.horizon + 1))
            if eligibility(plan, 1, t, item.position, item.radius, table).eligible
        ]
        dec = [d for d in env.defender.decisions if d.task == m]
        who = ", ".join(f"{d.robot} at t={d.t}" for d in dec) or "-"
        reg = ", ".join(f"t={d.regroup} with {d.verifier}" for d in dec) or "-"
        st = int(tasks.status[0, m])
        served = (
            f"by {env.robot_ids[tasks.served_by[0, m]]} at t={tasks.served_at[0, m]}"
            if st == SERVED
            else {EXPIRED: "expired", ACTIVE: "open at the end"}.get(st, "-")
        )
        rows.append(
            f"| {m + 1} | {item.t} | ({item.position[0]:g}, {item.position[1]:g}) | "
            f"{steps if steps else 'never'} | {who} | {reg} | {served} |"
        )
    for name, t in (("fig_6_3", 12), ("fig_6_4", 17), ("fig_6_5", sc.horizon)):
        fig, ax = plt.subplots(figsize=(6.5, 6.5))
        snapshot(ax, plan, env, pos, t)
        fig.tight_layout()
        save_figure(fig, out / f"{name}.png", dpi=110)
        plt.close(fig)
    fig, ax = plt.subplots(figsize=(5.5, 4))
    t = np.arange(sc.horizon + 1)
    eq62 = regroup_table(plan, 1)
    ax.step(t, np.where(eq62 >= 0, eq62, np.nan), where="mid", label="eq. (6.2), team 1", lw=3)
    ids = plan.robot_ids
    for rid in ("robot_1_2", "robot_1_3"):
        i, v = ids.index(rid), ids.index("robot_1_1")
        row = np.array([table.latest_regroup(i, v, int(k)) for k in t])
        ax.step(t, np.where(row >= 0, row, np.nan), where="mid", label=f"{rid}, certified")
    ax.plot(t, t, ":", color="0.5", label="t_r = t_d")
    ax.set_xlabel("departure step t_d")
    ax.set_ylabel("latest regroup step t_r")
    ax.legend(fontsize=8)
    ax.set_title("regroup steps of team 1 (verifier robot_1_1)", fontsize=10)
    fig.tight_layout()
    save_figure(fig, out / "regroup_table.png", dpi=110)
    plt.close(fig)
    return rows


def security(out: Path, episodes: int) -> list[str]:
    plan = with_spares(load_plan(SECURED), 1, 3, POISSON)
    rep = audit(plan)
    rows = [
        "",
        f"Security under deviations: {SECURED.name} with team 1 of three robots and Poisson "
        f"tasks (rate {POISSON['rate']}/step, lifetime {POISSON['lifetime']}); audit: "
        f"{len(rep.vulnerable)} vulnerable windows. {episodes} episodes per row.",
        "",
        "| compromised | undetected | attacks tried | intrusions | episodes with alarms | "
        "deviations | deviations of the compromised robot | tasks served / episode |",
        "|---|---|---|---|---|---|---|---|",
    ]
    oracle = OracleAttacker(plan)
    cases = [(rid, False) for rid in [None, *plan.robot_ids]]
    cases += [(rid, True) for rid in plan.robot_ids if plan.robot(rid).team == 1]
    for rid, bold in cases:
        env = BatchedEnv(plan=plan, batch_size=episodes, compromised=rid)
        dev = DeviationAttacker(env, bold=bold)
        alarmed = np.zeros(episodes, dtype=bool)
        tried = np.zeros(episodes, dtype=bool)  # asked to drive (also where the env ignores it)

        def act(obs: np.ndarray, dev: DeviationAttacker = dev, tried: np.ndarray = tried):
            a = dev()
            static = np.asarray(oracle(obs), dtype=np.float64)
            use_static = a[:, 2] <= 0
            a[use_static] = static[use_static]
            tried |= a[:, 2] > 0
            return a

        def count(out: StepOutput, alarmed: np.ndarray = alarmed) -> None:
            alarmed[[a.batch for a in out.alarms]] = True

        rollout(env, act, range(episodes), mission=False, on_step=count)
        decisions = env.defender.decisions
        mine = sum(d.robot == rid for d in decisions)
        served = (env.state.tasks.status == SERVED).sum() / episodes
        und = int(env.core.undetected_intrusion(env.state).sum())
        intruded = int((env.state.first_intrusion >= 0).any(axis=1).sum())
        who = f"{rid} (bold while away)" if bold else (rid or "none")
        rows.append(
            f"| {who} | {und} | {int(tried.sum())} | {intruded} | {int(alarmed.sum())} | "
            f"{len(decisions)} | {mine if rid else '-'} | {served:.2f} |"
        )
        print(rows[-1], flush=True)
    return rows


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--out", default="runs/defenders", help="output folder")
    ap.add_argument("--episodes", type=int, default=1000, help="episodes per security row")
    args = ap.parse_args(argv)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    rows = sec_6_6(out)
    print("\n".join(rows), flush=True)
    rows += security(out, args.episodes)
    atomic_write_text(out / "table.md", "\n".join(rows) + "\n")
    print(f"wrote {out}/table.md and figures")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
