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
2. the robot can reach the task (within its radius) and be back on *its own* route on time,
   on a route it can drive step by step (:func:`visit_route`): a step ``t_a`` in
   ``(t_d, t_r]`` and a point ``x`` of the task disk with
   ``|p_i(t_d) - x| <= v_max dt (t_a - t_d)`` and ``|x - p_i(t_r)| <= v_max dt (t_r - t_a)``,
   the two straight legs clear of obstacles and inside the workspace. Tasks are served at
   steps (a robot within the radius *at a step*), so this is the continuous test
   ``min over p in the disk of |p_i(t_d) - p| + |p - p_i(t_r)| <= v_max dt (t_r - t_d)``
   (reported as ``detour``) made exact for steps. It is conservative: a task behind an
   obstacle is declined rather than routed around it.

The route is the one the default robots drive (:class:`secenv.defenders.policy.
AssignmentDefender`): leave at ``t_d``, straight to ``x`` at constant speed, there at ``t_a``
(the task is served then), straight back at constant speed, at ``p_i(t_r)`` at ``t_r``. Every
point of it has ``|p - p_i(t_d)| + |p - p_i(t_r)| <= v_max dt (t_r - t_d)``, so it lies in the
reachable region of the certified window departure -> regroup: an honest robot on it can touch
no forbidden region, and it is at its own planned position at the regroup (its regroup check
and its planned events at ``t_r`` pass without the CBF filter).

A team needs more than one robot: one keeps the trajectory task (the co-observations).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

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
    route: Route | None = None  # the route it drives (eligible only)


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


#: How far inside every disk of :func:`visit_route` the chosen point lies (metres): float
#: rounding of the driven steps never takes it out of the task disk or over the speed limit.
ROUTE_SLACK = 1e-7


@dataclass(frozen=True)
class Route:
    """A visit of a task disk driven step by step (:func:`visit_route`): from ``start`` at
    ``t_depart`` straight to ``point`` at constant speed, there at step ``t_arrive``, straight
    to ``back`` at constant speed, there at ``t_regroup``."""

    start: tuple[float, float]
    point: tuple[float, float]
    back: tuple[float, float]
    t_depart: int
    t_arrive: int
    t_regroup: int

    @property
    def length(self) -> float:
        s, x, b = (np.asarray(p) for p in (self.start, self.point, self.back))
        return float(np.linalg.norm(x - s) + np.linalg.norm(b - x))

    def target(self, t: int) -> tuple[np.ndarray, int]:
        """Where the robot heads at step ``t`` and the step it must be there."""
        if t < self.t_arrive:
            return np.asarray(self.point), self.t_arrive
        return np.asarray(self.back), self.t_regroup

    def command(self, t: int, pos: Array, step_length: float) -> Array:
        """The normalized velocity for the step ``t -> t+1`` from ``pos``: constant speed
        along the current leg (norm <= 1 on the route; 0 once back)."""
        goal, due = self.target(t)
        return (goal - pos) / (step_length * max(due - t, 1))


def _circle_points(c1: Array, r1: Array, c2: Array, r2: Array) -> Array:
    """The (up to two) intersection points of circles ``(c1, r1)`` and ``(c2, r2)``, batched
    ``(..., 2, 2)``; NaN where the circles do not meet (or coincide)."""
    d_vec = c2 - c1
    d = np.linalg.norm(d_vec, axis=-1)
    with np.errstate(divide="ignore", invalid="ignore"):
        a = (r1**2 - r2**2 + d**2) / (2 * d)
        h = np.sqrt(r1**2 - a**2)
        u = d_vec / d[..., None]
    mid = c1 + a[..., None] * u
    perp = np.stack([-u[..., 1], u[..., 0]], axis=-1)
    pts = np.stack([mid + h[..., None] * perp, mid - h[..., None] * perp], axis=-2)
    return np.where(np.isfinite(pts), pts, np.nan)


#: Metres by which :func:`_triangle_clear` enlarges obstacles (rounding at their edges).
TOUCH = 1e-9


