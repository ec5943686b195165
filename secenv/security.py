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
:mod:`secenv.runtime`; :func:`certify` is re-exported here. The environment applies only
certified changes, so a plan this audit calls secure stays secure with online tasks.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, Literal

import numpy as np
from numpy.typing import NDArray

from secenv.geometry.ellipse import min_disk_distance_sum
from secenv.geometry.polygon import ConvexPolygon, halfspaces
from secenv.plan import Plan, VerificationEvent, accepted

if TYPE_CHECKING:
    import cvxpy as cp  # imported where the exact attack search runs (0.5 s)

Array = NDArray[np.float64]
Status = Literal["safe", "vulnerable", "marginal", "not attackable"]

#: Chain margins at or below this (metres) count as reachable (solver accuracy is ~1e-8).
CHAIN_TOL = 1e-7
#: Every constraint of a realized per-step attack is tightened by this much (metres).
ROBUST = 1e-6


@dataclass(frozen=True)
class Attack:
    """An undetected route through a forbidden region, as a time-stamped polyline.

    The route runs from the compromise (or the first check after it) to the robot's last check,
    through every verification disk on time, and visits ``target`` (inside ``region``) at
    ``intrusion_time``. Between consecutive points the robot drives straight at constant speed,
    never faster than ``v_max``. ``realizable``: the intrusion happens at an integer step, so
    :meth:`steps` is a per-step path that really enters the region.
    """

    region: str
    target: Array
    intrusion_time: float
    times: Array
    points: Array
    realizable: bool

    def position(self, t: float | Array) -> Array:
        """Position on the route at time(s) ``t`` (in steps)."""
        t = np.asarray(t, dtype=np.float64)
        x = np.interp(t, self.times, self.points[:, 0])
        y = np.interp(t, self.times, self.points[:, 1])
        return np.stack([x, y], axis=-1)

    def steps(self) -> tuple[NDArray[np.int64], Array]:
        """Integer steps from the first to the last point and the positions at them."""
        ts = np.arange(math.ceil(self.times[0]), math.floor(self.times[-1]) + 1)
        return ts, self.position(ts)

    def to_dict(self) -> dict[str, Any]:
        return {
            "region": self.region,
            "target": self.target.tolist(),
            "intrusion_time": self.intrusion_time,
            "times": self.times.tolist(),
            "points": self.points.tolist(),
            "realizable": self.realizable,
        }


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


def region_margins(
    regions: list[ConvexPolygon], c1: Array, r1: Array, c2: Array, r2: Array, budget: Array
) -> tuple[Array, NDArray[np.int64], Array]:
    """:func:`window_margins` against an explicit list of forbidden polygons."""
    n = len(budget)
    best = np.full(n, np.inf)
    which = np.full(n, -1, dtype=np.int64)
    target = np.full((n, 2), np.nan)
    for k, poly in enumerate(regions):
        g, p = min_disk_distance_sum(poly.vertices, c1, r1, c2, r2)
        m = g - budget
        better = m < best
        best = np.where(better, m, best)
        which = np.where(better, k, which)
        target = np.where(better[:, None], p, target)
    return best, which, target


@dataclass(frozen=True)
class _Chain:
    """The checks a compromised robot must pass: times, disk centres and radii (from t_c)."""

    times: NDArray[np.int64]
    centres: Array
    radii: Array


def _chain(plan: Plan, rid: str, t_c: int) -> tuple[_Chain, int]:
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
    return _Chain(np.array(times), np.array(centres), np.array(radii)), first_after


def _chain_program(
    chain: _Chain, w: int, poly: ConvexPolygon, step: float, seg: tuple[int, float] | None
) -> tuple[cp.Problem, cp.Variable, cp.Variable]:
    """Stage 2 (``seg=None``) or stage 3 (``seg=(k, lam)``) for window ``w`` and polygon ``F``.

    Stage 2 minimizes the detour through a point of ``F`` (variables: chain points ``y`` and the
    point ``p``). Stage 3 asks for the positions ``p[0], p[1]`` at steps ``k, k+1`` of the window
    such that the point at fraction ``lam`` of the step's segment lies in ``F``, every bound
    tightened by :data:`ROBUST`.
    """
    import cvxpy as cp

    m = len(chain.times)
    a, b = halfspaces(poly.vertices)
    y = cp.Variable((m, 2))
    shrink = 0.0 if seg is None else ROBUST

    def within(x: cp.Expression, bound: float) -> cp.Constraint:
        # a zero bound is an equality: conic solvers handle ``norm <= 0`` poorly
        return cp.norm(x) <= bound - shrink if bound - shrink > 0 else x == 0

    cons = [within(y[j] - chain.centres[j], float(chain.radii[j])) for j in range(m)]
    cons += [
        within(y[j + 1] - y[j], step * float(chain.times[j + 1] - chain.times[j]))
        for j in range(m - 1)
        if j != w
    ]
    t_w, t_n = float(chain.times[w]), float(chain.times[w + 1])
    if seg is None:
        p = cp.Variable(2)
        cons.append(a @ p <= b)
        detour = cp.norm(y[w] - p) + cp.norm(p - y[w + 1]) - step * (t_n - t_w)
        return cp.Problem(cp.Minimize(detour), cons), y, p
    k, lam = seg
    p = cp.Variable((2, 2))
    cons.append(a @ ((1 - lam) * p[0] + lam * p[1]) <= b - shrink)
    cons.append(within(p[0] - y[w], step * (k - t_w)))
    cons.append(within(p[1] - p[0], step))
    cons.append(within(y[w + 1] - p[1], step * (t_n - k - 1)))
    return cp.Problem(cp.Minimize(0), cons), y, p


