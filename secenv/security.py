"""Security audit of a plan: vulnerable windows and the optimal attack for each (Sec. 4.1, 6.3).

Attacker's slack from the sensing radius
----------------------------------------
A verification event does not pin the robot to its planned position: a co-observer accepts it
anywhere within ``d_max`` of the *observer's* position, a camera within its range, the goal base
within ``goal_radius`` (the start is exact: the CE deployed the robot there). So between two
consecutive events of a robot, a compromised robot may start anywhere in the first verification
disk ``D1 = B(c1, r1)`` and end anywhere in the second, ``D2 = B(c2, r2)``. The radii are those
the monitor accepts, the nominal radius plus ``CHECK_TOL`` (:func:`secenv.plan.accepted`; the
start, exact, too), so a margin below the tolerance is a vulnerable window. A single-integrator
robot with speed at most ``v_max`` can visit a point ``p`` in between without being caught iff

    dist(p, D1) + dist(p, D2) <= v_max (t2 - t1)                                   (*)

(necessity: any path from ``D1`` through ``p`` into ``D2`` is at least that long; sufficiency:
drive straight from the point of ``D1`` nearest ``p`` to ``p``, then to the point of ``D2`` nearest
``p``, then wait). The thesis's ellipse, with foci at the robot's *planned* positions and
``2a = v_max (t2 - t1)``, is the special case ``r1 = r2 = 0`` and under-estimates the attacker:
a plan can look secure by it and still be attackable (``thesis_margin`` in the report shows it).

The audit, in three stages per window and forbidden polygon ``F``
---------------------------------------------------------------
1. **Window test** (closed form, batched): ``margin = min_{p in F} dist(p, D1) + dist(p, D2) -
   v_max (t2 - t1)`` in metres of path, exact (:func:`secenv.geometry.min_disk_distance_sum`).
   ``margin > 0`` proves the window safe. It treats the window alone, as if the attacker could
   stand anywhere in ``D1`` at ``t1``.
2. **Chain test** (exact, a small SOCP): the attacker must also have *got* to its point of
   ``D1`` and must *keep* passing every later check until the end. With the robot honest until
   ``attacker.from_time = t_c`` (so exactly on the plan then), the positions ``y_j`` at its checks
   after ``t_c`` satisfy ``y_j in D_j`` and ``|y_{j+1} - y_j| <= v_max (t_{j+1} - t_j)``, and the
   attacked window routes through ``p in F``. ``chain_margin`` is the minimum over all of that of
   ``|y_w - p| + |p - y_{w+1}| - v_max (t_{w+1} - t_w)``: ``<= 0`` iff an undetected intrusion
   exists for a robot that may change its velocity at any instant.
3. **Step realization**: robots in the environment hold one velocity per step. The audit looks
   for an attack whose intrusion point ``p`` is visited *at an integer step* ``k``
   (``|y_w - p| <= v_max (k - t_w)``, ``|p - y_{w+1}| <= v_max (t_{w+1} - k)``), with every
   constraint tightened by ``1e-6`` m so the path survives rounding. Then straight, uniformly
   timed moves between consecutive points give a per-step path that enters ``F``.

Status of a window: ``safe`` (stage 1 or 2 proves it), ``vulnerable`` (stage 3 found a per-step
attack), ``marginal`` (an attack exists in continuous time, but none with the intrusion at a
step: the attacker would have to cross ``F`` between two steps, and may or may not manage to),
or ``not attackable`` (the robot may not be compromised, or the window ends before ``t_c``).
A plan is secure when every window is safe or not attackable and the nominal plan itself never
enters a forbidden region. Obstacles are ignored (they only shrink what is reachable), so
"safe" is conservative in cluttered worlds.

Run-time changes
----------------
The audit proves the *planned* chains. The environment changes a chain at run time when a
robot deviates for an online task (a departure check is added, the events until the regroup
are removed, a regroup check is added). The security model of those changes and their
certifier, which applies stages 1-3 above to the *realized* chain, are in
:mod:`secenv.runtime` (``secenv.runtime.certify``, also ``secenv.certify``). The environment
applies only certified changes, so a plan this audit calls secure stays secure with online
tasks.

Where the code is
-----------------
The stages themselves (the attacker's chain, stage-1 margins, the chain program, the ranking of
attacks) are :mod:`secenv.chain`, shared with the certifier; this module builds the *planned*
chains, runs the stages on every window and reports.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from secenv.chain import (
    CHAIN_TOL,
    ROBUST,
    Attack,
    Chain,
    Status,
    best_attack,
    region_margins,
    window_status,
)
from secenv.geometry.ellipse import min_disk_distance_sum
from secenv.plan import Plan, VerificationEvent, accepted

__all__ = [
    "CHAIN_TOL",
    "ROBUST",
    "Attack",
    "AuditReport",
    "Status",
    "WindowAudit",
    "audit",
    "plan_intrusions",
    "region_margins",
    "regroup_table",
    "window_margins",
]

Array = NDArray[np.float64]


@dataclass(frozen=True)
class WindowAudit:
    """One window of one robot: its verification disks, margins, status and attack."""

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
    chain_margin: float | None
    region: str | None
    thesis_margin: float
    status: Status
    attack: Attack | None

    @property
    def attackable(self) -> bool:
        return self.status != "not attackable"

    @property
    def vulnerable(self) -> bool:
        """Not proven safe: a per-step attack exists (``vulnerable``) or may (``marginal``)."""
        return self.status in ("vulnerable", "marginal")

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
            "chain_margin": self.chain_margin,
            "region": self.region,
            "thesis_margin": self.thesis_margin,
            "status": self.status,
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
        """Human-readable table, one row per window (margins in metres of path)."""
        head = (
            f"{'robot':<12} {'#':>2} {'window':<26} {'budget':>7} {'margin':>8} {'chain':>8} "
            f"{'thesis':>8} {'region':<10} status"
        )
        rows = [head, "-" * len(head)]
        for w in self.windows:
            span = f"{w.first.kind}@{w.first.t}->{w.second.kind}@{w.second.t}"
            if w.t1 != w.first.t:
                span += f" (from {w.t1})"
            chain = "-" if w.chain_margin is None else f"{w.chain_margin:.3f}"
            rows.append(
                f"{w.robot:<12} {w.index:>2} {span:<26} {w.budget:>7.3f} {w.margin:>8.3f} "
                f"{chain:>8} {w.thesis_margin:>8.3f} {w.region or '-':<10} "
                f"{w.status.upper() if w.vulnerable else w.status}"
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
    """Stage 1 for a batch of windows against every forbidden region of the plan's scenario.

    Returns ``(margin, region_index, target)``: the smallest margin over regions, which region
    attains it (-1 without regions) and the minimizing point. ``margin = +inf`` without regions.
    """
    return region_margins(plan.scenario.forbidden_polygons(), c1, r1, c2, r2, budget)


def _planned_chain(plan: Plan, rid: str, t_c: int) -> tuple[Chain, int]:
    """Checks after the compromise, anchored at the exact planned position at ``t_c``.

    Returns the chain and the index of the first event that is after ``t_c``.
    """
    r = plan.robot(rid)
    first_after = next(i for i, e in enumerate(r.events) if e.t > t_c)
    times, centres, radii = [t_c], [plan.positions(rid)[t_c]], [0.0]
    for e in r.events[first_after:]:
        c, rad = plan.disk(rid, e)
        times.append(e.t)
        centres.append(c)
        radii.append(accepted(rad))
    return Chain(np.array(times), np.array(centres), np.array(radii)), first_after


def audit(plan: Plan) -> AuditReport:
    """Audit every window of every robot of ``plan`` (see the module docstring)."""
    sc = plan.scenario
    step = sc.step_length  # metres per step; all times here are in steps
    t_c = sc.attacker.from_time
    polys = sc.forbidden_polygons()
    rows: list[dict[str, Any]] = []
    for r in plan.robots:
        pos = plan.positions(r.id)
        for i, (e1, e2) in enumerate(zip(r.events[:-1], r.events[1:], strict=True)):
            (c1, r1), (c2, r2) = plan.disk(r.id, e1), plan.disk(r.id, e2)
            r1, r2 = accepted(r1), accepted(r2)  # what the monitor accepts
            t1 = e1.t
            if t1 <= t_c < e2.t:  # honest until t_c: exactly on the plan then
                c1, r1, t1 = pos[t_c], 0.0, t_c
            rows.append(
                dict(
                    robot=r.id,
                    index=i,
                    first=e1,
                    second=e2,
                    t1=t1,
                    t2=e2.t,
                    c1=c1,
                    r1=r1,
                    c2=c2,
                    r2=r2,
                    x1=pos[e1.t],
                    x2=pos[e2.t],
                    attackable=sc.attackable(r.id) and e2.t > t_c,
                )
            )
    if not rows:
        return AuditReport(sc.name, plan.digest(), [], plan_intrusions(plan))
    c1 = np.array([w["c1"] for w in rows])
    c2 = np.array([w["c2"] for w in rows])
    radii1 = np.array([w["r1"] for w in rows], dtype=np.float64)
    radii2 = np.array([w["r2"] for w in rows], dtype=np.float64)
    budget = step * np.array([w["t2"] - w["t1"] for w in rows], dtype=np.float64)
    # stage 1 per polygon; stages 2-3 run only where it cannot prove a window safe
    per_poly = np.array(
        [min_disk_distance_sum(poly.vertices, c1, radii1, c2, radii2)[0] - budget for poly in polys]
    ).reshape(len(polys), len(rows))
    margin = per_poly.min(axis=0, initial=np.inf)
    which = np.argmin(per_poly, axis=0) if polys else np.full(len(rows), -1)
    zeros = np.zeros(len(rows))
    x1 = np.array([w["x1"] for w in rows])
    x2 = np.array([w["x2"] for w in rows])
    spans = step * np.array([w["second"].t - w["first"].t for w in rows], dtype=np.float64)
    thesis, _, _ = window_margins(plan, x1, zeros, x2, zeros, spans)
    chains: dict[str, tuple[Chain, int]] = {}
    windows = []
    for k, w in enumerate(rows):
        region = polys[which[k]].name if which[k] >= 0 else None
        status: Status = "safe"
        chain_margin: float | None = None
        attack = None
        if not w["attackable"]:
            status = "not attackable"
        elif margin[k] <= 0.0:
            if w["robot"] not in chains:
                chains[w["robot"]] = _planned_chain(plan, w["robot"], t_c)
            chain, first_after = chains[w["robot"]]
            wc = max(w["index"] - first_after + 1, 0)  # window index within the chain
            chain_margin, attack, best_region = best_attack(chain, wc, polys, per_poly[:, k], step)
            if attack is not None:
                region = best_region
                status = window_status(attack)
        windows.append(
            WindowAudit(
                robot=w["robot"],
                index=w["index"],
                first=w["first"],
                second=w["second"],
                t1=w["t1"],
                t2=w["t2"],
                centre1=c1[k],
                radius1=float(radii1[k]),
                centre2=c2[k],
                radius2=float(radii2[k]),
                budget=float(budget[k]),
                margin=float(margin[k]),
                chain_margin=chain_margin,
                region=region,
                thesis_margin=float(thesis[k]),
                status=status,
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

    This is the thesis's team-level table, kept as a reference. It is **not** what the
    environment decides deviations by: it leaves out the window from the robot's last passed
    check to the departure, and it puts every robot on the team trajectory (wrong for the
    cross-trajectory robots of flow plans). Decisions use :mod:`secenv.runtime`
    (:class:`~secenv.runtime.DeviationTable`, :func:`~secenv.runtime.certify`).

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
    d = np.full(len(td), accepted(sc.d_max))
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
            np.array([accepted(sc.d_max)]),
            c2[None],
            np.array([accepted(r2)]),
            np.array([step * (nxt.t - t)]),
        )
        follow_ok[t] = m[0] > 0.0
    ok &= follow_ok[tr]
    table = np.full(T + 1, -1, dtype=np.int64)
    np.maximum.at(table, td[ok], tr[ok])
    return table
