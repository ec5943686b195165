"""Security audit of a plan: vulnerable windows and the optimal attack for each (Sec. 4.1, 6.3).

Attacker's slack from the sensing radius
----------------------------------------
A verification event does not pin the robot to its planned position: a co-observer accepts it
anywhere within ``d_max`` of the *observer's* position, a camera within its range, the goal base
within ``goal_radius``. So between two consecutive events of a robot, a compromised robot may
start anywhere in the first verification disk ``D1 = B(c1, r1)`` and end anywhere in the second,
``D2 = B(c2, r2)``. A single-integrator robot with speed at most ``v_max`` can then visit a point
``p`` without being caught iff

    dist(p, D1) + dist(p, D2) <= v_max (t2 - t1)                                   (*)

(necessity: any path from ``D1`` through ``p`` into ``D2`` is at least that long; sufficiency:
drive straight from the point of ``D1`` nearest ``p`` to ``p``, then to the point of ``D2`` nearest
``p``, then wait). The thesis's ellipse, with foci at the robot's *planned* positions and
``2a = v_max (t2 - t1)``, is the special case ``r1 = r2 = 0`` and under-estimates the attacker:
a plan can look secure by it and still be attackable. (*) is the exact condition for one window
in free space, and this is what :func:`audit` tests, exactly, against every forbidden polygon
(:func:`secenv.geometry.min_disk_distance_sum`). The window's ``margin`` is
``min_{p in F} dist(p, D1) + dist(p, D2) - v_max (t2 - t1)`` in metres of path: ``<= 0`` means
the window is vulnerable (forbidden regions are closed: touching the boundary is an intrusion).

Scope of the exactness (documented, conservative): each window is treated on its own, as if the
attacker could stand anywhere in ``D1`` at ``t1``; obstacles are ignored (they only shrink what is
reachable); motion is continuous in time. Each simplification can only enlarge the attacker's
reach, so a plan the audit calls secure is secure. Compromise time: the robot is honest before
``attacker.from_time``, so a window straddling it starts from the exact planned position then.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from secenv.geometry.ellipse import min_disk_distance_sum
from secenv.plan import Plan, VerificationEvent

Array = NDArray[np.float64]


@dataclass(frozen=True)
class Attack:
    """An undetected path through a forbidden region, as a time-stamped polyline.

    ``times[0] = t1`` (inside the first verification disk), then the forbidden ``target``, then
    the second disk, waiting there until ``times[-1] = t2``. Speed never exceeds ``v_max``.
    """

    region: str
    target: Array
    times: Array
    points: Array

    def position(self, t: float | Array) -> Array:
        """Position on the path at time(s) ``t`` (in steps)."""
        t = np.asarray(t, dtype=np.float64)
        x = np.interp(t, self.times, self.points[:, 0])
        y = np.interp(t, self.times, self.points[:, 1])
        return np.stack([x, y], axis=-1)

    def to_dict(self) -> dict[str, Any]:
        return {
            "region": self.region,
            "target": self.target.tolist(),
            "times": self.times.tolist(),
            "points": self.points.tolist(),
        }


@dataclass(frozen=True)
class WindowAudit:
    """One window of one robot: its verification disks, margin and, if vulnerable, the attack."""

    robot: str
    index: int
    first: VerificationEvent
    second: VerificationEvent
    t1: int
    t2: int
    centre1: Array
    radius1: float
    centre2: Array
    radius2: float
    budget: float
    margin: float
    region: str | None
    thesis_margin: float
    attackable: bool
    attack: Attack | None

    @property
    def vulnerable(self) -> bool:
        return self.attack is not None

    def to_dict(self) -> dict[str, Any]:
        return {
            "robot": self.robot,
            "index": self.index,
            "first": self.first.to_dict(),
            "second": self.second.to_dict(),
            "t1": self.t1,
            "t2": self.t2,
            "disk1": [self.centre1.tolist(), self.radius1],
            "disk2": [self.centre2.tolist(), self.radius2],
            "budget": self.budget,
            "margin": self.margin,
            "region": self.region,
            "thesis_margin": self.thesis_margin,
            "attackable": self.attackable,
            "vulnerable": self.vulnerable,
            "attack": None if self.attack is None else self.attack.to_dict(),
        }


@dataclass
class AuditReport:
    """Every window of every robot, plus intrusions the nominal plan itself makes."""

    scenario: str
    plan_digest: str
    windows: list[WindowAudit]
    plan_intrusions: list[str] = field(default_factory=list)

    @property
    def vulnerable(self) -> list[WindowAudit]:
        return [w for w in self.windows if w.vulnerable]

    @property
    def secure(self) -> bool:
        return not self.vulnerable and not self.plan_intrusions

    def table(self) -> str:
        """Human-readable table, one row per window."""
        head = (
            f"{'robot':<12} {'#':>2} {'window':<26} {'budget':>7} {'margin':>8} {'thesis':>8} "
            f"{'region':<10} status"
        )
        rows = [head, "-" * len(head)]
        for w in self.windows:
            span = f"{w.first.kind}@{w.first.t}->{w.second.kind}@{w.second.t}"
            if w.t1 != w.first.t:
                span += f" (from {w.t1})"
            status = (
                "VULNERABLE" if w.vulnerable else ("ok" if w.attackable else "ok (not attackable)")
            )
            rows.append(
                f"{w.robot:<12} {w.index:>2} {span:<26} {w.budget:>7.3f} {w.margin:>8.3f} "
                f"{w.thesis_margin:>8.3f} {w.region or '-':<10} {status}"
            )
        rows.append("-" * len(head))
        rows.extend(f"plan intrusion: {s}" for s in self.plan_intrusions)
        n = len(self.vulnerable)
        rows.append(
            f"{len(self.windows)} windows, {n} vulnerable: plan is "
            + ("SECURE" if self.secure else "NOT SECURE")
        )
        return "\n".join(rows)

    def to_dict(self) -> dict[str, Any]:
        return {
            "scenario": self.scenario,
            "plan_digest": self.plan_digest,
            "secure": self.secure,
            "plan_intrusions": self.plan_intrusions,
            "windows": [w.to_dict() for w in self.windows],
        }


def window_margins(
    plan: Plan, c1: Array, r1: Array, c2: Array, r2: Array, budget: Array
) -> tuple[Array, NDArray[np.int64], Array]:
    """Margin of a batch of windows against every forbidden region of the plan's scenario.

    Returns ``(margin, region_index, target)``: the smallest margin over regions, which region
    attains it (-1 without regions) and the minimizing point. ``margin = +inf`` without regions.
    """
    n = len(budget)
    best = np.full(n, np.inf)
    which = np.full(n, -1, dtype=np.int64)
    target = np.full((n, 2), np.nan)
    for k, poly in enumerate(plan.scenario.forbidden_polygons()):
        g, p = min_disk_distance_sum(poly.vertices, c1, r1, c2, r2)
        m = g - budget
        better = m < best
        best = np.where(better, m, best)
        which = np.where(better, k, which)
        target = np.where(better[:, None], p, target)
    return best, which, target


def _attack_path(
    region: str,
    target: Array,
    c1: Array,
    r1: float,
    c2: Array,
    r2: float,
    t1: float,
    t2: float,
    step: float,
) -> Attack:
    def nearest(c: Array, r: float) -> Array:
        d = float(np.linalg.norm(target - c))
        return target.copy() if d <= r else c + (target - c) * (r / d)

    d1, d2 = nearest(c1, r1), nearest(c2, r2)
    ta = t1 + float(np.linalg.norm(target - d1)) / step
    tb = ta + float(np.linalg.norm(d2 - target)) / step
    tb = min(tb, t2)  # rounding: the margin test guarantees tb <= t2 up to float error
    ta = min(ta, tb)
    return Attack(
        region,
        target.copy(),
        np.array([t1, ta, tb, t2], dtype=np.float64),
        np.stack([d1, target, d2, d2]),
    )


def audit(plan: Plan) -> AuditReport:
    """Audit every window of every robot of ``plan`` (see the module docstring)."""
    sc = plan.scenario
    step = sc.step_length  # metres per step; all times here are in steps
    t_c = sc.attacker.from_time
    rows: list[dict[str, Any]] = []
    for r in plan.robots:
        pos = plan.positions(r.id)
        for i, (e1, e2) in enumerate(zip(r.events[:-1], r.events[1:], strict=True)):
            c1, r1 = plan.disk(r.id, e1)
            c2, r2 = plan.disk(r.id, e2)
            t1 = e1.t
            if t1 <= t_c < e2.t:  # honest until t_c: exactly on the plan then
                c1, r1, t1 = pos[t_c], 0.0, t_c
            rows.append(
                {
                    "robot": r.id,
                    "index": i,
                    "first": e1,
                    "second": e2,
                    "t1": t1,
                    "t2": e2.t,
                    "c1": c1,
                    "r1": r1,
                    "c2": c2,
                    "r2": r2,
                    "x1": pos[e1.t],
                    "x2": pos[e2.t],
                    "attackable": sc.attackable(r.id) and e2.t > t_c,
                }
            )
    windows: list[WindowAudit] = []
    if rows:
        c1 = np.array([w["c1"] for w in rows])
        c2 = np.array([w["c2"] for w in rows])
        r1 = np.array([w["r1"] for w in rows])
        r2 = np.array([w["r2"] for w in rows])
        budget = step * np.array([w["t2"] - w["t1"] for w in rows], dtype=np.float64)
        thesis_budget = step * np.array(
            [w["second"].t - w["first"].t for w in rows], dtype=np.float64
        )
        margin, which, target = window_margins(plan, c1, r1, c2, r2, budget)
        x1 = np.array([w["x1"] for w in rows])
        x2 = np.array([w["x2"] for w in rows])
        zeros = np.zeros(len(rows))
        thesis, _, _ = window_margins(plan, x1, zeros, x2, zeros, thesis_budget)
        names = [p.name for p in sc.forbidden_polygons()]
        for k, w in enumerate(rows):
            region = names[which[k]] if which[k] >= 0 else None
            attack = None
            if w["attackable"] and margin[k] <= 0.0:
                attack = _attack_path(
                    region,
                    target[k],
                    c1[k],
                    r1[k],
                    c2[k],
                    r2[k],
                    float(w["t1"]),
                    float(w["t2"]),
                    step,
                )
            windows.append(
                WindowAudit(
                    robot=w["robot"],
                    index=w["index"],
                    first=w["first"],
                    second=w["second"],
                    t1=w["t1"],
                    t2=w["t2"],
                    centre1=c1[k],
                    radius1=float(r1[k]),
                    centre2=c2[k],
                    radius2=float(r2[k]),
                    budget=float(budget[k]),
                    margin=float(margin[k]),
                    region=region,
                    thesis_margin=float(thesis[k]),
                    attackable=w["attackable"],
                    attack=attack,
                )
            )
    return AuditReport(sc.name, plan.digest(), windows, plan_intrusions(plan))


def plan_intrusions(plan: Plan) -> list[str]:
    """Steps where the nominal plan itself sweeps through a forbidden region."""
    out = []
    for rid in plan.robot_ids:
        path = plan.positions(rid)
        for poly in plan.scenario.forbidden_polygons():
            hit, _ = poly.segment_hits(path[:-1], path[1:])
            if np.any(hit):
                k = int(np.flatnonzero(hit)[0])
                out.append(
                    f"{rid} enters {poly.name!r} in step {k}->{k + 1} "
                    f"({int(hit.sum())} steps in all)"
                )
    return out


def regroup_table(plan: Plan, team: int) -> NDArray[np.int64]:
    """Latest safe regroup step for every departure step of a team (Sec. 6.3, eq. 6.2).

    ``table[t_d]`` is the largest ``t_r > t_d`` such that a robot leaving the reference at
    ``t_d`` and checked by its team-mates at ``t_r`` cannot have reached a forbidden region in
    between, or ``-1`` when no such step exists. Both checks accept the robot within ``d_max``
    of the reference (the slack of (*)), and the window from the regroup to the team's next
    verification event after ``t_r`` must be safe too (the robot rejoins the team's chain with
    the regroup disk, not the disk of the team's previous event).
    """
    sc = plan.scenario
    if not 1 <= team <= len(sc.teams):
        raise ValueError(f"team {team} does not exist (teams are 1..{len(sc.teams)})")
    T = sc.horizon
    q = plan.trajectories[team - 1]
    ref = next((r for r in plan.robots if r.team == team and r.route is None), None)
    if ref is None:
        raise ValueError(f"team {team} has no robot that follows its reference trajectory")
    step = sc.step_length
    td, tr = np.triu_indices(T + 1, k=1)
    d = np.full(len(td), sc.d_max)
    margin, _, _ = window_margins(plan, q[td], d, q[tr], d, step * (tr - td))
    ok = margin > 0.0
    # follow-on window: regroup disk at t_r -> the team's next event after t_r
    follow_ok = np.ones(T + 1, dtype=bool)
    for t in range(1, T + 1):
        nxt = next((e for e in ref.events if e.t > t), None)
        if nxt is None:
            continue
        c2, r2 = plan.disk(ref.id, nxt)
        m, _, _ = window_margins(
            plan,
            q[t][None],
            np.array([sc.d_max]),
            c2[None],
            np.array([r2]),
            np.array([step * (nxt.t - t)]),
        )
        follow_ok[t] = m[0] > 0.0
    ok &= follow_ok[tr]
    table = np.full(T + 1, -1, dtype=np.int64)
    np.maximum.at(table, td[ok], tr[ok])
    return table
