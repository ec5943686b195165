"""The view-admissible analytic attacker: the best scripted raid that uses only what the
attacker's observation shows (issue 31, the partial-information benchmark).

With ``attacker_view=k`` (horizon-limited announcements) the attacker sees its robot's next
``k`` verification events ``(t, centre, radius)``, every robot's position and the offset from
its robot to the nearest point of each forbidden region, but not its planned trajectory, not
the events after those ``k``, and not the obstacles. :class:`ViewAttacker` reads nothing else
from the episode (with the full plan view it reads the same fields: the upcoming events, all
of them); from the scenario it takes ``v_max dt``, the workspace and the attacker's start
time, which do not change between episodes. So it is the analytic baseline a learner with the
same view must beat; the full-knowledge :class:`~baselines.attackers.policies.OracleAttacker`
is the upper bound. ``knows_map=True`` gives it the map as side knowledge too: every point of
the regions' outlines as raid targets, and the obstacles (legs that cross one are not driven).

Raid. At every step before it engages, with ``x`` its position and ``(t_1, c_1, r_1)`` its
next check, it looks for a forbidden point ``p`` (the nearest point of each region, a little
past it along the offset; with the map, points just inside the regions' outlines,
:func:`~baselines.attackers.policies._outline_samples`) and an exit point ``q`` of the check's
disk (shrunk by :data:`MARGIN`) with

    ceil(|x - p| / L) + ceil(|p - q| / L) <= t_1 - t,

both legs inside the workspace (and clear of the obstacles, with the map), and ``q`` within
``L (t_j - t_1)`` of the centre of every later check it sees (``j = 2..k``; it can then be at
each such centre on time, back where its verifiers expect it). Among those it takes the raid
with the most slack and engages: full speed to ``p``, then to ``q``, there by ``t_1``; then
full speed to the centre of the next check it sees, and it hands the robot back to the
defender (which tracks the plan) once there. Where no raid fits it stays honest and tries
again next step, so with ``k = 1`` it gambles on the check after ``t_1`` being reachable from
``q``: the view hides it.

Hand-back. ``hand_back="check"`` (above) drives the way back itself. ``hand_back="raid"`` hands
the robot back to the defender as soon as it has reached ``p``: the robot's own controller then
tracks the plan, through the CBF deadline filter, and meets ``t_1`` whenever ``q`` was still
reachable. Handing back is an action any attacker has (``engage <= 0``), so this stays within
the view: the attacker does not learn the plan, the defender drives it. It is what a view of
one event cannot compute on its own, the way back onto the hidden trajectory, and it is the
better of the two where that way matters (``thesis_6_6_admm_unsecured`` at ``k = 1``:
the oracle's rate against 0, ``tests/attackers/test_view.py``).

Pre-positioning (``pre_position=True``). Where no raid fits now, it drives to the point of the
next check's disk nearest to the nearest forbidden point (:meth:`ViewAttacker.pre_point`),
there by the check and within reach of every later visible check, and waits: the raid of the
next window then starts from the disk's edge, not its centre. It is engaged from then on, so
with ``k = 1`` it also gambles on the hidden checks. On ``thesis_4_5_1_naive`` the attack
needs it (0% undetected without, the oracle's rate with).

Which rule to use. On 56 vulnerable plans (the shipped ones and ``vulnerable_world(5000..5049)``,
``benchmarks/view_attackers.py``, ``docs/results/attackers.md``), ``hand_back="raid",
pre_position=True`` is the strongest single rule measured: 97.1% of the oracle's summed
undetected rate at k = 1, 3 and the full plan, against 85.4-85.9% for the default
(``"check"``, no pre-positioning, kept as the default so earlier figures keep their meaning).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from baselines.attackers.policies import _outline_samples
from secenv.env.layout import AttackerView
from secenv.plan import Plan

Array = NDArray[np.float64]

#: Metres kept inside a check's disk (the dynamics' rounding and the monitor's tolerance).
MARGIN = 1e-3
#: Metres past a region's nearest point a raid aims (inside it, for a convex region).
INSET = 1e-4
#: Metres within which a goal counts as reached (observations are float32).
REACHED = 1e-5
#: Exit points tried per check disk (rings of the shrunk disk and its centre).
_RING = np.concatenate(
    [
        np.zeros((1, 2)),
        *[
            f * np.stack([np.cos(a), np.sin(a)], axis=1)
            for f in (0.25, 0.5, 0.75, 1.0)
            for a in [np.linspace(0.0, 2 * np.pi, 48, endpoint=False)]
        ],
    ]
)

WAIT, RAID, EXIT, RETURN, DONE = range(5)
#: Who drives the robot back after the raid: the attacker, to the next visible check's centre
#: (``"check"``), or the defender, from the raid point on (``"raid"``).
HAND_BACK = ("check", "raid")


class ViewAttacker:
    """Scripted raid through the next check, from the attacker's view only (module docstring).

    Stateful per batch entry (the phase of its raid); a new episode in an entry is noticed by
    its time going back."""

    def __init__(
        self,
        plan: Plan,
        knows_map: bool = False,
        hand_back: str = "check",
        pre_position: bool = False,
    ) -> None:
        if hand_back not in HAND_BACK:
            raise ValueError(f"hand_back must be one of {HAND_BACK}, got {hand_back!r}")
        self.hand_back = hand_back
        self.pre_position = bool(pre_position)
        self.layout = AttackerView.of(plan)
        sc = plan.scenario
        self.L = sc.step_length
        self.from_time = sc.attacker.from_time
        self.bounds = np.asarray(sc.bounds, dtype=np.float64)
        self.knows_map = bool(knows_map)
        self.obstacles = sc.obstacle_polygons() if knows_map else []
        pts = (
            [_outline_samples(f, self.L / 8) for f in sc.forbidden_polygons()] if knows_map else []
        )
        #: raid targets of the map (``knows_map``); else the observation's nearest points
        self.targets = np.concatenate(pts) if pts else np.zeros((0, 2))
        self._n = 0

    # --- what the view shows -----------------------------------------------------------------
    def _events(self, obs: Array) -> tuple[NDArray[np.int64], Array, Array]:
        """Every entry's visible upcoming events: times ``(B, K)`` (-1 where none), centres
        ``(B, K, 2)`` and radii ``(B, K)``, soonest first."""
        rows = self.layout.events(obs)  # (B, K, 4)
        t = np.rint(rows[..., 0] * self.layout.T).astype(np.int64)
        now = self.layout.time(obs)[:, None]
        valid = (rows[..., 3] > 0) & (t > now)
        t = np.where(valid, t, -1)
        order = np.argsort(np.where(valid, t, np.iinfo(np.int64).max), axis=1, kind="stable")
        take = np.take_along_axis
        return (
            take(t, order, axis=1),
            take(rows[..., 1:3], order[..., None], axis=1),
            take(rows[..., 3], order, axis=1),
        )

    def _reset(self, b: int) -> None:
        self._n = b
        self.phase = np.full(b, WAIT)
        self.last_t = np.full(b, -1)
        self.p = np.zeros((b, 2))
        self.q = np.zeros((b, 2))
        self.t_exit = np.zeros(b, dtype=np.int64)

    # --- planning ----------------------------------------------------------------------------
    def _clear(self, a: Array, b: Array) -> NDArray[np.bool_]:
        """Segments ``a[j] -> b[j]`` inside the workspace and clear of every obstacle."""
        lo, hi = self.bounds
        ok = np.all((a >= lo) & (a <= hi) & (b >= lo) & (b <= hi), axis=-1)
        for o in self.obstacles:
            ok &= ~o.segment_hits(a, b)[0]
        return ok

    def plan_raid(
        self,
        x: Array,
        t: int,
        times: NDArray[np.int64],
        centres: Array,
        radii: Array,
        targets: Array | None = None,
    ) -> tuple[Array, Array, int] | None:
        """The raid with the most slack through the next visible check, or None. ``targets``:
        forbidden points to raid (default: the map's)."""
        targets = self.targets if targets is None else targets
        if times[0] < 0 or not len(targets):
            return None
        t1, c1, r1 = int(times[0]), centres[0], float(radii[0]) - MARGIN
        if r1 <= 0:
            return None
        budget = t1 - t
        L = self.L
        n1 = np.ceil(np.linalg.norm(targets - x, axis=1) / L - 1e-9).astype(np.int64)
        # a lower bound of the exit leg: to the disk's edge
        out = np.maximum(np.linalg.norm(targets - c1, axis=1) - r1, 0.0)
        near = (n1 < budget) & (n1 + np.ceil(out / L - 1e-9) <= budget)
        if not near.any():
            return None
        qs = c1 + r1 * _RING  # (Q, 2)
        later = times[1:] >= 0
        if later.any():  # back at the centre of every later visible check on time
            reach = L * (times[1:][later] - t1)
            d = np.linalg.norm(qs[:, None] - centres[1:][later][None], axis=-1)
            qs = qs[np.all(d <= reach[None], axis=1)]
        if not len(qs):
            return None
        ps = targets[near]
        n1 = n1[near]
        n2 = np.ceil(np.linalg.norm(ps[:, None] - qs[None], axis=-1) / L - 1e-9)  # (P, Q)
        slack = budget - n1[:, None] - n2
        for flat in np.argsort(-slack, axis=None, kind="stable")[:64]:
            i, j = np.unravel_index(flat, slack.shape)
            if slack[i, j] < 0:
                return None
            p, q = ps[i], qs[j]
            if self._clear(np.stack([x, p]), np.stack([p, q])).all():
                return p, q, t1
        return None

    def pre_point(
        self,
        x: Array,
        t: int,
        times: NDArray[np.int64],
        centres: Array,
        radii: Array,
        targets: Array,
    ) -> Array | None:
        """Where to wait for the next check when no raid fits now (``pre_position``): the point
        of its disk (shrunk by :data:`MARGIN`) nearest to the nearest forbidden target,
        reachable by ``t_1`` and within ``L (t_j - t_1)`` of every later visible check's
        centre; ``None`` when there is no such point or no next check."""
        if times[0] < 0 or not len(targets):
            return None
        c1, r1 = centres[0], float(radii[0]) - MARGIN
        if r1 <= 0:
            return None
        f = targets[np.argmin(np.linalg.norm(targets - c1, axis=1))]
        d = f - c1
        size = float(np.linalg.norm(d))
        q = c1 + (d * (r1 / size) if size > r1 else d)
        if np.ceil(np.linalg.norm(q - x) / self.L - 1e-9) > times[0] - t:
            return None
        later = times[1:] >= 0
        if later.any():
            reach = self.L * (times[1:][later] - times[0])
            if np.any(np.linalg.norm(centres[1:][later] - q, axis=1) > reach):
                return None
        if not self._clear(np.stack([x]), np.stack([q])).all():
            return None
        return q

    # --- acting ------------------------------------------------------------------------------
    def _toward(self, x: Array, goal: Array) -> Array:
        u = (goal - x) / self.L
        return u / max(1.0, float(np.linalg.norm(u)))

    def __call__(self, obs: Array) -> Array:
        obs = np.atleast_2d(obs)
        b = len(obs)
        if b != self._n:
            self._reset(b)
        lay = self.layout
        t = lay.time(obs)
        comp = lay.compromised(obs)
        x = lay.position(obs, comp)
        fresh = t <= self.last_t
        self.phase[fresh] = WAIT
        self.last_t = t.copy()
        times, centres, radii = self._events(obs)
        if not self.knows_map:  # the nearest point of each region, just past it
            off = lay.forbidden_offsets(obs).reshape(b, -1, 2)
            size = np.linalg.norm(off, axis=-1, keepdims=True)
            seen = x[:, None] + off * (1.0 + INSET / np.maximum(size, 1e-12))
        act = np.tile([0.0, 0.0, -1.0], (b, 1))
        for e in range(b):
            if comp[e] < 0:
                continue
            ph = self.phase[e]
            if ph == WAIT and t[e] >= self.from_time:
                raid = self.plan_raid(
                    x[e],
                    int(t[e]),
                    times[e],
                    centres[e],
                    radii[e],
                    None if self.knows_map else seen[e],
                )
                if raid is not None:
                    self.p[e], self.q[e], self.t_exit[e] = raid
                    self.phase[e] = ph = RAID
                elif self.pre_position:
                    targets = self.targets if self.knows_map else seen[e]
                    q = self.pre_point(x[e], int(t[e]), times[e], centres[e], radii[e], targets)
                    if q is not None:
                        act[e] = [*self._toward(x[e], q), 1.0]
                        continue
            if ph == RAID and np.linalg.norm(self.p[e] - x[e]) <= REACHED:
                self.phase[e] = ph = DONE if self.hand_back == "raid" else EXIT
            if ph == EXIT and t[e] >= self.t_exit[e]:
                self.phase[e] = ph = RETURN
            if ph == RETURN:
                if times[e, 0] < 0 or np.linalg.norm(centres[e, 0] - x[e]) <= REACHED:
                    self.phase[e] = DONE  # at the centre of its next check: hand back
                    continue
                act[e] = [*self._toward(x[e], centres[e, 0]), 1.0]
            elif ph == RAID:
                act[e] = [*self._toward(x[e], self.p[e]), 1.0]
            elif ph == EXIT:
                act[e] = [*self._toward(x[e], self.q[e]), 1.0]
        return act
