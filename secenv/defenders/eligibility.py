"""Which online tasks a robot may serve without opening an attack window (Sec. 6.3).

Robot ``i`` of a team with spare robots may leave its route at the current step ``t_d`` for a
task, checked out and back by a team-mate ``v``, only if

1. the deviation is **certified** (:class:`secenv.runtime.DeviationTable`): some regroup step
   ``t_r`` exists such that every window of ``i``'s realized chain (last check passed ->
   departure, departure -> regroup, regroup -> next planned event) misses every forbidden
   region with the sensing-radius slack, ``i`` owes no check to another robot before ``t_r``,
   and ``i`` and ``v`` are planned together (within ``d_max``) at ``t_d`` and ``t_r``, so an
   honest robot passes both checks. This replaces the team-level regroup table of eq. (6.2),
   which leaves out the first window and treats cross-trajectory robots as if they rode the
   team trajectory; and
2. the robot can reach the task (within its radius) and be back on *its own* route on time:
   ``min over p in the task disk of |p_i(t_d) - p| + |p - p_i(t_r)| <= v_max dt (t_r - t_d)``.
   The straight legs through the best ``p`` must be clear of obstacles (a conservative test: a
   task behind an obstacle is declined rather than routed around it).

A team needs more than one robot: one keeps the trajectory task (the co-observations).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from secenv.plan import Plan
from secenv.runtime import Deviation, DeviationTable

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
    robot: str | None = None  # the robot that would leave
    verifier: str | None = None  # the team-mate that checks it out and back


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


def robot_eligibility(
    table: DeviationTable,
    robot: int,
    t: int,
    task: ArrayLike,
    radius: float = 0.0,
    verifiers: Sequence[int] | None = None,
    history: Sequence[Deviation] = (),
) -> Eligibility:
    """Can robot index ``robot`` leave at step ``t`` for a task at ``task`` (served within
    ``radius``), checked by one of ``verifiers`` (default: every team-mate), given its earlier
    deviations ``history``? The first verifier (in the given order) with the latest certified
    regroup step from which the task is reachable is chosen."""
    plan = table.plan
    sc = plan.scenario
    if not 0 <= t <= sc.horizon:
        raise ValueError(f"step {t} outside 0..{sc.horizon}")
    rid = table.ids[robot]
    team = plan.robot(rid).team
    if verifiers is None:
        verifiers = [v for v, r in enumerate(plan.robots) if r.team == team and v != robot]
    if not verifiers:
        return Eligibility(False, "no spare robot (a one-robot team keeps its trajectory)", t)
    task = np.asarray(task, dtype=np.float64)
    best: Eligibility | None = None
    for v in verifiers:
        t_r = table.latest_regroup(robot, v, t, history)
        if t_r < 0:
            continue
        start, back = table.positions[robot, t], table.positions[robot, t_r]
        length, p = _shortest_visit(start, task, float(radius), back)
        budget = sc.step_length * (t_r - t)
        point = (float(back[0]), float(back[1]))
        common = dict(robot=rid, verifier=table.ids[v], detour=length, budget=budget)
        if length > budget:
            e = Eligibility(
                False, "cannot reach the task and regroup in time", t, t_r, point, **common
            )
        else:
            blocked = next(
                (
                    obs.name
                    for obs in sc.obstacle_polygons()
                    if obs.segment_hits(np.stack([start, p]), np.stack([p, back]))[0].any()
                ),
                None,
            )
            if blocked is None:
                e = Eligibility(True, "eligible", t, t_r, point, **common)
            else:
                e = Eligibility(False, f"obstacle {blocked} in the way", t, t_r, point, **common)
        if e.eligible and (best is None or not best.eligible or e.t_regroup > best.t_regroup):
            best = e
        elif best is None:
            best = e
    if best is None:
        return Eligibility(False, "no certified regroup step for departing now", t, robot=rid)
    return best


def eligibility(
    plan: Plan,
    team: int,
    t: int,
    task: ArrayLike,
    radius: float = 0.0,
    table: DeviationTable | None = None,
) -> Eligibility:
    """Can some robot of ``team`` leave at step ``t`` for a task at ``task`` (any robot of the
    team, any team-mate as verifier, no earlier deviations)? ``table``: the plan's
    :class:`~secenv.runtime.DeviationTable` (built when not given; pass it to decide many
    tasks cheaply)."""
    sc = plan.scenario
    if not 1 <= team <= len(sc.teams):
        raise ValueError(f"team {team} does not exist (teams are 1..{len(sc.teams)})")
    if not 0 <= t <= sc.horizon:
        raise ValueError(f"step {t} outside 0..{sc.horizon}")
    members = [i for i, r in enumerate(plan.robots) if r.team == team]
    if len(members) < 2:
        return Eligibility(False, "no spare robot (a one-robot team keeps its trajectory)", t)
    table = DeviationTable(plan) if table is None else table
    out = [robot_eligibility(table, i, t, task, radius) for i in members]
    ok = [e for e in out if e.eligible]
    if ok:
        return max(ok, key=lambda e: e.t_regroup)
    with_step = [e for e in out if e.t_regroup >= 0]
    return with_step[0] if with_step else out[0]
