"""Any-policy sweep (issue 30): robots driven by arbitrary policies through the robots' own view
raise no alarm and no intrusion, with no attacker, on every shipped plan and on generated
worlds with obstacles near the routes.

Robots are driven through :func:`secenv.robots_env` (every robot, or one robot with the rest
on the default defender). Policies:

* ``random``: uniform in ``[-1, 1]^2``;
* ``forbidden``: straight at the nearest point of the nearest forbidden region, full speed;
* ``obstacle``: straight at the nearest point of the nearest obstacle, full speed;
* ``away``: away from the own planned position, full speed;
* ``behind``: white-box: to the far side of the obstacle nearest the segment from the robot
  to its deadline target (where the straight-line barrier had no feasible command).

``--barrier euclidean`` swaps in the straight-line deadline barrier (the research switch
``DeadlineFilter(barrier="euclidean")``): the same sweep then raises alarms on
``thesis_6_6_admm``.

    .venv/bin/python benchmarks/any_policy.py --quick
    .venv/bin/python benchmarks/any_policy.py [--worlds 50] [--episodes 200] [--barrier ...]
        [--defender assign-escort] [--plans thesis_6_6_admm,...] [--first-world 0]

``--defender``: the robots not driven (``one``) use this registered defender, e.g.
``assign-escort`` (escort pairs in teams of two).
"""

from __future__ import annotations

import argparse
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

import secenv
from secenv.contracts import EscortRequest
from secenv.control.cbf import DeadlineFilter
from secenv.env import BatchedEnv
from secenv.plan import Plan, load_plan

ROOT = Path(__file__).resolve().parents[1]
PLANS = ROOT / "configs" / "plans"
POLICIES = ("random", "forbidden", "obstacle", "away", "behind")
MODES = ("all", "one")


@dataclass
class Row:
    plan: str
    mode: str
    policy: str
    episodes: int = 0
    alarm_episodes: int = 0
    alarms: int = 0
    intrusions: int = 0
    fallback_steps: int = 0
    #: escort pairs granted (defender ``assign-escort``: teams of two send both robots)
    escorts: int = 0

    def add(self, other: Row) -> None:
        for f in (
            "episodes",
            "alarm_episodes",
            "alarms",
            "intrusions",
            "fallback_steps",
            "escorts",
        ):
            setattr(self, f, getattr(self, f) + getattr(other, f))


