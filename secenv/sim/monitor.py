"""CE monitor: checks every verification event of every robot at its step (batched).

Each robot's chain of events is flattened into padded arrays ``(N, E)`` once per plan. At step
``t`` every event with time ``t`` is checked against the robots' *actual* positions:

* ``coobs`` / ``regroup``: the robot is within ``d_max`` of its verifier. The verifier reports
  the observation; a compromised verifier lies in its own favour and never reports a failure, so
  such an event can only fail while the verifier is honest (the honest robot's own check of the
  compromised one is a separate event, which does fail).
* ``camera``: within the camera's range of the camera.
* ``start`` / ``goal``: within the base radius (0 at the start, ``goal_radius`` at the goal).

A failed check raises an alarm naming robot, event and distance. Option ``team_watch``: at
every step, robots of one team that the plan puts within ``d_max`` of each other (*planned
companions*: team-mates on one trajectory, a cross-trajectory robot while it rides its own
team's trajectory) vouch for each other, so a compromised robot that leaves them is caught at
once. A robot fails the team check when it has an honest companion present and its nearest one
is farther than ``d_max``. Robots away on a deviation (:mod:`secenv.runtime`) neither vouch nor
are vouched for: their departure and regroup checks cover them, and a robot whose companions
are all away has nobody to fail.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray

from secenv.geometry.vectors import norm2
from secenv.plan import Plan

#: Slack (m) on every distance check: plans come from numerical optimizers.
CHECK_TOL = 1e-6


@dataclass(frozen=True)
class Alarm:
    """A failed verification: which batch entry, step, robot and event, and how far off."""

    batch: int
    t: int
    robot: str
    event: int
    kind: str
    verifier: str
    distance: float
    allowed: float


class DueEvents(NamedTuple):
    """The ``K`` events due at one step, robot-major, as arrays ready for a batch."""

    robot: NDArray[np.int64]  # (K,)
    event: NDArray[np.int64]  # (K,) index in the robot's chain
    centre_robot: NDArray[np.int64]  # (K,) the verifier for coobs/regroup, else 0
    pair: NDArray[np.float64]  # (K, 1) 1.0 for coobs/regroup (centre: the verifier), else 0.0
    fixed: NDArray[np.float64]  # (K, 2) the fixed centre of camera/base events, else 0
    limit: NDArray[np.float64]  # (K,) radius + CHECK_TOL
    watcher: NDArray[np.int64]  # (K,) the verifier for coobs/regroup, else -2 (never a robot)


@dataclass(frozen=True)
class EventTable:
    """Padded event arrays ``(N, E)`` of a plan, robots in ``plan.robots`` order."""

    robots: tuple[str, ...]
    time: NDArray[np.int64]  # -1 = padding
    kind: NDArray[np.str_]
    verifier: NDArray[np.int64]  # robot index for coobs/regroup, -1 otherwise
    verifier_name: NDArray[np.str_]
    centre: NDArray[np.float64]  # fixed centre for camera/base events
    radius: NDArray[np.float64]
    team: NDArray[np.int64]  # (N,)
    #: ``companions[t, i, j]``: j is i's team-mate and planned within ``d_max`` of it at t
    companions: NDArray[np.bool_]  # (T+1, N, N)

    #: ``has_event[t]``: some event is due at step ``t`` (the last entry, False, stands for
    #: every later step)
    has_event: NDArray[np.bool_]
    #: kinds, verifier names and radii as nested Python lists ``[robot][event]`` (readable
    #: alarms without numpy scalars)
    event_lists: tuple[list[list[str]], list[list[str]], list[list[float]]]
    #: the events due at each step ``0..T`` (``None``: none), robot-major
    due_by_t: tuple[DueEvents | None, ...]

    def due(self, t: int) -> DueEvents | None:
        """The events due at step ``t`` (``None``: none, and past the horizon)."""
        return self.due_by_t[t] if 0 <= t < len(self.due_by_t) else None

    @classmethod
    def from_plan(cls, plan: Plan, reference: NDArray[np.float64] | None = None) -> EventTable:
        """The table of ``plan``; ``reference``: its planned positions ``(N, T+1, 2)`` when
        already stacked (the compiled plan passes its own)."""
        ids = plan.robot_ids
        n, e = len(ids), max(len(r.events) for r in plan.robots)
        time = np.full((n, e), -1, dtype=np.int64)
        kind = np.full((n, e), "", dtype=object)
        verifier = np.full((n, e), -1, dtype=np.int64)
        vname = np.full((n, e), "", dtype=object)
        centre = np.zeros((n, e, 2))
        radius = np.zeros((n, e))
        for i, r in enumerate(plan.robots):
            for j, ev in enumerate(r.events):
                time[i, j] = ev.t
                kind[i, j] = ev.kind
                vname[i, j] = ev.verifier
                c, rad = plan.disk(r.id, ev)
                radius[i, j] = rad
                if ev.kind in ("coobs", "regroup"):
                    verifier[i, j] = ids.index(ev.verifier)
                else:
                    centre[i, j] = c
        team = np.array([r.team for r in plan.robots], dtype=np.int64)
        if reference is None:
            reference = np.stack([plan.positions(r) for r in ids])
        ref = reference.transpose(1, 0, 2)  # (T+1, N, 2)
        near = np.linalg.norm(ref[:, :, None] - ref[:, None], axis=-1) <= plan.scenario.d_max
        mates = (team[:, None] == team[None, :]) & ~np.eye(n, dtype=bool)
        has_event = np.zeros(int(time.max(initial=0)) + 2, dtype=bool)
        has_event[time[time >= 0]] = True
        kind, vname = kind.astype(str), vname.astype(str)
        return cls(
            tuple(ids),
            time,
            kind,
            verifier,
            vname,
            centre,
            radius,
            team,
            near & mates[None],
            has_event,
            (kind.tolist(), vname.tolist(), radius.tolist()),
            tuple(
                _due(time, verifier, centre, radius, t) for t in range(plan.scenario.horizon + 1)
            ),
        )


def _due(
    time: NDArray[np.int64],
    verifier: NDArray[np.int64],
    centre: NDArray[np.float64],
    radius: NDArray[np.float64],
    t: int,
) -> DueEvents | None:
    """The events due at step ``t`` of padded event arrays (``None``: none)."""
    robot, event = np.nonzero(time == t)  # robot-major, as the batched path
    if not len(robot):
        return None
    vi = verifier[robot, event]
    pair = vi >= 0
    return DueEvents(
        robot=robot,
        event=event,
        centre_robot=np.maximum(vi, 0),
        pair=pair.astype(np.float64)[:, None],
        fixed=np.where(pair[:, None], 0.0, centre[robot, event]),
        limit=radius[robot, event] + CHECK_TOL,
        watcher=np.where(pair, vi, -2),
    )


@dataclass(frozen=True)
class Failures:
    """The failed checks of one step, one entry per failure (flat arrays).

    ``event`` is the event's index in the robot's chain, or ``-1`` for the per-step team
    check. Readable :class:`Alarm` objects are made only on demand (:meth:`alarms`): a batch
    of a thousand envs can fail hundreds of checks per step, and most callers only count them.
    """

    table: EventTable
    d_max: float
    batch: NDArray[np.int64]
    robot: NDArray[np.int64]
    event: NDArray[np.int64]
    t: NDArray[np.int64]
    distance: NDArray[np.float64]

    def __len__(self) -> int:
        return len(self.batch)

    def select(self, keep: NDArray[np.bool_]) -> Failures:
        """The failures where ``keep`` is set."""
        return Failures(
            self.table,
            self.d_max,
            self.batch[keep],
            self.robot[keep],
            self.event[keep],
            self.t[keep],
            self.distance[keep],
        )

    def alarms(self) -> list[Alarm]:
        """Readable alarms, ordered by batch entry, robot, then event (team check last)."""
        if not len(self.batch):
            return []
        tab, last = self.table, self.table.time.shape[1]
        kind, verifier, radius = tab.event_lists
        rows = sorted(
            zip(
                self.batch.tolist(),
                self.robot.tolist(),
                [last if ev < 0 else ev for ev in self.event.tolist()],
                self.t.tolist(),
                self.distance.tolist(),
                strict=True,
            )
        )
        out = []
        for b, r, ev, t, dist in rows:
            if ev == last:
                out.append(Alarm(b, t, tab.robots[r], -1, "team_watch", "team", dist, self.d_max))
            else:
                out.append(
                    Alarm(
                        b, t, tab.robots[r], ev, kind[r][ev], verifier[r][ev], dist, radius[r][ev]
                    )
                )
        return out


def _no_failures(table: EventTable, d_max: float) -> Failures:
    """The empty :class:`Failures` (one per table and ``d_max``; its arrays are read-only)."""
    cache = table.__dict__.setdefault("_no_failures", {})
    if d_max not in cache:
        empty = np.zeros(0, dtype=np.int64)
        empty.flags.writeable = False
        none = np.zeros(0)
        none.flags.writeable = False
        cache[d_max] = Failures(table, d_max, empty, empty, empty, empty, none)
    return cache[d_max]


def check_events(
    table: EventTable,
    pos: NDArray[np.float64],
    t: NDArray[np.int64],
    compromised: NDArray[np.int64],
    d_max: float,
    team_watch: bool = False,
    away: NDArray[np.bool_] | None = None,
) -> Failures:
    """Failed checks at the current steps.

    ``pos`` ``(B, N, 2)`` actual positions, ``t`` ``(B,)`` current step of each entry,
    ``compromised`` ``(B,)`` robot index or -1. Only the events due now are measured. With
    ``team_watch`` every robot (not ``away``) with an honest planned companion present (not
    ``away``) also fails when the nearest such companion is farther than ``d_max`` (event
    ``-1``; see the module docstring).
    """
    out = _no_failures(table, d_max)
    if not len(t):
        return out
    t0 = int(t[0])
    if len(t) == 1 or np.count_nonzero(t != t0) == 0:  # lockstep (a vector env reset together)
        due = table.due(t0)
        if due is not None:
            centre = pos.take(due.centre_robot, axis=1) * due.pair + due.fixed  # (B, K, 2)
            gap = pos.take(due.robot, axis=1) - centre
            dist = norm2(gap)  # (B, K)
            failed = (dist > due.limit) & (due.watcher != compromised[:, None])
            if np.count_nonzero(failed):
                b, k = failed.nonzero()
                out = Failures(table, d_max, b, due.robot[k], due.event[k], t[b], dist[b, k])
    elif np.count_nonzero(table.has_event[np.minimum(t, len(table.has_event) - 1)]):
        due = table.time[None] == t[:, None, None]  # (B, N, E)
        bi, ri, ei = np.nonzero(due)
        vi = table.verifier[ri, ei]
        pair = vi >= 0
        centre = np.where(pair[:, None], pos[bi, np.maximum(vi, 0)], table.centre[ri, ei])
        gap = pos[bi, ri] - centre
        dist = norm2(gap)
        honest_verifier = ~pair | (vi != compromised[bi])
        failed = honest_verifier & (dist > table.radius[ri, ei] + CHECK_TOL)
        if np.count_nonzero(failed):
            b = bi[failed]
            out = Failures(table, d_max, b, ri[failed], ei[failed], t[b], dist[failed])
    if not team_watch:
        return out
    n = pos.shape[1]
    pair_d = np.linalg.norm(pos[:, :, None, :] - pos[:, None, :, :], axis=-1)  # (B, N, N)
    comp = table.companions
    same = comp.take(np.minimum(t, len(comp) - 1), axis=0)  # (B, N, N)
    present = np.arange(n)[None, :] != compromised[:, None]  # (B, N) honest observers
    if away is not None:
        present = present & ~away
    mates = same & present[:, None, :]
    nearest = np.where(mates, pair_d, np.inf).min(axis=-1)  # (B, N)
    watch_fail = np.isfinite(nearest) & (nearest > d_max + CHECK_TOL)
    if away is not None:
        watch_fail &= ~away
    if not watch_fail.any():
        return out
    wb, wr = np.nonzero(watch_fail)
    return Failures(
        table,
        d_max,
        np.concatenate([out.batch, wb]),
        np.concatenate([out.robot, wr]),
        np.concatenate([out.event, np.full(len(wb), -1, dtype=np.int64)]),
        np.concatenate([out.t, t[wb]]),
        np.concatenate([out.distance, nearest[wb, wr]]),
    )