def _solve(prob: cp.Problem) -> bool:
    """Solve with Clarabel; inaccurate solutions are accepted here and verified by the caller."""
    import cvxpy as cp

    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", UserWarning)  # "solution may be inaccurate"
            prob.solve(solver=cp.CLARABEL)
    except cp.error.SolverError:
        return False
    return prob.status in (cp.OPTIMAL, cp.OPTIMAL_INACCURATE)


def _route(
    chain: _Chain, w: int, y: Array, times_in: list[float], pts_in: Array
) -> tuple[Array, Array]:
    """The chain's points with extra points inserted inside window ``w``."""
    times = np.concatenate([chain.times[: w + 1], times_in, chain.times[w + 1 :]]).astype(float)
    points = np.concatenate([y[: w + 1], pts_in, y[w + 1 :]])
    return times, points


def _route_ok(
    chain: _Chain, times: Array, points: Array, poly: ConvexPolygon, step: float, target: Array
) -> bool:
    """Independent check of a realized route: disks on time, speed limit, target in ``F``."""
    at = np.stack([np.interp(chain.times, times, points[:, i]) for i in (0, 1)], axis=1)
    in_disks = np.all(np.linalg.norm(at - chain.centres, axis=1) <= chain.radii + 1e-9)
    seg = np.linalg.norm(np.diff(points, axis=0), axis=1)
    fast = np.all(seg <= step * np.diff(times) + 1e-9)
    return bool(in_disks and fast and poly.contains(target, tol=0.0))


#: Fractions of a step tried for an intrusion between two steps (stage 3): sixteenths, coarse
#: to fine. A region thinner than 1/16 of a step, crossed mid-step, can stay "marginal".
_LAMBDAS = tuple(i / n for n in (2, 4, 8, 16) for i in range(1, n, 2))


def _chain_attack(
    chain: _Chain, w: int, poly: ConvexPolygon, step: float
) -> tuple[float, Attack | None]:
    """Stages 2 and 3 for one window ``w`` of a chain and one polygon."""
    prob, y, p = _chain_program(chain, w, poly, step, None)
    if not _solve(prob):  # no consistent route at all (the plan itself is not followable)
        return math.inf, None
    chain_margin = float(prob.value)
    if chain_margin > CHAIN_TOL:
        return chain_margin, None
    y_c, p_c = np.array(y.value), np.array(p.value)
    t_w, t_n = int(chain.times[w]), int(chain.times[w + 1])
    tau = t_w + float(np.linalg.norm(p_c - y_c[w])) / step
    # steps k (segment k -> k+1) nearest the continuous intrusion time first
    ks = sorted(range(t_w, t_n), key=lambda k: abs(k + 0.5 - tau))
    frac = tau - math.floor(tau)
    tries = [(k, 0.0) for k in ks] + [(k, 1.0) for k in ks[:1]]
    tries += [(k, lam) for k in ks[:2] for lam in (frac, *_LAMBDAS) if 0.0 < lam < 1.0]
    for k, lam in tries:
        prob_k, y_k, p_k = _chain_program(chain, w, poly, step, (k, lam))
        if not _solve(prob_k):
            continue
        yk, pk = np.array(y_k.value), np.array(p_k.value)
        target = (1 - lam) * pk[0] + lam * pk[1]
        times, points = _route(chain, w, yk, [float(k), float(k + 1)], pk)
        if _route_ok(chain, times, points, poly, step, target):
            return chain_margin, Attack(poly.name, target, k + lam, times, points, True)
    # continuous-time attack only: no per-step route found that enters F
    t_p = min(max(tau, float(t_w)), float(t_n))
    times, points = _route(chain, w, y_c, [t_p], p_c[None])
    return chain_margin, Attack(poly.name, p_c, t_p, times, points, False)


def _rank(attack: Attack | None) -> int:
    return 0 if attack is None else (2 if attack.realizable else 1)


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
    chains: dict[str, tuple[_Chain, int]] = {}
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
                chains[w["robot"]] = _chain(plan, w["robot"], t_c)
            chain, first_after = chains[w["robot"]]
            wc = max(w["index"] - first_after + 1, 0)  # window index within the chain
            best: tuple[float, Attack | None, str] = (math.inf, None, "")
            for poly, m in zip(polys, per_poly[:, k], strict=True):
                if m > 0.0:
                    continue
                cm, att = _chain_attack(chain, wc, poly, step)
                # prefer a per-step attack, then any attack, then the smallest margin
                if (_rank(att), -cm) > (_rank(best[1]), -best[0]):
                    best = (cm, att, poly.name)
            chain_margin, attack = best[0], best[1]
            if attack is not None:
                region = best[2]
                status = "vulnerable" if attack.realizable else "marginal"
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


def certify(plan: Plan, deviations: Any) -> Any:
    """:func:`secenv.runtime.certify`: the exact certificate of run-time deviations."""
    from secenv.runtime import certify as _certify

    return _certify(plan, deviations)