def _toward(x: np.ndarray, p: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    d = p - x
    n = np.linalg.norm(d)
    if n < 1e-9:
        return rng.uniform(-1, 1, 2)
    return d / n


def policy_commands(
    name: str, env: BatchedEnv, driven: np.ndarray, rng: np.random.Generator
) -> np.ndarray:
    """Commands ``(B, N, 2)`` of the driven robots (``driven`` ``(B, N)``) under policy
    ``name``, NaN for the others (left to the defender). White-box: reads the env's state."""
    st, c = env.state, env.compiled
    b, n = driven.shape
    x = st.pos  # (B, N, 2)
    u = rng.uniform(-1, 1, (b, n, 2))  # random, and the fallback where a policy has no aim
    if name in ("forbidden", "obstacle"):
        polys = c.forbidden_set if name == "forbidden" else c.obstacle_set
        if polys.size:
            pts = polys.closest_points(x.reshape(-1, 2))  # (B N, P, 2)
            flat = x.reshape(-1, 1, 2)
            k = np.argmin(np.linalg.norm(pts - flat, axis=-1), axis=1)
            aim = pts[np.arange(len(pts)), k].reshape(b, n, 2)
            u = _unit(aim - x, u)
    elif name == "away":
        u = _unit(x - c.reference[:, st.t].transpose(1, 0, 2), u)
    elif name == "behind" and c.obstacles:  # without obstacles: random
        target, _, active = c.deadlines(st.t, st.regroup_at)
        for e, i in zip(*np.nonzero(driven & active), strict=True):
            u[e, i] = _behind(x[e, i], target[e, i], c, rng)
    elif name not in ("random", "behind"):
        raise ValueError(f"unknown policy {name!r}")
    return np.where(driven[..., None], u, np.nan)


def _unit(d: np.ndarray, fallback: np.ndarray) -> np.ndarray:
    norm = np.linalg.norm(d, axis=-1, keepdims=True)
    return np.where(norm > 1e-9, d / np.maximum(norm, 1e-12), fallback)


def _behind(x: np.ndarray, g: np.ndarray, c, rng: np.random.Generator) -> np.ndarray:
    """Toward the far side (from the deadline target ``g``) of the obstacle nearest the
    segment ``x -> g`` (where the straight-line barrier had no feasible command)."""
    s = np.linspace(0.0, 1.0, 9)[:, None]
    d = c.obstacle_set.distances(x + s * (g - x)).min(axis=0)  # (P,)
    o = c.obstacles[int(np.argmin(d))]
    centre = o.vertices.mean(axis=0)
    size = np.linalg.norm(o.vertices - centre, axis=1).max()
    hide = centre + _toward(g, centre, rng) * (size + 0.3)
    return _toward(x, hide, rng)


def run_cell(
    plan: Plan,
    label: str,
    mode: str,
    policy: str,
    episodes: int,
    barrier: str,
    seed: int,
    defender: str = "assign",
) -> Row:
    """``episodes`` episodes at once (one :class:`BatchedEnv`, the env :func:`secenv.robots_env`
    wraps, with no attacker driving): every robot driven (``all``) or one per episode, drawn
    (``one``), the rest on the defender (default: the default one)."""
    env = BatchedEnv(plan=plan, batch_size=episodes, defender=defender)
    if barrier != "rejoin":
        env.cbf_filter = DeadlineFilter(plan, barrier=barrier)
    rng = np.random.default_rng(seed)
    out = env.reset([seed * 100_003 + ep for ep in range(episodes)])
    n = env.n
    driven = np.ones((episodes, n), dtype=bool)
    if mode == "one":
        driven[:] = False
        driven[np.arange(episodes), rng.integers(n, size=episodes)] = True
    row = Row(label, mode, policy, episodes=episodes)
    alarms = np.zeros(episodes, dtype=np.int64)
    intruded = np.zeros((episodes, n), dtype=bool)
    while not out.done.all():
        out = env.step(policy_commands(policy, env, driven, rng), None)
        for a in out.alarms:
            alarms[a.batch] += 1
        intruded |= out.intruded
        row.fallback_steps += int(out.cbf_infeasible.sum())
    row.alarms = int(alarms.sum())
    row.alarm_episodes = int((alarms > 0).sum())
    row.intrusions = int(intruded.sum())
    decisions = getattr(env.defender, "decisions", [])
    row.escorts = sum(1 for d in decisions if isinstance(d.request, EscortRequest))
    return row


def shipped_plans() -> list[tuple[str, Plan]]:
    """Every shipped plan the robots view takes."""
    out = []
    for path in sorted(PLANS.glob("*")):
        try:
            plan = load_plan(path)
            secenv.robots_env(plan=plan).close()
        except Exception as e:  # reported, then skipped
            print(f"skipped {path.name}: {type(e).__name__}: {e}", file=sys.stderr)
            continue
        out.append((path.stem + ("" if secure(plan) else " (not secure)"), plan))
    return out


def secure(plan: Plan) -> bool:
    """The audit finds no vulnerable window of any robot (the region promise applies)."""
    from secenv.security import audit

    report = audit(plan)
    return not report.vulnerable and not report.plan_intrusions


def generated_worlds(n: int, near: float = 0.5, first_seed: int = 0) -> list[tuple[str, Plan]]:
    """``n`` generated worlds (``random_world(seed, obstacles=6)``) whose obstacles come within
    ``near`` metres of some planned position."""
    from secenv.sim.compiled import compile_plan
    from secenv.worlds import random_world

    out, seed = [], first_seed
    while len(out) < n:
        plan = random_world(seed, obstacles=6)
        c = compile_plan(plan)
        if c.obstacles and c.obstacle_set.distances(c.reference.reshape(-1, 2)).min() <= near:
            out.append((f"world_{seed}", plan))  # generated plans are secured
        seed += 1
    return out


def sweep(
    plans: list[tuple[str, Plan]],
    episodes: int,
    barrier: str,
    policies=POLICIES,
    modes=MODES,
    progress: Callable[[Row], None] | None = None,
    defender: str = "assign",
) -> list[Row]:
    rows = []
    for k, (label, plan) in enumerate(plans):
        for mode in modes:
            for j, policy in enumerate(policies):
                row = run_cell(
                    plan, label, mode, policy, episodes, barrier, 1000 * k + 10 * j, defender
                )
                rows.append(row)
                if progress:
                    progress(row)
    return rows


def print_table(rows: list[Row], title: str) -> None:
    print(f"\n{title}")
    head = f"{'plan':<42} {'mode':<4} {'policy':<9} {'episodes':>8} {'alarm eps':>9} "
    print(head + f"{'alarms':>7} {'intrusions':>10} {'fallback':>9} {'escorts':>8}")
    for r in rows:
        print(
            f"{r.plan:<42} {r.mode:<4} {r.policy:<9} {r.episodes:>8} {r.alarm_episodes:>9} "
            f"{r.alarms:>7} {r.intrusions:>10} {r.fallback_steps:>9} {r.escorts:>8}"
        )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="a test-sized run")
    ap.add_argument("--worlds", type=int, default=50)
    ap.add_argument("--episodes", type=int, default=200)
    ap.add_argument("--barrier", choices=("rejoin", "euclidean"), default="rejoin")
    ap.add_argument("--no-shipped", action="store_true", help="generated worlds only")
    ap.add_argument("--no-worlds", action="store_true", help="shipped plans only")
    ap.add_argument("--defender", default="assign", help="the robots not driven (a registry name)")
    ap.add_argument("--plans", default="", help="only these shipped plans (comma-separated stems)")
    ap.add_argument("--first-world", type=int, default=0, help="the first generated seed tried")
    args = ap.parse_args()
    worlds, episodes = (3, 10) if args.quick else (args.worlds, args.episodes)
    t0 = time.perf_counter()
    total = Row("TOTAL, secure plans", "", "")
    other = Row("TOTAL, plans the audit calls not secure", "", "")
    if not args.no_shipped:
        chosen = shipped_plans()
        if args.plans:
            keep = args.plans.split(",")
            chosen = [(k, p) for k, p in chosen if k.split(" ")[0] in keep]
        rows = sweep(chosen, episodes, args.barrier, defender=args.defender)
        print_table(rows, f"shipped plans, barrier {args.barrier}, {episodes} episodes per cell")
        for r in rows:
            (other if r.plan.endswith("(not secure)") else total).add(r)
    if not args.no_worlds and worlds:
        plans = generated_worlds(worlds, first_seed=args.first_world)
        rows = sweep(plans, episodes, args.barrier, defender=args.defender)
        agg = {}
        for r in rows:
            key = (r.mode, r.policy)
            agg.setdefault(key, Row(f"{len(plans)} generated worlds", *key)).add(r)
            total.add(r)
        print_table(
            list(agg.values()),
            f"generated worlds (random_world(seed, obstacles=6), an obstacle within 0.5 m of "
            f"the plan; seeds {plans[0][0][6:]}..{plans[-1][0][6:]}), barrier {args.barrier}, "
            f"{episodes} episodes per world and cell",
        )
        bad = [r for r in rows if r.alarms or r.intrusions]
        if bad:
            print_table(bad, "generated worlds with alarms or intrusions")
    print_table([total, other], f"totals ({time.perf_counter() - t0:.0f} s)")


if __name__ == "__main__":
    main()
