"""Run-time changes of a robot's chain of verification events, and their certifier (Sec. 6.3).

The security model of a run-time change
---------------------------------------
The audit (:mod:`secenv.security`) proves a plan's *planned* chains. The environment changes a
chain at run time in one way, a **deviation** for an online task: robot ``i`` leaves its route
at the current step ``t_d`` and must be back at step ``t_r``, checked by a team-mate ``v`` (its
*verifier*). On ``i``'s chain a deviation

* **adds a departure check** at ``t_d``: ``v`` sees ``i`` within ``d_max`` of itself. Its disk
  is ``B(p_v(t_d), d_max)``, with ``p_v`` the verifier's planned position (an honest verifier
  is on its plan). Failing it is an alarm, like every check: the robot is detected, not merely
  refused;
* **removes** every planned event of ``i`` strictly between ``t_d`` and ``t_r`` (the robot is
  away; nobody expects it there);
* **adds a regroup check** at ``t_r``: ``v`` sees ``i`` within ``d_max``, disk
  ``B(p_v(t_r), d_max)``; failing it is an alarm;
* keeps every other event, those at ``t_d`` and ``t_r`` included.

No other robot's chain changes: a deviation is refused when ``i`` would have to verify another
robot before it is back, and a verifier may not leave while a team-mate it checks is away. A
compromised verifier lies in its own favour (it never reports a failure), which only matters
for an honest ``i``, whose chain is then irrelevant. These rules, whatever the geometry, are
written once: :meth:`DeviationRules.problems` (the plan's: a team-mate verifies, ``0 <= t_d <
t_r <= T``, nothing owed while away; its tables are built once per plan and held by the
compiled plan) and :meth:`secenv.sim.core.SimCore.deviation_problems` (the episode's: who is
away now). The certifier, the fast tables, the core and the defender call them.

A change is **certified** when every window of the robot's *realized* chain (its planned
events, minus those removed, plus the departure and regroup checks of every deviation granted
so far and of the proposed one) is safe in the audit's exact sense: no path that passes every
check on time visits a forbidden region (stages 1 and 2 of the audit, :mod:`secenv.chain`, on the
realized chain). The windows a deviation creates are

* (a) the robot's **last passed check -> departure**: the one the regroup table of eq. (6.2)
  leaves out. It ends at ``B(p_v(t_d), d_max)``, which can lie nearer a forbidden region than
  the suspended event's disk, so an attacker that intrudes early and is back with its
  team-mate when a task appears must not be granted a deviation;
* (b) **departure -> regroup**;
* (c) **regroup -> the robot's next planned event** at or after ``t_r``;

and the chain program couples every window to its neighbours, so the certifier re-proves all
windows of the realized chain, not only these three.

Two implementations, tested to agree
------------------------------------
:func:`certify` is the reference: the exact chain machinery on the realized chain, with
replayable attacks for what it refuses. :class:`DeviationTable` is the fast path the simulator
uses at every decision: closed-form window tests (stage 1) of (a), (b) and (c), tabulated per
robot, verifier, departure and regroup step. Stage 1 alone is sound (it over-approximates the
attacker), and it suffices for the whole realized chain when every planned window of the robot
is already safe by stage 1 ("clean" robot): then every window of the realized chain is. For a
robot that is not clean the table defers to :func:`certify`. A property test checks that every
deviation the table grants, :func:`certify` certifies.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from secenv.chain import Attack, Chain, Status, best_attack, region_margins, window_status
from secenv.plan import CHECK_TOL, Plan, accepted

Array = NDArray[np.float64]


@dataclass(frozen=True)
class Deviation:
    """Robot ``robot`` leaves its route at step ``depart`` and is checked back by ``verifier``
    (a team-mate) at step ``regroup``."""

    robot: str
    depart: int
    regroup: int
    verifier: str

    def to_dict(self) -> dict[str, Any]:
        return {
            "robot": self.robot,
            "depart": self.depart,
            "regroup": self.regroup,
            "verifier": self.verifier,
        }


@dataclass(frozen=True, eq=False)
class DeviationRules:
    """The by-step tables of a plan that deviation decisions read, and the one admissibility
    rule of a deviation (:meth:`problems`). Built once per plan by :func:`deviation_rules`
    (the compiled plan, :attr:`secenv.sim.compiled.CompiledPlan.deviation`, holds them) and
    read by the certifier, the fast tables, the simulation core and the defenders.

    Indices: ``N`` robots in ``plan.robots`` order, steps ``0..T``.
    """

    robot_ids: tuple[str, ...]
    team: NDArray[np.int64]  # (N,)
    horizon: int
    #: planned positions ``(N, T+1, 2)``
    reference: Array
    #: ``owes[i, t]``: robot i verifies another robot's planned event (a co-observation or
    #: regroup it observes) at step t ``(N, T+1)``
    owes: NDArray[np.bool_]
    #: ``next_owed[i, t]``: the first step ``>= t`` with an owed check, ``T+1`` for none
    #: ``(N, T+2)``
    next_owed: NDArray[np.int64]
    #: ``together[i, v, t]``: same team, ``i != v``, planned within ``d_max`` at step t
    #: ``(N, N, T+1)``: an honest robot passes a departure or regroup check with ``v`` there
    together: NDArray[np.bool_]
    #: robot i's last planned event at or before step t: its time ``(N, T+1)`` (-1: none),
    #: disk centre ``(N, T+1, 2)`` and accepted radius ``(N, T+1)``
    last_time: NDArray[np.int64]
    last_centre: Array
    last_radius: Array
    #: per robot, ``(step, robot id)`` of every check it owes another robot (for messages)
    owed_to: tuple[tuple[tuple[int, str], ...], ...]

    def owes_nothing(self, i: int, t_d: Any, t_r: Any) -> Any:
        """Robot ``i`` owes no check to another robot strictly between ``t_d`` and ``t_r``
        (scalars or arrays, broadcast; ``t_r <= T + 1``, ``T + 1``: to the horizon included)."""
        return self.next_owed[i, np.asarray(t_d) + 1] >= t_r

    def problems(self, i: int, v: int, t_d: int, t_r: int) -> list[str]:
        """Why robot ``i`` may not deviate from step ``t_d`` to ``t_r`` checked by ``v``,
        whatever the geometry (empty: admissible). The rule: the verifier is another robot
        of the same team, ``0 <= t_d < t_r <= T``, and ``i`` owes no check to another robot
        while away (strictly between the two steps). The run-time rules of the episode (who
        is away now) are :meth:`secenv.sim.core.SimCore.deviation_problems`; whether the
        deviation is safe is the certificate's."""
        ids, T = self.robot_ids, self.horizon
        out = []
        if v == i or self.team[v] != self.team[i]:
            out.append("the verifier must be another robot of the same team")
        if not 0 <= t_d < t_r <= T:
            out.append(f"regroup step {t_r} must lie in ({t_d}, {T}] (0 <= depart < regroup)")
        elif not self.owes_nothing(i, t_d, t_r):
            t = int(self.next_owed[i, t_d + 1])
            whom = ", ".join(sorted({r for k, r in self.owed_to[i] if k == t}))
            out.append(
                f"{ids[i]} verifies another robot before step {t_r}: it must verify {whom} "
                f"at t={t} while away"
            )
        return out


