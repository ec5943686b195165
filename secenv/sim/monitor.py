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

import functools
from collections.abc import Callable
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray

from secenv.plan import CHECK_TOL, Plan, accepted

__all__ = ["CHECK_TOL", "Alarm", "DueEvents", "EventTable", "Failures", "check_events"]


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
    """``K`` events as arrays ready for a batch: every event of a plan sorted by step, then
    robot-major (:attr:`EventTable.due_all`), or the slice due at one step."""

    robot: NDArray[np.int64]  # (K,)
    event: NDArray[np.int64]  # (K,) index in the robot's chain
    centre_robot: NDArray[np.int64]  # (K,) the verifier for coobs/regroup, else 0
    pair: NDArray[np.bool_]  # (K,) coobs/regroup (the centre is the verifier)
    fixed: NDArray[np.float64]  # (K, 2) the fixed centre of camera/base events, else 0
    limit: NDArray[np.float64]  # (K,) the accepted radius (secenv.plan.accepted)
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

    #: kinds, verifier names and radii as nested Python lists ``[robot][event]`` (readable
    #: alarms without numpy scalars)
    event_lists: tuple[list[list[str]], list[list[str]], list[list[float]]]
    #: every event sorted by step, then robot-major; those of step ``t`` (``0..T``) are rows
    #: ``due_start[t]:due_start[t + 1]``
    due_all: DueEvents
    due_start: NDArray[np.int64]  # (T+2,)

    def due(self, t: int) -> DueEvents | None:
        """The events due at step ``t`` (``None``: none, and past the horizon)."""
        if not 0 <= t < len(self.due_start) - 1 or self.due_start[t] == self.due_start[t + 1]:
            return None
        rows = slice(int(self.due_start[t]), int(self.due_start[t + 1]))
        return DueEvents._make(a[rows] for a in self.due_all)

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
            (kind.tolist(), vname.tolist(), radius.tolist()),
            *_due(time, verifier, centre, radius, plan.scenario.horizon),
        )


def _due(
    time: NDArray[np.int64],
    verifier: NDArray[np.int64],
    centre: NDArray[np.float64],
    radius: NDArray[np.float64],
    horizon: int,
) -> tuple[DueEvents, NDArray[np.int64]]:
    """Every event of padded event arrays at steps ``0..horizon``, sorted by step then
    robot-major, and where each step's rows start."""
    robot, event = np.nonzero((time >= 0) & (time <= horizon))  # robot-major
    order = np.argsort(time[robot, event], kind="stable")  # by step, robot-major within
    robot, event = robot[order], event[order]
    vi = verifier[robot, event]
    pair = vi >= 0
    due = DueEvents(
        robot=robot,
        event=event,
        centre_robot=np.maximum(vi, 0),
        pair=pair,
        fixed=np.ascontiguousarray(np.where(pair[:, None], 0.0, centre[robot, event])),
        limit=accepted(radius[robot, event]),
        watcher=np.where(pair, vi, -2),
    )
    start = np.searchsorted(time[robot, event], np.arange(horizon + 2)).astype(np.int64)
    for a in (*due, start):
        a.flags.writeable = False
    return due, start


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


_NO_ROWS = np.zeros(0, dtype=np.int64)
_NO_ROWS.flags.writeable = False
_NO_DISTANCES = np.zeros(0)
_NO_DISTANCES.flags.writeable = False


def _no_failures(table: EventTable, d_max: float) -> Failures:
    """An empty :class:`Failures` (its arrays are shared and read-only)."""
    return Failures(table, d_max, _NO_ROWS, _NO_ROWS, _NO_ROWS, _NO_ROWS, _NO_DISTANCES)


@functools.cache
def _kernel() -> Callable[..., tuple]:
    """The compiled event check, imported on first use (numba is a heavy import)."""
    from secenv.sim.kernels import failed_events

    return failed_events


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
    due = table.due_all
    b, k, dist = _kernel()(
        table.due_start,
        due.robot,
        due.centre_robot,
        due.pair,
        due.fixed,
        due.limit,
        due.watcher,
        np.asarray(pos, dtype=np.float64),
        np.asarray(t, dtype=np.int64),
        np.asarray(compromised, dtype=np.int64),
    )
    if len(b):
        out = Failures(table, d_max, b, due.robot[k], due.event[k], t[b], dist)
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
    watch_fail = np.isfinite(nearest) & (nearest > accepted(d_max))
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