def _triangle_clear(a: Array, b: Array, c: Array, obstacles: Sequence[Any]) -> bool:
    """No (closed, convex) obstacle meets the triangle ``(a, b, c)``: its three sides miss
    every obstacle and no obstacle vertex lies inside it (a convex polygon that meets a
    triangle crosses a side, holds a corner of it, or has a vertex inside it; the corners lie
    on the sides). The whole triangle clear keeps the regroup point in sight from every point
    of the route, which the CBF filter's deadline barrier needs (:mod:`secenv.control.cbf`)."""
    starts, ends = np.stack([a, b, c]), np.stack([b, c, a])
    area = (b[0] - a[0]) * (c[1] - a[1]) - (b[1] - a[1]) * (c[0] - a[0])
    for obs in obstacles:
        # a side along an obstacle's edge touches it: TOUCH absorbs the rounding of that test
        if obs.segment_hits(starts, ends, TOUCH)[0].any():
            return False
        if abs(area) <= 1e-12:  # degenerate: the triangle is its sides
            continue
        v = np.asarray(obs.vertices, dtype=np.float64)
        side = [
            (q[0] - p[0]) * (v[:, 1] - p[1]) - (q[1] - p[1]) * (v[:, 0] - p[0])
            for p, q in ((a, b), (b, c), (c, a))
        ]
        sign = 1.0 if area > 0 else -1.0
        if np.any(np.all(np.stack(side) * sign >= 0.0, axis=0)):
            return False
    return True


def visit_route(
    start: ArrayLike,
    task: ArrayLike,
    radius: float,
    back: ArrayLike,
    t_depart: int,
    t_regroup: int,
    step_length: float,
    obstacles: Sequence[Any] = (),
    bounds: ArrayLike | None = None,
    latest: int | None = None,
) -> Route | None:
    """The earliest step-driven visit of the task disk ``B(task, radius)`` from ``start`` (at
    ``t_depart``) back to ``back`` (at ``t_regroup``) at speed at most ``step_length`` per
    step, or ``None``.

    For each arrival step ``t_a`` in ``(t_depart, t_regroup]`` the points the robot can be at
    then are the intersection of three disks: the task disk, ``B(start, L (t_a - t_d))`` and
    ``B(back, L (t_r - t_a))`` (each shrunk by :data:`ROUTE_SLACK`). A nonempty intersection of
    disks contains one of their centres or one of their pairwise boundary intersection points
    (a vertex of its boundary, or a whole disk), so trying those nine points is exact for the
    reach; of the points that fit, the first whose triangle ``(start, x, back)`` misses every
    obstacle (:func:`_triangle_clear`: the two legs, and the regroup point in sight all along)
    and that stays in ``bounds`` is taken, so obstacles make the test conservative, never
    wrong. ``latest``: the last step at which the disk counts (a task
    that expires then is still served at that step); no route arrives later.
    """
    s = np.asarray(start, dtype=np.float64)
    c = np.asarray(task, dtype=np.float64)
    b = np.asarray(back, dtype=np.float64)
    n = int(t_regroup) - int(t_depart)
    if n < 1:
        return None
    k = np.arange(1, n + 1, dtype=np.float64)  # steps of the first leg
    if latest is not None:
        k = k[: max(0, int(latest) - int(t_depart))]
    if not len(k):
        return None
    eps = ROUTE_SLACK
    centres = np.broadcast_to(np.stack([c, s, b]), (len(k), 3, 2))
    radii = np.stack(
        [
            np.full(len(k), max(float(radius) - eps, 0.0)),
            np.maximum(step_length * k - eps, 0.0),
            np.maximum(step_length * (n - k) - eps, 0.0),
        ],
        axis=1,
    )  # (n, 3)
    pairs = [(0, 1), (0, 2), (1, 2)]
    cand = [centres]
    for i, j in pairs:
        cand.append(_circle_points(centres[:, i], radii[:, i], centres[:, j], radii[:, j]))
    pts = np.concatenate(cand, axis=1)  # (n, 9, 2)
    dist = np.linalg.norm(pts[:, :, None, :] - centres[:, None, :, :], axis=-1)  # (n, 9, 3)
    fits = np.all(dist <= radii[:, None, :] + 1e-12, axis=-1) & np.isfinite(pts[..., 0])
    if bounds is not None:
        lo, hi = np.asarray(bounds, dtype=np.float64)
        fits &= np.all((pts >= lo) & (pts <= hi), axis=-1)
    for row, col in zip(*np.nonzero(fits), strict=True):
        x = pts[row, col]
        if obstacles and not _triangle_clear(s, x, b, obstacles):
            continue
        return Route(
            (float(s[0]), float(s[1])),
            (float(x[0]), float(x[1])),
            (float(b[0]), float(b[1])),
            int(t_depart),
            int(t_depart) + int(row) + 1,
            int(t_regroup),
        )
    return None