def deviation_rules(plan: Plan, reference: Array | None = None) -> DeviationRules:
    """The :class:`DeviationRules` of ``plan`` (``reference``: its planned positions
    ``(N, T+1, 2)`` where the caller has them)."""
    sc = plan.scenario
    ids = plan.robot_ids
    n, T = len(ids), sc.horizon
    if reference is None:
        reference = np.stack([plan.positions(r) for r in ids])
    team = np.array([r.team for r in plan.robots], dtype=np.int64)
    gap = np.linalg.norm(reference[:, None] - reference[None], axis=-1)
    together = (
        (team[:, None] == team[None, :])[..., None]
        & ~np.eye(n, dtype=bool)[..., None]
        & (gap <= sc.d_max)
    )
    owes = np.zeros((n, T + 1), dtype=bool)
    owed: list[list[tuple[int, str]]] = [[] for _ in ids]
    for r in plan.robots:
        for e in r.events:
            if e.kind in ("coobs", "regroup") and e.verifier in ids:
                k = ids.index(e.verifier)
                owes[k, e.t] = True
                owed[k].append((e.t, r.id))
    # the first step >= t with an owed check (T+1: none); (t_d, t_r) is free iff >= t_r
    nxt = np.full((n, T + 2), T + 1, dtype=np.int64)
    for t in range(T, -1, -1):
        nxt[:, t] = np.where(owes[:, t], t, nxt[:, t + 1])
    last_time = np.full((n, T + 1), -1, dtype=np.int64)
    last_centre = np.zeros((n, T + 1, 2))
    last_radius = np.zeros((n, T + 1))
    for i, rid in enumerate(ids):
        for e in plan.robot(rid).events:  # sorted by time
            c, rad = plan.disk(rid, e)
            last_time[i, e.t :], last_centre[i, e.t :], last_radius[i, e.t :] = (
                e.t,
                c,
                accepted(rad),
            )
    out = DeviationRules(
        robot_ids=tuple(ids),
        team=team,
        horizon=T,
        reference=reference,
        owes=owes,
        next_owed=nxt,
        together=together,
        last_time=last_time,
        last_centre=last_centre,
        last_radius=last_radius,
        owed_to=tuple(tuple(o) for o in owed),
    )
    for a in (team, reference, owes, nxt, together, last_time, last_centre, last_radius):
        a.flags.writeable = False  # shared by every env and table of the plan
    return out


