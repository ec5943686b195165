"""A plan compiled once: every table the simulation, the monitor, the CBF filter, the
observations and the policies read, indexed by robot and step.

:func:`compile_plan` builds it (and keeps the last few, by plan digest, so that the many envs
and policies made for one plan share one copy). Everything here is derived from the plan
alone and never changes; run-time state (positions, deviations) lives in
:class:`secenv.sim.core.SimState`.
"""

from __future__ import annotations

from collections import OrderedDict
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from secenv.geometry.polygon import ConvexPolygon
from secenv.geometry.polygon_set import PolygonSet
from secenv.plan import Plan
from secenv.runtime import DeviationRules, deviation_rules
from secenv.sim.monitor import EventTable

Array = NDArray[np.float64]
Index = NDArray[np.int64]

#: compiled plans kept (by digest) for reuse
CACHE_SIZE = 16
_cache: OrderedDict[str, CompiledPlan] = OrderedDict()
#: plan objects already looked up, by id (each entry keeps its plan alive, so ids stay unique)
_known: OrderedDict[int, tuple[Plan, CompiledPlan]] = OrderedDict()


@dataclass(frozen=True, eq=False)
class CompiledPlan:
    """The plan's tables (``N`` robots in ``plan.robots`` order, steps ``0..T``)."""

    plan: Plan
    robot_ids: tuple[str, ...]
    team: Index  # (N,)
    attackable: NDArray[np.bool_]  # (N,) the scenario's attacker may take this robot
    horizon: int
    step_length: float  # v_max dt
    bounds: Array  # (2, 2)
    obstacles: tuple[ConvexPolygon, ...]
    forbidden: tuple[ConvexPolygon, ...]
    obstacle_set: PolygonSet
    forbidden_set: PolygonSet
    #: verification events, padded ``(N, E)``, with the events due by step
    events: EventTable
    #: planned positions ``(N, T+1, 2)``; by step ``(T+1, N, 2)``; at the next step (at T: T)
    reference: Array
    reference_by_t: Array
    reference_next: Array
    #: ``next_event[i, t]``: robot i's first event after step t (-1: none), ``(N, T+1)``, and
    #: the same by step ``(T+1, N)``
    next_event: Index
    next_event_by_t: Index
    #: the deadline of the next event by step: its planned point ``(T+1, N, 2)``, the path
    #: budget left after this step ``(T+1, N)``, and whether there is one ``(T+1, N)``
    deadline_target_by_t: Array
    deadline_budget_by_t: Array
    deadline_active_by_t: NDArray[np.bool_]
    #: every event's verification disk centre ``(N, E, 2)``: the co-observer's planned
    #: position for coobs/regroup, else the fixed centre, 0 for padding (radii and times: in
    #: :attr:`events`)
    event_centres: Array
    #: ``next_check_*[i, t]``: robot i's first check after step t, its time (-1: none), centre
    #: ``(N, T+1, 2)`` and radius ``(N, T+1)``; the smallest disk where several fall on one step
    next_check_centre: Array
    next_check_radius: Array
    #: every robot's events as ``(t/T, centre x, centre y, radius)`` rows ``(N, E, 4)``, 0 for
    #: padding (the attacker's plan view)
    event_rows: Array
    #: ``last_blocked[i, k]``: the last step ``k' <= k`` whose planned segment
    #: ``reference[i, k'] -> reference[i, k'+1]`` meets an obstacle, -1 if none ``(N, T+1)``.
    #: The CBF filter's anchors (:mod:`secenv.control.cbf`): following the plan from step ``s``
    #: to ``t_m`` is obstacle-free iff ``last_blocked[i, t_m - 1] < s``.
    last_blocked: Index
    #: the deviation rules' by-step tables (who owes whom a check when, who is planned
    #: together, each robot's last planned event) and the one admissibility rule
    #: (:class:`secenv.runtime.DeviationRules`); its ``reference`` is :attr:`reference`
    deviation: DeviationRules

    @property
    def n_robots(self) -> int:
        return len(self.robot_ids)

    def deadlines(
        self, t: Index, regroup_at: Index | None = None
    ) -> tuple[Array, Array, NDArray[np.bool_]]:
        """Targets ``(B, N, 2)``, budgets after the step ``(B, N)`` and activity ``(B, N)`` at
        steps ``t`` ``(B,)``.

        ``regroup_at`` ``(B, N)``: a robot deviating for an online task (``>= 0``) has its
        regroup as the deadline instead of its next planned event (Sec. 6.5: the online task's
        deadline is the regroup on the reference).
        """
        if regroup_at is None or not np.count_nonzero(regroup_at >= 0):  # everyone on the plan
            return (  # take: a third of the cost of fancy indexing for a single env
                self.deadline_target_by_t.take(t, axis=0),
                self.deadline_budget_by_t.take(t, axis=0),
                self.deadline_active_by_t.take(t, axis=0),
            )
        away = regroup_at >= 0
        tm = np.where(away, regroup_at, self.next_event_by_t[t])  # (B, N)
        n = np.arange(self.n_robots)[None, :]
        target = np.where(
            away[..., None], self.reference[n, np.maximum(tm, 0)], self.deadline_target_by_t[t]
        )
        # a float64 scalar: numpy's stubs type a Python float times an int array as floating[Any]
        return target, np.float64(self.step_length) * (tm - t[:, None] - 1), tm >= 0