def robot_eligibility(
    table: DeviationTable,
    robot: int,
    t: int,
    task: ArrayLike,
    radius: float = 0.0,
    verifiers: Sequence[int] | None = None,
    history: Sequence[Deviation] = (),
    expire: int | None = None,
    earliest: bool = False,
) -> Eligibility:
    """Can robot index ``robot`` leave at step ``t`` for a task at ``task`` (served within
    ``radius``), checked by one of ``verifiers`` (default: every team-mate), given its earlier
    deviations ``history``? ``expire``: the task's expiry step (it must be reached by then;
    default: no expiry).

    The regroup step: by default the latest certified one (the thesis's choice, the most time
    for the detour); the first verifier (in the given order) with the latest such step from
    which the task is reachable is chosen. ``earliest=True``: the earliest certified step from
    which the task is reachable and left in time (the robot is back on its route, free for the
    next task and to verify, as soon as its visit allows; the verifier with the earliest such
    step is chosen)."""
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
    obstacles = table.obstacles
    best: Eligibility | None = None
    # the regroup steps at which some visit could fit (a lower bound of its length within the
    # budget): the earliest choice certifies only those, and only those get the exact test
    fits = _visit_may_fit(table, robot, t, task, float(radius))
    for v in verifiers:
        steps = (
            table.regroups(robot, v, t, history, earliest=True, within=fits)
            if earliest
            else table.regroups(robot, v, t, history, limit=1)
        )
        if earliest and not steps:  # no visit fits: the latest step says why
            steps = table.regroups(robot, v, t, history, limit=1)
        if steps:
            e = _first_route(
                table, robot, v, t, steps, fits, task, float(radius), expire, obstacles
            )
            if best is None or (
                e.eligible
                and (
                    not best.eligible
                    or (e.t_regroup < best.t_regroup if earliest else e.t_regroup > best.t_regroup)
                )
            ):
                best = e
    if best is None:
        return Eligibility(False, "no certified regroup step for departing now", t, robot=rid)
    return best


def _visit_may_fit(
    table: DeviationTable,
    robot: int,
    t: int,
    task: Array,
    radius: float,
) -> NDArray[np.bool_]:
    """Per regroup step ``t_r`` ``(T+1,)``: a lower bound of the length of every visit of the task
    disk from the robot's planned position at ``t`` back to its planned position there (the
    chord, and the two legs to the disk's centre less the radius twice) is within the budget
    ``v_max dt (t_r - t)``. Where it is not, no visit fits, and the exact test is skipped."""
    backs = table.positions[robot]
    start = backs[t]
    bound = np.maximum(
        np.linalg.norm(backs - start, axis=1),
        np.linalg.norm(task - start)
        + np.linalg.norm(backs - task, axis=1)
        - 2.0 * max(radius, 0.0),
    )
    return bound <= table.step * (np.arange(len(backs)) - t) + 1e-9


def _first_route(
    table: DeviationTable,
    robot: int,
    v: int,
    t: int,
    steps: Sequence[int],
    fits: NDArray[np.bool_],
    task: Array,
    radius: float,
    expire: int | None,
    obstacles: list,
) -> Eligibility:
    """The decision for the first regroup step of ``steps`` from which robot ``robot`` (checked
    by ``v``) can visit the task on a drivable route (only the steps ``fits`` (T+1,) keeps get
    the exact test); the last step's reason when none can."""
    sc = table.plan.scenario
    rid = table.ids[robot]
    tried = [int(s) for s in steps if fits[s]] or [int(steps[-1])]
    e: Eligibility | None = None
    for t_r in tried:
        start, back = table.positions[robot, t], table.positions[robot, t_r]
        length, p = _shortest_visit(start, task, float(radius), back)
        budget = sc.step_length * (t_r - t)
        point = (float(back[0]), float(back[1]))
        common: dict[str, Any] = dict(
            robot=rid, verifier=table.ids[v], detour=length, budget=budget
        )
        route = None
        if length <= budget:
            route = visit_route(
                start,
                task,
                float(radius),
                back,
                t,
                t_r,
                sc.step_length,
                obstacles,
                sc.bounds,
                expire,
            )
        if route is not None:
            e = Eligibility(True, "eligible", t, t_r, point, **common, route=route)
        elif length > budget:
            e = Eligibility(
                False, "cannot reach the task and regroup in time", t, t_r, point, **common
            )
        else:
            blocked = next(
                (obs.name for obs in obstacles if not _triangle_clear(start, p, back, [obs])),
                None,
            )
            why = (
                f"obstacle {blocked} in the way"
                if blocked is not None
                else "no step lands in the task disk in time (tasks are served at steps, "
                "before they expire)"
            )
            e = Eligibility(False, why, t, t_r, point, **common)
        if e.eligible:
            return e
    assert e is not None  # steps is not empty
    return e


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