@dataclass(frozen=True)
class Check:
    """One check of a realized chain: when, by whom, and the disk that accepts the robot."""

    t: int
    kind: str  # a planned event's kind, or "departure" / "regroup" of a deviation
    verifier: str
    centre: Array
    radius: float
    planned: bool  # an event of the plan (False: added by a deviation)

    def label(self) -> str:
        return f"{self.kind}@{self.t}"


@dataclass(frozen=True)
class ChainWindow:
    """One window of a realized chain, with its margins (metres of path) and status."""

    robot: str
    first: Check
    second: Check
    margin: float  # stage 1: > 0 proves the window safe on its own
    chain_margin: float | None  # stage 2 on the realized chain (None: not needed)
    region: str | None
    status: Status
    attack: Attack | None

    @property
    def safe(self) -> bool:
        return self.status in ("safe", "not attackable")


@dataclass
class Certificate:
    """The verdict of :func:`certify`: every window of every changed chain, and problems that
    make a change invalid whatever the geometry (a lost check of another robot, overlaps)."""

    deviations: tuple[Deviation, ...]
    windows: list[ChainWindow]
    problems: list[str] = field(default_factory=list)

    @property
    def unsafe(self) -> list[ChainWindow]:
        return [w for w in self.windows if not w.safe]

    @property
    def certified(self) -> bool:
        return not self.problems and not self.unsafe

    def table(self) -> str:
        rows = [f"{'robot':<12} {'window':<28} {'margin':>8} {'chain':>8} status"]
        for w in self.windows:
            span = f"{w.first.label()}->{w.second.label()}"
            chain = "-" if w.chain_margin is None else f"{w.chain_margin:.3f}"
            rows.append(f"{w.robot:<12} {span:<28} {w.margin:>8.3f} {chain:>8} {w.status}")
        rows.extend(f"problem: {p}" for p in self.problems)
        rows.append("CERTIFIED" if self.certified else "NOT CERTIFIED")
        return "\n".join(rows)


def _validate(rules: DeviationRules, devs: Sequence[Deviation]) -> list[str]:
    """Problems of a robot's deviations (sorted by departure) whatever the geometry: each
    admissible (:meth:`DeviationRules.problems`), none departing before the previous regroup."""
    ids = rules.robot_ids
    out: list[str] = []
    for d in devs:
        if d.robot not in ids or d.verifier not in ids:
            out.append(f"{d}: unknown robot")
            continue
        i, v = ids.index(d.robot), ids.index(d.verifier)
        out += [f"{d}: {p}" for p in rules.problems(i, v, d.depart, d.regroup)]
    for a, b in itertools.pairwise(devs):
        if b.depart < a.regroup:
            out.append(f"{b}: departs before the regroup of {a}")
    return out


def realized_chain(plan: Plan, robot: str, deviations: Sequence[Deviation]) -> list[Check]:
    """The checks ``robot`` passes under ``deviations`` (its own, in any order), by time.

    See the module docstring: planned events strictly inside a deviation are removed; each
    deviation adds a departure and a regroup check centred on the verifier's planned position.
    """
    devs = sorted((d for d in deviations if d.robot == robot), key=lambda d: d.depart)
    sc = plan.scenario
    checks = []
    for e in plan.robot(robot).events:
        if any(d.depart < e.t < d.regroup for d in devs):
            continue
        c, r = plan.disk(robot, e)
        checks.append(Check(e.t, e.kind, e.verifier, np.asarray(c, float), accepted(r), True))
    for d in devs:
        pv = plan.positions(d.verifier)
        for t, kind in ((d.depart, "departure"), (d.regroup, "regroup")):
            checks.append(Check(t, kind, d.verifier, pv[t].copy(), accepted(sc.d_max), False))
    return sorted(checks, key=lambda c: c.t)


