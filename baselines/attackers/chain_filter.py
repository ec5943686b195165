"""The attacker's chain filter: commands after which *every* later check can still be passed.

:class:`~baselines.attackers.check_filter.CheckFilter` keeps only the next check passable, so a
robot at the far edge of one disk can be unable to reach the following one in time, and the
detection that follows teaches a learning attacker to stay honest. This filter keeps the whole
remaining chain passable. For each robot and each check ``m`` (time ``t_m``, disk ``D_m``) of
its planned chain, the set of positions at ``t_m`` from which all later checks can still be
passed is, backwards from the last check,

    S_last = D_last,        S_m = D_m  n  (S_{m+1} (+) B(0, L (t_{m+1} - t_m))),

with ``(+)`` the Minkowski sum and ``L = v_max dt``. Every set is convex. Each is stored as a
convex polygon *inside* it (disks as inscribed regular polygons, Minkowski sums of those), so
a point of the polygon really is feasible. A command ``u`` at step ``t`` before check ``m``
must keep ``x + L u`` within ``rho = L (t_m - t - 1)`` of ``S_m``. The filter returns the
feasible command nearest the requested one when the projection of ``x + L u`` onto
``S_m (+) B(rho)`` (the closest point ``q`` of ``S_m``, moved ``rho`` towards ``x + L u``) is
within one step; otherwise it drives straight at ``q`` (feasible whenever the robot was).
Obstacles: the result then passes the robots' closed-form filter with the disk of radius
``rho`` around the chosen point's nearest point of ``S_m`` as deadline (a subset of the
feasible set) and the obstacle planes.

Everything it uses is the plan the attacker knows (``attacker_view="plan"``) and its
observation (time, compromised robot, its position), so it is part of the attacker's policy.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray
from scipy.spatial import ConvexHull

from secenv.control import certify_commands
from secenv.env.layout import AttackerView
from secenv.geometry.polygon import closest_point
from secenv.plan import Plan
from secenv.sim.compiled import compile_plan

Array = NDArray[np.float64]

#: Metres kept inside each check's disk (absorbs the dynamics' rounding).
MARGIN = 1e-3
#: Sides of the inscribed polygons standing for disks.
SIDES = 48


def disk_polygon(c: Array, r: float, sides: int = SIDES) -> Array:
    """Inscribed regular polygon of ``B(c, r)``, counter-clockwise."""
    a = np.linspace(0.0, 2 * np.pi, sides, endpoint=False)
    return np.asarray(c, dtype=float) + max(r, 1e-9) * np.stack([np.cos(a), np.sin(a)], 1)


def _hull(points: Array) -> Array | None:
    try:
        h = ConvexHull(points)
    except Exception:  # degenerate (a point or a segment): too thin to hold a robot
        return None
    return points[h.vertices]


def minkowski_disk(poly: Array, r: float, sides: int = SIDES) -> Array | None:
    """``poly (+) B(0, r)``, from inside (the inscribed polygon of the disk)."""
    if r <= 0:
        return poly
    disk = disk_polygon(np.zeros(2), r, sides)
    return _hull((poly[:, None, :] + disk[None, :, :]).reshape(-1, 2))


def clip(poly: Array, window: Array) -> Array | None:
    """Intersection of two convex counter-clockwise polygons (Sutherland-Hodgman)."""
    out = poly
    for a, b in zip(window, np.roll(window, -1, axis=0), strict=True):
        if len(out) == 0:
            return None
        e = b - a
        side = e[0] * (out[:, 1] - a[1]) - e[1] * (out[:, 0] - a[0])  # >= 0: inside
        nxt = []
        for k in range(len(out)):
            p, q = out[k], out[(k + 1) % len(out)]
            sp, sq = side[k], side[(k + 1) % len(out)]
            if sp >= 0:
                nxt.append(p)
            if (sp >= 0) != (sq >= 0):
                nxt.append(p + (q - p) * (sp / (sp - sq)))
        out = np.array(nxt).reshape(-1, 2)
    return _hull(out) if len(out) >= 3 else None


class ChainFilter:
    """Filter ``[vx, vy, engage]`` actions of a plan's attacker (see the module docstring)."""

    def __init__(self, plan: Plan, margin: float = MARGIN, sides: int = SIDES) -> None:
        self.layout = AttackerView.of(plan)
        self.margin, self.sides = margin, sides
        self._regroups: dict[tuple, Array | None] = {}
        compiled = compile_plan(plan)
        self.step = compiled.step_length
        self.obstacles = compiled.obstacle_set
        T, n = compiled.horizon, compiled.n_robots
        ev_t, ev_c, ev_r = compiled.events.time, compiled.event_centres, compiled.events.radius
        #: per robot and step: the index of the next check in ``sets[i]`` (-1: none)
        self.next = np.full((n, T + 1), -1, dtype=np.int64)
        #: per robot: check times and the feasible-set polygons (None: nothing feasible)
        self.times: list[NDArray[np.int64]] = []
        self.sets: list[list[Array | None]] = []
        for i in range(n):
            times = sorted(set(ev_t[i][ev_t[i] >= 0].tolist()))
            polys: list[Array | None] = [None] * len(times)
            after: Array | None = None
            for k in range(len(times) - 1, -1, -1):
                here: Array | None = None
                for j in np.flatnonzero(ev_t[i] == times[k]):  # the checks at this step
                    d = disk_polygon(ev_c[i, j], max(float(ev_r[i, j]) - margin, 0.0), sides)
                    here = d if here is None else clip(here, d)
                    if here is None:
                        break
                if here is not None and k + 1 < len(times):
                    if after is None:
                        here = None
                    else:
                        grown = minkowski_disk(after, self.step * (times[k + 1] - times[k]), sides)
                        here = None if grown is None else clip(here, grown)
                polys[k] = after = here
            self.times.append(np.array(times, dtype=np.int64))
            self.sets.append(polys)
            for t in range(T + 1):
                later = np.flatnonzero(self.times[i] > t)
                self.next[i, t] = later[0] if len(later) else -1

    def _regroup_set(self, i: int, t_r: int, centre: Array, radius: float) -> Array | None:
        """The feasible set of a regroup check of robot ``i`` at ``t_r`` (disk ``centre``,
        ``radius``): the disk, the planned checks at ``t_r`` and the rest of the planned chain
        after ``t_r`` (the realized chain of :mod:`secenv.runtime`)."""
        key = (i, t_r, round(float(centre[0]), 9), round(float(centre[1]), 9), float(radius))
        if key in self._regroups:
            return self._regroups[key]
        here = disk_polygon(centre, max(radius - self.margin, 0.0), self.sides)
        times = self.times[i]
        at = np.flatnonzero(times == t_r)
        later = np.flatnonzero(times > t_r)
        if len(at):
            planned = self.sets[i][int(at[0])]  # checks at t_r and everything after
            here = None if planned is None else clip(here, planned)
        elif len(later):
            m = int(later[0])
            after = self.sets[i][m]
            grown = (
                None
                if after is None
                else minkowski_disk(after, self.step * (times[m] - t_r), self.sides)
            )
            here = None if grown is None else clip(here, grown)
        self._regroups[key] = here
        return here

    def upcoming(self, obs: Array) -> tuple[NDArray[np.int64], list[Array | None], Array]:
        """The next check of each entry's realized chain: ``index (B,)`` into the returned
        feasible sets and their check times (-1: no check left, or no compromised robot).

        Planned chain, or while the robot is away for an online task (the observation's
        deviation block) its regroup check followed by the planned chain after it."""
        lay = self.layout
        comp = lay.compromised(obs)
        has = comp >= 0
        t = np.clip(lay.time(obs), 0, self.next.shape[1] - 1)
        i_all = np.maximum(comp, 0)
        m_all = np.where(has, self.next[i_all, t], -1)
        away, t_r, centre, radius = lay.deviation(obs)
        away &= has
        index = np.full(len(obs), -1, dtype=np.int64)
        polys: list[Array | None] = []
        times: list[int] = []
        planned = (m_all >= 0) & ~away
        if planned.any():
            keys = i_all * (self.next.max(initial=0) + 2) + m_all
            uniq, inv = np.unique(keys[planned], return_inverse=True)
            for key in uniq:
                i, m = divmod(int(key), int(self.next.max(initial=0) + 2))
                polys.append(self.sets[i][m])
                times.append(int(self.times[i][m]))
            index[planned] = inv.reshape(-1)
        for b in np.flatnonzero(away):
            polys.append(self._regroup_set(int(i_all[b]), int(t_r[b]), centre[b], radius[b]))
            times.append(int(t_r[b]))
            index[b] = len(polys) - 1
        return index, polys, np.array(times, dtype=np.int64)

    def __call__(self, obs: Array, action: Array) -> Array:
        """Actions whose commands keep every later check of the compromised robot passable."""
        obs = np.atleast_2d(obs)
        act = np.array(action, dtype=np.float64, copy=True).reshape(len(obs), 3)
        comp = self.layout.compromised(obs)
        has = comp >= 0
        if not has.any():
            return act
        L = self.step
        t = np.clip(self.layout.time(obs), 0, self.next.shape[1] - 1)
        x = self.layout.position(obs, comp)
        u0 = np.clip(act[:, :2], -1.0, 1.0)
        u0 = u0 / np.maximum(np.linalg.norm(u0, axis=1, keepdims=True), 1.0)
        u = u0.copy()
        target = x.copy()
        budget = np.zeros(len(obs))
        active = np.zeros(len(obs), dtype=bool)
        index, polys, times = self.upcoming(obs)
        for k, poly in enumerate(polys):  # one polygon per (robot, next check)
            if poly is None:
                continue  # no way to pass the rest of the chain: nothing to keep
            rows = np.flatnonzero(index == k)
            rho = L * (times[k] - t[rows] - 1).astype(float)
            xb = x[rows]
            p0 = xb + L * u0[rows]
            q = closest_point(poly, p0)
            d = np.linalg.norm(p0 - q, axis=1)
            out = d > rho
            p1 = q + rho[:, None] * (p0 - q) / np.maximum(d, 1e-300)[:, None]
            step_ok = np.linalg.norm(p1 - xb, axis=1) <= L * (1 + 1e-12)
            ub = u0[rows].copy()
            sel = out & step_ok
            ub[sel] = (p1[sel] - xb[sel]) / L
            far = out & ~step_ok  # straight at the nearest feasible point
            if far.any():
                qx = closest_point(poly, xb[far])
                gap = qx - xb[far]
                ub[far] = gap / np.maximum(np.linalg.norm(gap, axis=1), L)[:, None]
            u[rows] = ub
            target[rows] = closest_point(poly, xb + L * ub)
            budget[rows] = rho
            active[rows] = True
        if len(self.obstacles) and active.any():
            u, _ = certify_commands(x, u, target, budget, active, L, self.obstacles)
        act[:, :2] = np.where(has[:, None], u, act[:, :2])
        return act


