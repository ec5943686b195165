"""Which online tasks a sub-team may serve without opening an attack window (Sec. 6.3).

A robot of a team with spare robots may leave the reference at the current step ``t_d`` for a
task only if

1. the team's regroup table (:func:`secenv.security.regroup_table`, eq. 6.2, sensing-radius
   slack included) has a safe regroup step ``t_r`` for departing at ``t_d``: the region the
   robot could reach between leaving and being checked by its team-mates at ``t_r`` (and from
   there to the team's next event) misses every forbidden region; and
2. the robot can reach the task (within its radius) and still be at the regroup point
   ``q(t_r)`` on time: ``min over p in the task disk of |q(t_d) - p| + |p - q(t_r)| <=
   v_max dt (t_r - t_d)``. Such a task lies inside that window's reachability region, which is
   safe by 1. The straight legs through the best ``p`` must be clear of obstacles (a
   conservative test: a task behind an obstacle is declined rather than routed around it).

A team needs more than one robot: one keeps the trajectory task (the co-observations).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from secenv.plan import Plan
from secenv.security import regroup_table

Array = NDArray[np.float64]


@dataclass(frozen=True)
class Eligibility:
    """The decision for one (team, task, departure step), with the reason when declined."""

    eligible: bool
    reason: str
    t_depart: int
    t_regroup: int = -1
    regroup_point: tuple[float, float] | None = None
    detour: float = float("nan")  # length of the shortest depart -> task -> regroup path
    budget: float = float("nan")  # v_max dt (t_r - t_d)


#: Boundary samples of a task disk in :func:`_shortest_visit`.
_RING = np.stack(
    [
        np.cos(np.linspace(0, 2 * np.pi, 256, endpoint=False)),
        np.sin(np.linspace(0, 2 * np.pi, 256, endpoint=False)),
    ],
    axis=1,
)


def _shortest_visit(start: Array, task: Array, radius: float, back: Array) -> tuple[float, Array]:
    """``min over p in B(task, radius) of |start - p| + |p - back|`` and the minimizing ``p``.

    Exact when the segment ``start -> back`` passes through the disk (then the straight path
    is the shortest). Otherwise the minimum lies on the circle, and 256 points on it are
    tried: each is a real visiting point, so the length is never underestimated (the test
    stays conservative) and is off by at most ``radius (pi/256)^2``-order terms.
    """
    d = back - start
    s = float(np.clip(np.dot(task - start, d) / max(float(np.dot(d, d)), 1e-300), 0.0, 1.0))
    foot = start + s * d
    if np.linalg.norm(foot - task) <= radius:
        return float(np.linalg.norm(d)), foot
    if radius <= 0:
        return float(np.linalg.norm(start - task) + np.linalg.norm(task - back)), task
    ring = task + radius * _RING
    length = np.linalg.norm(ring - start, axis=1) + np.linalg.norm(ring - back, axis=1)
    k = int(np.argmin(length))
    return float(length[k]), ring[k]


def eligibility(
    plan: Plan,
    team: int,
    t: int,
    task: ArrayLike,
    radius: float = 0.0,
    table: NDArray[np.int64] | None = None,
) -> Eligibility:
    """Can ``team`` send a robot at step ``t`` to a task at ``task`` (served within ``radius``)?

    ``table`` is the team's regroup table (computed when not given; pass it to decide many
    tasks cheaply, as robots do with their stored table).
    """
    sc = plan.scenario
    if not 1 <= team <= len(sc.teams):
        raise ValueError(f"team {team} does not exist (teams are 1..{len(sc.teams)})")
    if not 0 <= t <= sc.horizon:
        raise ValueError(f"step {t} outside 0..{sc.horizon}")
    if sc.teams[team - 1].robots < 2:
        return Eligibility(False, "no spare robot (a one-robot team keeps its trajectory)", t)
    table = regroup_table(plan, team) if table is None else table
    t_r = int(table[t])
    if t_r < 0:
        return Eligibility(False, "no safe regroup step for departing now", t)
    q = plan.trajectories[team - 1]
    start, back = q[t], q[t_r]
    length, p = _shortest_visit(start, np.asarray(task, dtype=np.float64), float(radius), back)
    budget = sc.step_length * (t_r - t)
    point = (float(back[0]), float(back[1]))
    if length > budget:
        why = "cannot reach the task and regroup in time"
        return Eligibility(False, why, t, t_r, point, length, budget)
    for obs in sc.obstacle_polygons():
        if obs.segment_hits(np.stack([start, p]), np.stack([p, back]))[0].any():
            why = f"obstacle {obs.name} in the way"
            return Eligibility(False, why, t, t_r, point, length, budget)
    return Eligibility(True, "eligible", t, t_r, point, length, budget)