def _attacker_chain(
    plan: Plan, robot: str, checks: list[Check], devs: Sequence[Deviation]
) -> tuple[int, Check | None]:
    """Where the attacker's chain starts in ``checks``: ``(s, anchor)``.

    The attacker takes over at ``t_c`` (``attacker.from_time``). On its route then (honest
    until ``t_c``), the robot is exactly at its planned position: the chain is ``anchor`` (that
    point, radius 0, at ``t_c``) followed by ``checks[s:]``, ``s`` the first check after
    ``t_c``, as in the audit. Away on a deviation at ``t_c``, it is somewhere an honest robot
    could be, so the chain starts at that deviation's departure check, ``checks[s:]``
    (``anchor = None``; conservative).
    """
    t_c = plan.scenario.attacker.from_time
    for d in devs:
        if d.depart < t_c < d.regroup:
            s = next(k for k, c in enumerate(checks) if c.kind == "departure" and c.t == d.depart)
            return s, None
    s = next((k for k, c in enumerate(checks) if c.t > t_c), len(checks))
    return s, Check(t_c, "takeover", "attacker", plan.positions(robot)[t_c].copy(), 0.0, True)


def certify(
    plan: Plan, deviations: Sequence[Deviation], rules: DeviationRules | None = None
) -> Certificate:
    """Exact certificate of ``deviations`` (any robots) on ``plan``: see the module docstring.

    Every window of the realized chain of every robot that deviates is tested by stage 1 and,
    where that cannot prove it, by the chain program of the audit on the realized chain
    (stage 2, with the step-realized attack of stage 3 for what it refuses). The window the
    takeover falls in starts at the takeover point (``kind="takeover"``). ``rules``: the plan's
    :class:`DeviationRules` where the caller has them (built otherwise).
    """
    if rules is None:
        rules = deviation_rules(plan)
    sc = plan.scenario
    step = sc.step_length
    polys = sc.forbidden_polygons()
    windows: list[ChainWindow] = []
    problems: list[str] = []
    for rid in sorted({d.robot for d in deviations}):
        devs = sorted((d for d in deviations if d.robot == rid), key=lambda d: d.depart)
        issues = _validate(rules, devs)
        problems += issues
        if issues:
            continue
        checks = realized_chain(plan, rid, devs)
        s, anchor = _attacker_chain(plan, rid, checks, devs)
        if not sc.attackable(rid):
            s, anchor = len(checks), None
        head = [anchor] if anchor is not None else []
        attacked = head + checks[s:]
        chain = Chain(
            np.array([c.t for c in attacked], dtype=np.int64),
            np.array([c.centre for c in attacked]).reshape(-1, 2),
            np.array([c.radius for c in attacked], dtype=np.float64),
        )
        last_safe = s - 1 if anchor is not None else s  # windows ending at checks[<= last_safe]
        for k, (c1, c2) in enumerate(itertools.pairwise(checks)):
            if k + 1 <= last_safe:
                windows.append(
                    ChainWindow(rid, c1, c2, math.inf, None, None, "not attackable", None)
                )
        for w, (c1, c2) in enumerate(itertools.pairwise(attacked)):
            windows.append(_window(rid, chain, w, c1, c2, polys, step))
    return Certificate(tuple(deviations), windows, problems)


def _window(
    rid: str, chain: Chain, w: int, c1: Check, c2: Check, polys: list, step: float
) -> ChainWindow:
    """Stage 1 for one window of a realized chain; stages 2-3 (window ``w`` of the attacker's
    ``chain``) where stage 1 cannot prove it, against every region it cannot clear."""
    one = np.ones(1)
    per_poly = [
        float(
            region_margins(
                [poly],
                c1.centre[None],
                c1.radius * one,
                c2.centre[None],
                c2.radius * one,
                step * (c2.t - c1.t) * one,
            )[0][0]
        )
        for poly in polys
    ]
    if not polys or min(per_poly) > 0.0:
        m = min(per_poly, default=math.inf)
        region = polys[int(np.argmin(per_poly))].name if polys else None
        return ChainWindow(rid, c1, c2, m, None, region, "safe", None)
    cm, att, region = best_attack(chain, w, polys, per_poly, step)
    return ChainWindow(rid, c1, c2, min(per_poly), cm, region, window_status(att), att)