class AimPrior:
    """Actions as offsets from the greedy attack (a policy prior).

    ``[ax, ay, e]`` becomes ``[dx + ax, dy + ay, 1 + e]`` with ``(dx, dy)`` the unit vector
    from the compromised robot to its *aim point*, so that a zero action is the greedy attack,
    engaged from the start; the policy learns where to deviate from it (another route, waiting:
    ``e <= -1``). The aim point is a point just inside a forbidden region: without a chain
    filter, the one nearest the robot; with one (``chain``), the one minimizing the robot's
    distance to it plus its distance to the feasible set of the next check, so the robot heads
    for the region it can visit and still pass its checks, not merely the nearest one (on a
    generated plan whose nearest region was out of reach the nearest-point prior reached 29%
    undetected against the oracle's 70%, in 5 of 5 seeds). Applied before the filter, it is
    part of the policy.
    """

    def __init__(self, plan: Plan, chain: ChainFilter | None = None) -> None:
        self.layout = AttackerView.of(plan)
        self.chain = chain
        pts = []
        for poly in plan.scenario.forbidden_polygons():
            v = poly.vertices
            c = v.mean(axis=0)
            e = np.roll(v, -1, axis=0) - v
            edge = v[:, None] + np.linspace(0, 1, 8, endpoint=False)[None, :, None] * e[:, None]
            ring = edge.reshape(-1, 2)
            pts.append(np.concatenate([c + 0.95 * (ring - c), c[None]]))
        #: candidate aim points, just inside each region's outline, and its centroid
        self.points = np.concatenate(pts) if pts else np.zeros((0, 2))
        self._gaps: dict[tuple[int, int], Array | None] = {}

    def _gap(self, poly: Array | None) -> Array | None:
        """Distances of the aim points to a feasible set (cached by the set's identity; the
        chain filter keeps every set it returns)."""
        key = id(poly)
        if key not in self._gaps:
            self._gaps[key] = (
                None
                if poly is None
                else np.linalg.norm(self.points - closest_point(poly, self.points), axis=1)
            )
        return self._gaps[key]

    def target(self, obs: Array) -> tuple[Array, Array]:
        """Aim points ``(B, 2)`` and their scores ``(B,)``: the path length robot -> aim
        point -> feasible set of the next check of the realized chain (without a chain
        filter, or past the last check, robot -> aim point only)."""
        lay = self.layout
        comp = lay.compromised(obs)
        x = lay.position(obs, comp)
        if not len(self.points):
            return x.copy(), np.full(len(obs), np.inf)
        if self.chain is None:
            off = lay.forbidden_offsets(obs)  # (B, F, 2)
            dist = np.linalg.norm(off, axis=2)
            k = np.argmin(dist, axis=1)
            rows = np.arange(len(obs))
            return x + off[rows, k], dist[rows, k]
        index, polys, _ = self.chain.upcoming(obs)
        score = np.linalg.norm(x[:, None] - self.points[None], axis=2)  # (B, K)
        for k, poly in enumerate(polys):
            gap = self._gap(poly)
            if gap is None:
                continue
            score[index == k] += gap[None]
        k = np.argmin(score, axis=1)
        return self.points[k], score[np.arange(len(obs)), k]

    def aim(self, obs: Array) -> Array:
        """Unit vectors ``(B, 2)`` towards the aim points."""
        comp = self.layout.compromised(obs)
        d = self.target(obs)[0] - self.layout.position(obs, comp)
        return d / np.maximum(np.linalg.norm(d, axis=1, keepdims=True), 1e-9)

    def __call__(self, obs: Array, action: Array) -> Array:
        obs = np.atleast_2d(obs)
        act = np.array(action, dtype=np.float64, copy=True).reshape(len(obs), 3)
        if self.layout.n_forbidden == 0:
            return act
        act[:, :2] = self.aim(obs) + np.clip(act[:, :2], -1.0, 1.0)
        act[:, 2] = 1.0 + np.clip(act[:, 2], -1.0, 1.0)
        return act


class Composed:
    """Several action maps applied in order (each ``(obs, action) -> action``)."""

    def __init__(self, *maps) -> None:
        self.maps = maps

    def __call__(self, obs: Array, action: Array) -> Array:
        for f in self.maps:
            action = f(obs, action)
        return action
