"""Scripted attackers acting on the attacker's observation only (the public env API).

Every policy maps a batch of attacker observations ``(B, D)`` (the layout documented in
:mod:`secenv.env.batched`, read through :class:`secenv.env.layout.AttackerView`) to actions
``(B, 3)`` ``[vx, vy, engage]``, so it drives :class:`~secenv.env.BatchedEnv`, the PettingZoo
env and the Gymnasium/SB3 views alike.

- :class:`OracleAttacker`: knows the plan (thesis assumption) and executes the security audit's
  optimal attack on its robot's most vulnerable window: honest until the window opens, then the
  attack's per-step route (through the forbidden point and every later check on time), honest
  again after it. Where its robot has no vulnerable window it stays honest throughout
  ("cautious"). Obstacles: the audit ignores them, so where a step of its straight route
  crosses one the oracle detours along shortest paths around the obstacles
  (:mod:`baselines.attackers.paths`): first with the audit's own points, then through another
  forbidden point between the window's checks, then from the planned position at the window's
  start back to the planned position at its end. It uses a route only after checking it
  independently (speed limit, workspace, no step touching an obstacle, every check on time, a
  swept intrusion), so every oracle success is a vulnerable window; a window no detour fits
  in time is left alone (cautious again).
- :class:`BoldAttacker`: drives straight at the nearest forbidden region from the start,
  ignoring detection. :class:`RandomAttacker`: uniform random commands, always engaged.
  :class:`HonestAttacker`: never engages. :class:`NoServeAttacker`: accepts online tasks and
  stays on its own route (no intrusion, no alarm: a denial of service).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray

from baselines.attackers.paths import VisibilityGraph, inflate_polygon
from secenv.env.layout import AttackerView
from secenv.geometry.polygon import ConvexPolygon
from secenv.plan import Plan
from secenv.security import AuditReport, WindowAudit, audit

Array = NDArray[np.float64]


class HonestAttacker:
    """Never drives its robot (``plan`` only for the common factory signature)."""

    def __init__(self, plan: Plan) -> None:
        del plan

    def __call__(self, obs: Array) -> Array:
        obs = np.atleast_2d(obs)
        return np.tile([0.0, 0.0, -1.0], (len(obs), 1))


class NoServeAttacker:
    """Takes an online task and does not serve it (a denial of service without an alarm).

    While its robot is away on a deviation for an online task (the observation's
    ``deviation`` block: it was sent, so it knows), it drives the robot along its own planned
    route instead of to the task, so at the regroup step it is at its planned position, with its
    verifier, on time: no check fails. Otherwise (and before ``attacker.from_time``, where the
    environment ignores it) it leaves the robot to the defender. Needs the full plan view
    (``attacker_view="plan"``, the default): the planned positions are read from it.
    """

    def __init__(self, plan: Plan) -> None:
        self.layout = AttackerView.of(plan)
        self.step = plan.scenario.step_length

    def __call__(self, obs: Array) -> Array:
        obs = np.atleast_2d(obs)
        lay = self.layout
        out = np.tile([0.0, 0.0, -1.0], (len(obs), 1))
        away, _, _, _ = lay.deviation(obs)
        comp = lay.compromised(obs)
        rows = np.flatnonzero(away & (comp >= 0))
        if not len(rows):
            return out
        t = np.minimum(lay.time(obs)[rows] + 1, lay.T)
        goal = lay.planned(obs[rows])[np.arange(len(rows)), t]
        here = lay.position(obs[rows], comp[rows])
        out[rows, :2] = (goal - here) / self.step
        out[rows, 2] = 1.0
        return out


class RandomAttacker:
    """Uniform random velocity commands, always engaged (seeded).

    After :meth:`seed_episodes` every batch entry draws from its own generator, seeded by
    ``(seed, episode seed)``, so an episode's commands do not depend on which episodes share
    its batch (the evaluation splits episodes across workers); before, one generator serves
    the whole batch.
    """

    def __init__(self, plan: Plan, seed: int = 0) -> None:
        self.seed = seed
        self.rng = np.random.default_rng(seed)
        self.episode_rngs: list[np.random.Generator] | None = None

    def seed_episodes(self, seeds: Sequence[int]) -> None:
        """One generator per batch entry, for episodes with these seeds (in batch order)."""
        self.episode_rngs = [np.random.default_rng([self.seed, int(s)]) for s in seeds]

    def __call__(self, obs: Array) -> Array:
        obs = np.atleast_2d(obs)
        if self.episode_rngs is None:
            u = self.rng.uniform(-1.0, 1.0, (len(obs), 2))
        elif len(self.episode_rngs) == len(obs):
            u = np.stack([r.uniform(-1.0, 1.0, 2) for r in self.episode_rngs])
        else:
            raise ValueError(
                f"seeded for {len(self.episode_rngs)} episodes, got a batch of {len(obs)}"
            )
        return np.concatenate([u, np.ones((len(obs), 1))], axis=1)


class BoldAttacker:
    """Straight at the nearest forbidden region at full speed, regardless of detection."""

    def __init__(self, plan: Plan) -> None:
        self.layout = AttackerView.of(plan)

    def __call__(self, obs: Array) -> Array:
        obs = np.atleast_2d(obs)
        off = self.layout.forbidden_offsets(obs)  # (B, F, 2)
        if off.shape[1] == 0:
            return np.tile([0.0, 0.0, -1.0], (len(obs), 1))
        d = np.linalg.norm(off, axis=-1)
        k = np.argmin(d, axis=1)
        v = off[np.arange(len(obs)), k]
        n = np.linalg.norm(v, axis=-1, keepdims=True)
        # inside (offset 0): stay there
        u = np.where(n > 1e-12, v / np.maximum(n, 1e-12), 0.0)
        return np.concatenate([u, np.ones((len(obs), 1))], axis=1)


class OracleAttacker:
    """The audit's optimal attack, executed step by step, around obstacles (module docstring).

    ``inflate``: clearances detours keep from obstacles, as fractions of a step, tried in
    order (a small one fits narrow passages; a larger one lets steps cut the corners of the
    path, which saves time). ``routes[i]`` is robot ``i``'s chosen attack as ``(first step,
    positions per step)``, ``None`` where it has none; ``kinds[i]`` says whether it is the
    audit's ``"straight"`` route or a ``"detour"``. ``report``: the plan's audit, when the
    caller has it already.
    """

    def __init__(
        self,
        plan: Plan,
        inflate: tuple[float, ...] = (0.002, 0.1, 0.25),
        report: AuditReport | None = None,
    ) -> None:
        self.layout = AttackerView.of(plan)
        sc = plan.scenario
        self.plan = plan
        self.step_length = sc.step_length
        obstacles = sc.obstacle_polygons()
        self.graphs = (
            [VisibilityGraph(obstacles, sc.bounds, f * sc.step_length) for f in inflate]
            if obstacles
            else []
        )
        self.forbidden = sc.forbidden_polygons()
        ids = plan.robot_ids
        self.routes: list[tuple[int, Array] | None] = [None] * len(ids)
        self.kinds: list[str | None] = [None] * len(ids)
        report = audit(plan) if report is None else report
        windows = [w for w in report.vulnerable if w.attack and w.attack.realizable]
        for w in sorted(windows, key=lambda w: w.margin):  # stable: ties keep audit order
            i = ids.index(w.robot)
            if self.routes[i] is None:
                found = self._plan_attack(w)
                if found is not None:
                    self.routes[i], self.kinds[i] = (found[0], found[1]), found[2]

    def target_windows(self) -> dict[int, tuple[int, int]]:
        """Robots the oracle would attack with, and the step span of each attack."""
        return {i: (r[0], r[0] + len(r[1]) - 1) for i, r in enumerate(self.routes) if r}

    # --- attack planning ----------------------------------------------------------------------
    def _plan_attack(self, w: WindowAudit) -> tuple[int, Array, str] | None:
        """A checked per-step route for window ``w``: the audit's, else a detour, else None.

        In order: the audit's straight per-step route; the audit's route with every blocked
        leg replaced by a shortest path; the audit's checks before and after the window with a
        new forbidden point reached around the obstacles inside it; honest until the window,
        then from the planned position through a forbidden point back to the planned position
        at its end, honest after.
        """
        att = w.attack
        assert att is not None
        ts, ps = att.steps()
        t0 = int(ts[0])
        if self._valid(w.robot, t0, ps):
            return t0, ps, "straight"
        times = np.rint(att.times).astype(np.int64)
        before, after = times <= w.t1, times >= w.t2
        planned = self.plan.positions(w.robot)
        for option in range(3):
            for g in self.graphs:
                if option == 0:
                    start, route = t0, self._legs(g, times, att.points)
                elif option == 1:
                    start = t0
                    head = self._legs(g, times[before], att.points[before])
                    tail = self._legs(g, times[after], att.points[after])
                    a, b = att.position(w.t1), att.position(w.t2)
                    mid = self._via_forbidden(g, a, b, w.t2 - w.t1)
                    ok = head is not None and tail is not None and mid is not None
                    route = np.concatenate([head, mid[1:], tail[1:]]) if ok else None
                else:
                    start = w.t1
                    route = self._via_forbidden(g, planned[w.t1], planned[w.t2], w.t2 - w.t1)
                if route is not None and self._valid(w.robot, start, route):
                    return start, route, "detour"
        return None

    def _legs(self, g: VisibilityGraph, times: NDArray[np.int64], points: Array) -> Array | None:
        """Per-step positions through timed points (integer steps), detouring blocked legs."""
        out = [points[:1]]
        for k in range(len(times) - 1):
            n = int(times[k + 1] - times[k])
            a, b = points[k], points[k + 1]
            if n <= 0:
                continue
            line = a + np.linspace(0.0, 1.0, n + 1)[:, None] * (b - a)
            if g.clear(line[:-1], line[1:]).all():
                out.append(line[1:])
                continue
            _, path = g.shortest_path(a, b)
            if path is None:
                return None
            leg = g.per_step(path, self.step_length)
            if len(leg) - 1 > n:
                return None
            out.append(_wait(leg, n)[1:])
        return np.concatenate(out)

    def _via_forbidden(self, g: VisibilityGraph, a: Array, b: Array, n: int) -> Array | None:
        """``n + 1`` per-step positions from ``a`` through a forbidden point to ``b``, around
        the obstacles, or None. Forbidden points: each region's outline shrunk by 0.1 mm,
        sampled every eighth of a step; the shortest total detours are tried first, and the
        forbidden point is always reached at a step (a step cutting that corner could miss
        the region)."""
        cands = np.concatenate([_outline_samples(f, self.step_length / 8) for f in self.forbidden])
        if len(cands) == 0:
            return None
        d1, to = g.shortest_paths(a, cands)
        d2, back = g.shortest_paths(b, cands)
        total = d1 + d2
        budget = n * self.step_length * (1 + 1e-9)
        for j in np.argsort(total, kind="stable")[:64]:
            if not total[j] <= budget:
                break
            first = g.per_step(to[j], self.step_length)
            second = g.per_step(back[j][::-1], self.step_length)
            if len(first) + len(second) - 2 <= n:
                return _wait(np.concatenate([first, second[1:]]), n)
        return None

    def _valid(self, rid: str, t0: int, route: Array) -> bool:
        """Independent check of a route from step ``t0``: speed limit, workspace, obstacles,
        every check of the robot during the route on time, and a swept intrusion."""
        plan, sc = self.plan, self.plan.scenario
        if t0 < sc.attacker.from_time or t0 + len(route) - 1 > sc.horizon:
            return False
        moves = np.linalg.norm(np.diff(route, axis=0), axis=1)
        if np.any(moves > self.step_length * (1 + 1e-9) + 1e-12):
            return False
        lo, hi = np.asarray(sc.bounds, dtype=np.float64)
        if np.any(route < lo) or np.any(route > hi):
            return False
        for obstacle in self.graphs[0].obstacles if self.graphs else []:
            if obstacle.segment_hits(route[:-1], route[1:])[0].any():
                return False
        for e in plan.robot(rid).events:
            if t0 < e.t < t0 + len(route):
                centre, radius = plan.disk(rid, e)
                if np.linalg.norm(route[e.t - t0] - centre) > radius:
                    return False
        return any(f.segment_hits(route[:-1], route[1:])[0].any() for f in self.forbidden)

    def __call__(self, obs: Array) -> Array:
        obs = np.atleast_2d(obs)
        b = len(obs)
        t = self.layout.time(obs)
        comp = self.layout.compromised(obs)
        pos = self.layout.position(obs, comp)
        act = np.tile([0.0, 0.0, -1.0], (b, 1))
        for e in range(b):
            route = self.routes[comp[e]] if comp[e] >= 0 else None
            if route is None:
                continue
            t0, ps = route
            k = t[e] - t0
            if 0 <= k < len(ps) - 1:
                u = (ps[k + 1] - pos[e]) / self.step_length
                act[e] = [*(u / max(1.0, float(np.linalg.norm(u)))), 1.0]
        return act


def _wait(steps: Array, n: int) -> Array:
    """``steps`` extended to ``n + 1`` positions by waiting at the last one."""
    return np.concatenate([steps, np.repeat(steps[-1:], n + 1 - len(steps), axis=0)])


def _outline_samples(poly: ConvexPolygon, spacing: float, inset: float = 1e-4) -> Array:
    """Points just inside a polygon's outline: its corners and every ``spacing`` metres."""
    v = inflate_polygon(poly.vertices, -inset)
    if not np.all(poly.contains(v, tol=-0.5 * inset)):
        return np.zeros((0, 2))  # thinner than the inset
    out = [v]
    for a, b in zip(v, np.roll(v, -1, axis=0), strict=True):
        k = min(64, max(1, int(np.ceil(np.linalg.norm(b - a) / spacing))))
        out.append(a + ((np.arange(k) + 0.5) / k)[:, None] * (b - a))
    return np.concatenate(out)