class DeviationTable:
    """The fast path of deviation decisions: stage-1 window tests tabulated for a plan.

    For every robot ``i``, team-mate ``v`` and departure step ``t_d``: which regroup steps
    ``t_r`` are certified (windows (a), (b), (c) of the module docstring safe by stage 1, and
    ``i`` owes no check to another robot in ``(t_d, t_r)``), and which are *feasible for an
    honest robot*: ``i`` and ``v`` are planned within ``d_max`` of each other at ``t_d`` and
    ``t_r`` (:attr:`together`), so an honest robot on its route passes the departure check and,
    back on its own route at ``t_r``, the regroup check. Tables are built per pair on first
    use. A robot that is not clean (some planned window needs the chain program) has no table:
    :meth:`certified` runs :func:`certify` for it.

    Research switches (env options of the same names; never use them to run a mission, they
    exist so that attackers can be shown to find the holes they open):

    - ``departure_window=False``: window (a) is not tested, which reopens the attack of the
      module docstring;
    - ``certificate=False``: no window is tested at all; a deviation needs only the monitor's
      rules (planned together with its verifier at both steps, nothing owed to another robot
      in between), as the regroup-time table of eq. (6.2) grants it.
    """

    def __init__(
        self,
        plan: Plan,
        departure_window: bool = True,
        certificate: bool = True,
        rules: DeviationRules | None = None,
    ) -> None:
        self.plan = plan
        #: research switch: ``False`` tests no window (implies ``departure_window=False``)
        self.certificate = bool(certificate)
        #: research switch: ``False`` leaves window (a) untested, as the team-level table of
        #: eq. (6.2) does, so that attackers can be red-teamed against the hole it leaves
        self.departure_window = bool(departure_window) and self.certificate
        sc = plan.scenario
        self.ids = plan.robot_ids
        self.horizon = sc.horizon
        self.d_max = sc.d_max
        #: the radius a departure or regroup check accepts (:func:`secenv.plan.accepted`)
        self.r_check = accepted(sc.d_max)
        self.step = sc.step_length
        #: the plan's by-step tables and admissibility rule (the compiled plan's, when given)
        self.rules = deviation_rules(plan) if rules is None else rules
        self.polys = sc.forbidden_polygons()
        self.positions = self.rules.reference  # (N, T+1, 2)
        self.attackable = np.array([sc.attackable(r) for r in self.ids])
        #: ``together[i, v, t]`` and ``owes[i, t]`` (:class:`DeviationRules`)
        self.together = self.rules.together
        self.owes = self.rules.owes
        #: per step t, robot i's last planned event <= t: time, disk centre and radius
        self._last = [
            (self.rules.last_time[i], self.rules.last_centre[i], self.rules.last_radius[i])
            for i in range(len(self.ids))
        ]
        #: every planned window of the robot safe by stage 1 (without a certificate: all are
        #: treated as clean, and the tables test nothing)
        self.clean = np.array([not self.certificate or self._clean(r) for r in self.ids])
        self._ok: dict[tuple[int, int], tuple[NDArray[np.bool_], NDArray[np.bool_]]] = {}
        #: (regroup verifier, regroup step, verifier, departure) -> window (a) from an earlier
        #: regroup's disk to the departure is safe by stage 1 (memo of :meth:`_row`)
        self._after: dict[tuple[int, int, int, int], bool] = {}
        #: the scenario's obstacles (routes of the eligibility test keep clear of them)
        self.obstacles = sc.obstacle_polygons()

    # --- stage 1 ------------------------------------------------------------------------------
    def _margins(self, c1: Array, r1: Array, c2: Array, r2: Array, budget: Array) -> Array:
        return region_margins(self.polys, c1, r1, c2, r2, budget)[0]

    def _clean(self, rid: str) -> bool:
        """Every attackable planned window of the robot is safe by stage 1."""
        if not self.attackable[self.ids.index(rid)] or not self.polys:
            return True
        plan, t_c = self.plan, self.plan.scenario.attacker.from_time
        ev = plan.robot(rid).events
        pairs = [(a, b) for a, b in itertools.pairwise(ev) if b.t > t_c]
        if not pairs:
            return True
        d1 = [plan.disk(rid, a) for a, _ in pairs]
        d2 = [plan.disk(rid, b) for _, b in pairs]
        m = self._margins(
            np.array([c for c, _ in d1]),
            accepted(np.array([r for _, r in d1], dtype=float)),
            np.array([c for c, _ in d2]),
            accepted(np.array([r for _, r in d2], dtype=float)),
            self.step * np.array([b.t - a.t for a, b in pairs], dtype=float),
        )
        return bool(np.all(m > 0.0))

    def _tables(self, i: int, v: int) -> tuple[NDArray[np.bool_], NDArray[np.bool_]]:
        """``(ok, ok_bc)`` ``(T+1, T+1)`` for robot i verified by v: ``ok_bc[t_d, t_r]``:
        windows (b), (c) safe by stage 1 and nothing owed in between; ``ok``: also (a) from
        the last planned event. Only steps at which the two are planned together are tested
        (others stay False: no honest robot would leave or rejoin there)."""
        if (i, v) in self._ok:
            return self._ok[(i, v)]
        T, L, d = self.horizon, self.step, self.r_check
        pv = self.positions[v]
        td, tr = np.triu_indices(T + 1, k=1)
        tog = self.together[i, v]
        keep = tog[td] & tog[tr]  # only steps an honest robot can leave and rejoin at
        td, tr = td[keep], tr[keep]
        free = self.rules.owes_nothing(i, td, tr)
        a_ok = np.ones(T + 1, dtype=bool)
        b_ok = np.ones(len(td), dtype=bool)
        c_ok = np.ones(T + 1, dtype=bool)
        if self.polys and self.certificate:
            dd = np.full(len(td), d)
            b_ok = self._margins(pv[td], dd, pv[tr], dd, L * (tr - td)) > 0.0
            lt, lc, lr = self._last[i]
            steps = np.arange(T + 1)
            a_ok = self._margins(lc, lr, pv, np.full(T + 1, d), L * (steps - lt)) > 0.0
            rid = self.ids[i]
            evs = self.plan.robot(rid).events
            nxt = [next((e for e in evs if e.t >= t), None) for t in range(T + 1)]
            due = [(t, e) for t, e in enumerate(nxt) if e is not None]
            has = [t for t, _ in due]
            if has:
                disks = [self.plan.disk(rid, e) for _, e in due]
                c_ok[has] = (
                    self._margins(
                        pv[has],
                        np.full(len(has), d),
                        np.array([c for c, _ in disks]),
                        accepted(np.array([r for _, r in disks], dtype=np.float64)),
                        L * np.array([e.t - t for t, e in due], dtype=np.float64),
                    )
                    > 0.0
                )
        ok_bc = np.zeros((T + 1, T + 1), dtype=bool)
        ok_bc[td, tr] = b_ok & c_ok[tr] & free
        if not self.departure_window:
            a_ok = np.ones(T + 1, dtype=bool)
        self._ok[(i, v)] = (ok_bc & a_ok[:, None], ok_bc)
        return self._ok[(i, v)]

    def _row(self, i: int, v: int, t_d: int, history: Sequence[Deviation]) -> NDArray[np.bool_]:
        """Certified regroup steps ``(T+1,)`` for a clean robot leaving at ``t_d``."""
        ok, ok_bc = self._tables(i, v)
        last = max(history, key=lambda d: d.regroup, default=None)
        if (
            last is None
            or last.regroup <= self._last[i][0][t_d]
            or not self.polys
            or not self.certificate
        ):
            return ok[t_d]
        if not self.departure_window:
            return ok_bc[t_d]
        # the last check passed is the regroup of an earlier deviation: (a) from its disk
        w = self.ids.index(last.verifier)
        key = (w, last.regroup, v, t_d)
        if key not in self._after:
            self._after[key] = bool(
                self._margins(
                    self.positions[w, last.regroup][None],
                    np.array([self.r_check]),
                    self.positions[v, t_d][None],
                    np.array([self.r_check]),
                    np.array([self.step * (t_d - last.regroup)], dtype=float),
                )[0]
                > 0.0
            )
        return ok_bc[t_d] if self._after[key] else np.zeros(self.horizon + 1, dtype=bool)

    # --- decisions ----------------------------------------------------------------------------
    def certified(
        self, i: int, v: int, t_d: int, t_r: int, history: Sequence[Deviation] = ()
    ) -> bool:
        """Is the deviation of robot i (verifier v, ``t_d -> t_r``) certified, given the
        robot's earlier deviations ``history`` in this episode (each ending by ``t_d``)? Only
        deviations that are feasible for an honest robot (planned together with ``v`` at
        ``t_d`` and ``t_r``) are considered; others are refused."""
        if self.rules.problems(i, v, t_d, t_r):
            return False  # not admissible whatever the geometry
        if not (self.together[i, v, t_d] and self.together[i, v, t_r]):
            return False  # an honest robot could not pass both checks
        if not self.attackable[i]:
            return True
        if not self.clean[i]:
            new = Deviation(self.ids[i], t_d, t_r, self.ids[v])
            return certify(self.plan, [*history, new], self.rules).certified
        return bool(self._row(i, v, t_d, history)[t_r])

    def latest_regroup(
        self, i: int, v: int, t_d: int, history: Sequence[Deviation] = (), tries: int = 8
    ) -> int:
        """The latest regroup step for robot i leaving at ``t_d`` with verifier v that is
        certified and feasible for an honest robot (planned together at ``t_d`` and ``t_r``),
        or -1. For a robot that is not clean, :func:`certify` runs on at most ``tries``
        candidate steps, latest first."""
        steps = self.regroups(i, v, t_d, history, tries, earliest=False, limit=1)
        return steps[0] if steps else -1

    def regroups(
        self,
        i: int,
        v: int,
        t_d: int,
        history: Sequence[Deviation] = (),
        tries: int = 8,
        earliest: bool = False,
        limit: int | None = None,
        within: NDArray[np.bool_] | None = None,
    ) -> list[int]:
        """The regroup steps for robot i leaving at ``t_d`` with verifier v that are certified
        and feasible for an honest robot, latest first (``earliest``: earliest first), at most
        ``limit`` of them; ``within`` ``(T+1,)``: only those steps (the caller's use for the
        others is known to fail). For a robot that is not clean, :func:`certify` runs on at
        most ``tries`` candidate steps, in that order."""
        if not 0 <= t_d < self.horizon or not self.together[i, v, t_d]:
            return []
        keep = self.together[i, v, t_d + 1 :]
        if within is not None:
            keep = keep & within[t_d + 1 :]
        cand = np.flatnonzero(keep) + t_d + 1
        if not earliest:
            cand = cand[::-1]
        if not self.attackable[i] or self.clean[i]:
            if self.attackable[i]:
                cand = cand[self._row(i, v, t_d, history)[cand]]
            else:
                cand = cand[self.rules.owes_nothing(i, t_d, cand)]
            return [int(c) for c in cand[:limit]]
        out: list[int] = []
        for t_r in cand[:tries]:
            if self.certified(i, v, t_d, int(t_r), history):
                out.append(int(t_r))
                if limit is not None and len(out) >= limit:
                    break
        return out