def pair_visit(
    starts: ArrayLike,
    task: ArrayLike,
    radius: float,
    backs: ArrayLike,
    t_depart: int,
    t_regroup: int,
    step_length: float,
    obstacles: Sequence[Any] = (),
    bounds: ArrayLike | None = None,
    latest: int | None = None,
) -> tuple[Route, Route] | None:
    """The earliest step-driven visit of the task disk by an escort pair, or ``None``: two
    routes (:class:`Route`) from ``starts[k]`` at ``t_depart`` through one point ``x`` of the
    disk, both there at one step ``t_a``, back to ``backs[k]`` at ``t_regroup``.

    As :func:`visit_route` with five disks per arrival step (the task disk, each start's and
    each back point's reach), whose nonempty intersection holds one of their centres or of
    their pairwise boundary points. Two constant-speed legs that end (or start) at the same
    point at the same step are closest there: their gap shrinks linearly from
    ``|starts[0] - starts[1]|`` to 0 and grows linearly to ``|backs[0] - backs[1]|``, so a
    pair within ``d_max`` at both ends is within it at every step of the visit."""
    s = np.asarray(starts, dtype=np.float64).reshape(2, 2)
    c = np.asarray(task, dtype=np.float64)
    b = np.asarray(backs, dtype=np.float64).reshape(2, 2)
    n = int(t_regroup) - int(t_depart)
    if n < 1:
        return None
    k = np.arange(1, n + 1, dtype=np.float64)
    if latest is not None:
        k = k[: max(0, int(latest) - int(t_depart))]
    if not len(k):
        return None
    eps = ROUTE_SLACK
    centres = np.broadcast_to(np.stack([c, s[0], s[1], b[0], b[1]]), (len(k), 5, 2))
    go = np.maximum(step_length * k - eps, 0.0)
    back = np.maximum(step_length * (n - k) - eps, 0.0)
    radii = np.stack([np.full(len(k), max(float(radius) - eps, 0.0)), go, go, back, back], axis=1)
    cand = [centres]
    for i in range(5):
        for j in range(i + 1, 5):
            cand.append(_circle_points(centres[:, i], radii[:, i], centres[:, j], radii[:, j]))
    pts = np.concatenate(cand, axis=1)  # (n, 25, 2)
    dist = np.linalg.norm(pts[:, :, None, :] - centres[:, None, :, :], axis=-1)
    fits = np.all(dist <= radii[:, None, :] + 1e-12, axis=-1) & np.isfinite(pts[..., 0])
    if bounds is not None:
        lo, hi = np.asarray(bounds, dtype=np.float64)
        fits &= np.all((pts >= lo) & (pts <= hi), axis=-1)
    for row, col in zip(*np.nonzero(fits), strict=True):
        x = pts[row, col]
        if obstacles and not all(_triangle_clear(s[q], x, b[q], obstacles) for q in (0, 1)):
            continue
        t_a = int(t_depart) + int(row) + 1
        return tuple(  # type: ignore[return-value]
            Route(
                (float(s[q, 0]), float(s[q, 1])),
                (float(x[0]), float(x[1])),
                (float(b[q, 0]), float(b[q, 1])),
                int(t_depart),
                t_a,
                int(t_regroup),
            )
            for q in (0, 1)
        )
    return None


def route_track(route: Route) -> Array:
    """The positions ``(t_regroup - t_depart + 1, 2)`` of a :class:`Route` at its steps, as
    :meth:`Route.command` drives it (constant speed on each leg)."""
    s, x, b = (np.asarray(p, dtype=np.float64) for p in (route.start, route.point, route.back))
    t = np.arange(route.t_depart, route.t_regroup + 1, dtype=np.float64)
    go = (t - route.t_depart) / max(route.t_arrive - route.t_depart, 1)
    ret = (t - route.t_arrive) / max(route.t_regroup - route.t_arrive, 1)
    out = np.where(
        (t <= route.t_arrive)[:, None],
        s + np.clip(go, 0, 1)[:, None] * (x - s),
        x + np.clip(ret, 0, 1)[:, None] * (b - x),
    )
    return out