def compile_plan(plan: Plan) -> CompiledPlan:
    """The compiled tables of ``plan``, built once per plan content (kept by digest).

    The same plan object is found without hashing it again (the digest serializes the whole
    plan, about 2 ms for the Sec. 5.7 one, and an env asks three times).
    """
    known = _known.get(id(plan))
    if known is not None and known[0] is plan:  # the entry holds the plan: its id is its own
        return known[1]
    key = plan.digest()
    compiled = _cache.get(key)
    if compiled is None:
        compiled = _compile(plan)
        _cache[key] = compiled
    _cache.move_to_end(key)
    while len(_cache) > CACHE_SIZE:
        _cache.popitem(last=False)
    _known[id(plan)] = (plan, compiled)
    while len(_known) > 4 * CACHE_SIZE:
        _known.popitem(last=False)
    return compiled


def _compile(plan: Plan) -> CompiledPlan:
    sc = plan.scenario
    ids = plan.robot_ids
    T, L = sc.horizon, sc.step_length
    steps = np.arange(T + 1)
    reference = np.stack([plan.positions(r) for r in ids])  # (N, T+1, 2)
    reference.flags.writeable = False
    nxt = np.full((len(ids), T + 1), -1, dtype=np.int64)
    for i, r in enumerate(plan.robots):
        times = np.unique([e.t for e in r.events])
        k = np.searchsorted(times, steps, side="right")  # first event strictly after t
        nxt[i] = np.where(k < len(times), times[np.minimum(k, len(times) - 1)], -1)
    nxt_t = np.ascontiguousarray(nxt.T)
    n = np.arange(len(ids))[None, :]
    events = EventTable.from_plan(plan, reference)
    pair = events.verifier >= 0
    planned = reference[np.where(pair, events.verifier, 0), np.maximum(events.time, 0)]
    centres = np.where((pair & (events.time >= 0))[..., None], planned, events.centre)
    # the first smallest disk among the events at each robot's next check time
    due = (events.time[:, None, :] == nxt[:, :, None]) & (nxt >= 0)[..., None]  # (N, T+1, E)
    first = np.where(due, events.radius[:, None, :], np.inf).argmin(axis=-1)  # (N, T+1)
    obstacles = tuple(sc.obstacle_polygons())
    forbidden = tuple(sc.forbidden_polygons())
    obstacle_set = PolygonSet(list(obstacles))
    blocked = np.zeros((len(ids), T + 1), dtype=bool)  # the planned segment k -> k+1 is blocked
    if obstacles:
        hit, _ = obstacle_set.segment_hits(reference[:, :-1], reference[:, 1:])
        blocked[:, :T] = hit.any(axis=-1)
    last_blocked = np.maximum.accumulate(np.where(blocked, steps, -1), axis=1)
    out = CompiledPlan(
        plan=plan,
        robot_ids=tuple(ids),
        team=np.array([r.team for r in plan.robots], dtype=np.int64),
        attackable=np.array([sc.attackable(r) for r in ids]),
        horizon=T,
        step_length=L,
        bounds=np.asarray(sc.bounds, dtype=np.float64),
        obstacles=obstacles,
        forbidden=forbidden,
        obstacle_set=obstacle_set,
        forbidden_set=PolygonSet(list(forbidden)),
        events=events,
        reference=reference,
        reference_by_t=np.ascontiguousarray(reference.transpose(1, 0, 2)),
        reference_next=np.ascontiguousarray(
            reference[:, np.minimum(steps + 1, T)].transpose(1, 0, 2)
        ),
        next_event=nxt,
        next_event_by_t=nxt_t,
        deadline_target_by_t=reference[n, np.maximum(nxt_t, 0)],
        deadline_budget_by_t=L * (nxt_t - steps[:, None] - 1),
        deadline_active_by_t=nxt_t >= 0,
        event_centres=centres,
        next_check_centre=np.where(
            (nxt >= 0)[..., None], np.take_along_axis(centres, first[..., None], axis=1), 0.0
        ),
        next_check_radius=np.where(nxt >= 0, np.take_along_axis(events.radius, first, axis=1), 0),
        event_rows=np.where(
            (events.time >= 0)[..., None],
            np.concatenate([events.time[..., None] / T, centres, events.radius[..., None]], -1),
            0.0,
        ),
        last_blocked=np.ascontiguousarray(last_blocked, dtype=np.int64),
        deviation=deviation_rules(plan, reference),
    )
    for name in (
        "team",
        "attackable",
        "bounds",
        "reference_by_t",
        "reference_next",
        "next_event",
        "next_event_by_t",
        "deadline_target_by_t",
        "deadline_budget_by_t",
        "deadline_active_by_t",
        "event_centres",
        "next_check_centre",
        "next_check_radius",
        "event_rows",
        "last_blocked",
    ):
        getattr(out, name).flags.writeable = False  # shared by every env of the plan
    for name in ("time", "kind", "verifier", "verifier_name", "centre", "radius", "team"):
        getattr(events, name).flags.writeable = False
    events.companions.flags.writeable = False
    return out