# --- escort pairs ------------------------------------------------------------------------------
@dataclass(frozen=True)
class Escort:
    """Robots ``a`` and ``b``, team-mates, leave their routes together at step ``depart`` and are
    back at ``regroup``, driving the tracks ``track_a`` and ``track_b`` (their positions at the
    steps ``depart..regroup``, ``(regroup - depart + 1, 2)`` each).

    The security model (:func:`escort_problems` certifies it). Each checks the other at the
    departure, at **every** step of the excursion and at the regroup: within ``d_max``. With at
    most one compromised robot, one of the two, say ``i``, is honest: it drives its track (the
    defender's command, exactly: the track is drivable and clear of obstacles) and its checks
    of the other, ``j``, are true. So at every step ``t`` of ``depart..regroup`` the compromised
    ``j`` is within ``d_max`` of ``track_i(t)``, and between two steps it moves at most one step
    length: the segment it sweeps lies in the reachable region of the one-step window
    ``B(track_i(t), d) -> B(track_i(t+1), d)``. A forbidden region that no such window, nor the
    window from ``j``'s last passed check to the departure nor the regroup to ``j``'s next
    planned event, can reach is never entered without an alarm. Whichever of the two is
    compromised, so both directions are certified. An honest robot's own track lies within
    ``d_max`` of its partner's (checked), so it sits in the same windows and is clear too.
    """

    a: str
    b: str
    depart: int
    regroup: int
    track_a: Array
    track_b: Array

    def deviations(self) -> tuple[Deviation, Deviation]:
        """The two robots' deviations as the realized chains record them: each checked out and
        back by the other (their departure and regroup disks are those of a deviation; the
        per-step checks between only shrink the reachable region, so a later certificate that
        reads them as plain deviations is conservative)."""
        return (
            Deviation(self.a, self.depart, self.regroup, self.b),
            Deviation(self.b, self.depart, self.regroup, self.a),
        )


