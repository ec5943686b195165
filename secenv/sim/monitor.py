"""CE monitor: checks every verification event of every robot at its step (batched).

Each robot's chain of events is flattened into padded arrays ``(N, E)`` once per plan. At step
``t`` every event with time ``t`` is checked against the robots' *actual* positions:

* ``coobs`` / ``regroup``: the robot is within ``d_max`` of its verifier. The verifier reports
  the observation; a compromised verifier lies in its own favour and never reports a failure, so
  such an event can only fail while the verifier is honest (the honest robot's own check of the
  compromised one is a separate event, which does fail).
* ``camera``: within the camera's range of the camera.
* ``start`` / ``goal``: within the base radius (0 at the start, ``goal_radius`` at the goal).

A failed check raises an alarm naming robot, event and distance. Option ``team_watch``: robots
of one team within ``d_max`` of each other also vouch for each other at every step, so a
compromised robot that leaves its team-mates is caught at once.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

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

    @classmethod
    def from_plan(cls, plan: Plan) -> EventTable:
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
        return cls(
            tuple(ids), time, kind.astype(str), verifier, vname.astype(str), centre, radius, team
        )


def check_events(
    table: EventTable,
    pos: NDArray[np.float64],
    t: NDArray[np.int64],
    compromised: NDArray[np.int64],
    d_max: float,
    team_watch: bool = False,
) -> tuple[NDArray[np.bool_], NDArray[np.float64]]:
    """Failed checks at the current steps.

    ``pos`` ``(B, N, 2)`` actual positions, ``t`` ``(B,)`` current step of each entry,
    ``compromised`` ``(B,)`` robot index or -1. Returns ``failed`` ``(B, N, E)`` and the
    distances ``(B, N, E)``; with ``team_watch`` a column ``E`` is appended for the per-step
    team check (distance to the nearest honest team-mate, ``inf`` without team-mates).
    """
    due = table.time[None] == t[:, None, None]  # (B, N, E)
    is_pair = table.verifier >= 0
    vidx = np.where(is_pair, table.verifier, 0)
    centre = np.where(is_pair[None, ..., None], pos[:, vidx], table.centre[None])  # (B, N, E, 2)
    dist = np.linalg.norm(pos[:, :, None, :] - centre, axis=-1)
    honest_verifier = ~is_pair[None] | (vidx[None] != compromised[:, None, None])
    failed = due & honest_verifier & (dist > table.radius[None] + CHECK_TOL)
    if not team_watch:
        return failed, dist
    n = pos.shape[1]
    pair = np.linalg.norm(pos[:, :, None, :] - pos[:, None, :, :], axis=-1)  # (B, N, N)
    same = (table.team[:, None] == table.team[None, :]) & ~np.eye(n, dtype=bool)
    honest = np.arange(n)[None, :] != compromised[:, None]  # (B, N) as observers
    mates = same[None] & honest[:, None, :]
    nearest = np.where(mates, pair, np.inf).min(axis=-1)  # (B, N)
    watch_fail = np.isfinite(nearest) & (nearest > d_max + CHECK_TOL)
    return (
        np.concatenate([failed, watch_fail[..., None]], axis=-1),
        np.concatenate([dist, nearest[..., None]], axis=-1),
    )


def alarms_from(
    table: EventTable,
    failed: NDArray[np.bool_],
    dist: NDArray[np.float64],
    t: NDArray[np.int64],
    d_max: float,
) -> list[Alarm]:
    """Readable alarms for the failed checks of one step."""
    out = []
    e = table.time.shape[1]
    for bi, ri, ei in zip(*np.nonzero(failed), strict=True):
        if ei == e:  # team watch column
            out.append(
                Alarm(
                    int(bi),
                    int(t[bi]),
                    table.robots[ri],
                    -1,
                    "team_watch",
                    "team",
                    float(dist[bi, ri, ei]),
                    d_max,
                )
            )
        else:
            out.append(
                Alarm(
                    int(bi),
                    int(t[bi]),
                    table.robots[ri],
                    int(ei),
                    str(table.kind[ri, ei]),
                    str(table.verifier_name[ri, ei]),
                    float(dist[bi, ri, ei]),
                    float(table.radius[ri, ei]),
                )
            )
    return out