def escort_owes(rules: DeviationRules, i: int, partner: int, t_d: int, t_r: int) -> list[str]:
    """Checks robot ``i`` owes a robot other than ``partner`` strictly between ``t_d`` and
    ``t_r`` (its partner's own events there are suspended: the partner is away too)."""
    ids = rules.robot_ids
    return [
        f"{ids[i]} must verify {r} at t={k} while away"
        for k, r in rules.owed_to[i]
        if t_d < k < t_r and r != ids[partner]
    ]


def escort_problems(
    table: DeviationTable,
    a: int,
    b: int,
    t_d: int,
    t_r: int,
    track_a: Array,
    track_b: Array,
    history: Sequence[Deviation] = (),
) -> list[str]:
    """Why the escort of robots ``a`` and ``b`` from ``t_d`` to ``t_r`` on these tracks is not
    certified (empty: certified; :class:`Escort` states the model).

    Rules whatever the geometry: two different robots of one team, ``0 <= t_d < t_r <= T``,
    neither owing a check to a third robot while away, tracks of ``t_r - t_d + 1`` positions
    at most one step length apart, within ``d_max`` of each other at every step (an honest
    pair passes every check), each ending at its robot's planned position (its planned events
    at ``t_r`` and after pass). Geometry, for each robot ``j`` that is attackable with partner
    ``i``: ``j`` is clean (every planned window safe by stage 1; otherwise refused, not sent
    to the chain program), and by stage 1 with the accepted radius ``d_max + CHECK_TOL``:
    ``j``'s last passed check (planned, or the regroup of its latest deviation in
    ``history``) -> ``B(track_i(t_d), d)``; every ``B(track_i(t), d) -> B(track_i(t+1), d)``
    with one step's budget; ``B(track_i(t_r), d)`` -> ``j``'s next planned event.
    """
    rules, T, L = table.rules, table.horizon, table.step
    ids = rules.robot_ids
    out: list[str] = []
    if a == b or rules.team[a] != rules.team[b]:
        out.append("an escort pair is two different robots of one team")
    if not 0 <= t_d < t_r <= T:
        return [*out, f"regroup step {t_r} must lie in ({t_d}, {T}] (0 <= depart < regroup)"]
    n = t_r - t_d + 1
    tracks = {a: np.asarray(track_a, dtype=np.float64), b: np.asarray(track_b, dtype=np.float64)}
    for i, tr in tracks.items():
        if tr.shape != (n, 2):
            return [*out, f"the track of {ids[i]} must hold {n} positions, got {tr.shape}"]
        if np.any(np.linalg.norm(np.diff(tr, axis=0), axis=1) > L * (1 + 1e-9)):
            out.append(f"the track of {ids[i]} is faster than one step length per step")
        if np.linalg.norm(tr[-1] - table.positions[i, t_r]) > CHECK_TOL:
            out.append(f"the track of {ids[i]} does not end at its planned position at {t_r}")
    if out:
        return out
    out += escort_owes(rules, a, b, t_d, t_r) + escort_owes(rules, b, a, t_d, t_r)
    gap = np.linalg.norm(tracks[a] - tracks[b], axis=1)
    if np.any(gap > table.d_max):
        k = int(np.argmax(gap))
        out.append(f"the tracks are {gap[k]:.3f} m apart at t={t_d + k} (> d_max)")
    if out or not table.polys or not table.certificate:
        return out
    d = table.r_check
    for j, i in ((a, b), (b, a)):
        if not table.attackable[j]:
            continue
        if not table.clean[j]:
            out.append(f"{ids[j]} has planned windows stage 1 cannot prove (not clean)")
            continue
        pi = tracks[i]
        lt, lc, lr = (x[t_d] for x in table._last[j])
        last = max((h for h in history if h.robot == ids[j]), key=lambda h: h.regroup, default=None)
        if last is not None and last.regroup > lt:
            lt, lr = last.regroup, d
            lc = table.positions[ids.index(last.verifier), last.regroup]
        c1, r1, c2, budget = [pi[:-1]], [np.full(n - 1, d)], [pi[1:]], [np.full(n - 1, L)]
        if lt >= 0:  # (a): the last passed check -> the departure
            c1.append(np.asarray(lc)[None])
            r1.append(np.array([lr]))
            c2.append(pi[:1])
            budget.append(np.array([L * (t_d - lt)]))
        r2 = [np.full(len(x), d) for x in c2]
        nxt = next((e for e in table.plan.robot(ids[j]).events if e.t >= t_r), None)
        if nxt is not None:  # (c): the regroup -> the next planned event
            c, rad = table.plan.disk(ids[j], nxt)
            c1.append(pi[-1:])
            r1.append(np.array([d]))
            c2.append(np.asarray(c, dtype=np.float64)[None])
            r2.append(np.array([accepted(rad)], dtype=np.float64))
            budget.append(np.array([L * (nxt.t - t_r)]))
        m = table._margins(
            np.concatenate(c1),
            np.concatenate(r1),
            np.concatenate(c2),
            np.concatenate(r2),
            np.concatenate(budget),
        )
        if np.any(m <= 0.0):
            out.append(
                f"{ids[j]} escorted by {ids[i]}: a window reaches a forbidden region "
                f"(stage-1 margin {float(m.min()):.3f} m)"
            )
    return out
