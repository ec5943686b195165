"""Early, named infeasibility: problems no plan can solve, found before any iteration.

:func:`infeasibilities` lists every reason it can *prove* from the scenario and the
co-observation schedule alone (each reason is a certificate, never a guess; problems it cannot
prove infeasible are left to the solver). :func:`check_feasible` raises :class:`InfeasibleError`
with all of them.

The bounds rest on *reachable sets*: at step ``t`` a team is within ``L t`` of its start and
within ``L (T - t)`` of its goal, with ``L`` the longest step. Obstacles, waypoints and the
other constraints only shrink these sets, so every bound below holds for every plan.

Checks (``L`` and the co-observation distance carry the planner's :class:`Margins`, so the
error says what this planner cannot do; the messages give the margin-free numbers too):

- a start or goal inside an obstacle or a forbidden region (a plan's segments may not enter
  one), a waypoint or camera whose whole disk lies inside one;
- a goal farther from its start than ``L T``;
- a waypoint (time window ``[t1, t2]``, radius ``r``) or camera check (time ``t``, range ``r``)
  that cannot be reached by ``t2`` from the start, or from which the goal cannot be reached
  after ``t1``, or not both in one time;
- a co-observation of teams ``a, b`` at ``t`` whose reachable sets at ``t`` are farther apart
  than the co-observation distance (lower bound: the farthest-apart pair of the disks that
  contain them);
- with ``secured=True``: a window of consecutive verification events that is attackable in
  *every* plan. The attacker follows the honest plan up to the first event (at the robot's own
  planned position ``x1``, which passes every earlier check), visits a forbidden point ``p`` and
  is back on the plan at the second event (``x2``), which passes every later check; it can
  whenever ``|x1 - p| + |p - x2| <= v_max dt (t2 - t1)``. ``x1, x2`` range over sets the
  reachable-set disks bound (a fixed point for the start and goal; a camera's disk for a
  camera check), so ``min_p max_x (...)`` over sampled forbidden points is an upper bound of
  the attacker's cheapest detour in every plan; when it fits the budget, the security audit
  (which, like the thesis, ignores obstacles on the attacker's path) calls every such plan
  vulnerable. This uses the true ``v_max`` (no margin): it is a statement about all plans.
"""

from __future__ import annotations

import itertools
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from baselines.planners.admm.solver import ADMMError
from secenv.errors import InputError
from secenv.geometry.polygon import ConvexPolygon
from secenv.scenario import Scenario

Array = NDArray[np.float64]

_GRID = 24  # forbidden points sampled per axis of a region's bounding box (plus its boundary)


class InfeasibleError(ADMMError, InputError):
    """The problem has no solution; ``reasons`` lists every proof found (no iterate attached).

    Also an :class:`~secenv.errors.InputError`: proved before iterating, it is a fault of the
    input (CLI exit 2), not of the solver."""

    def __init__(self, reasons: list[str]) -> None:
        n = len(reasons)
        head = "no plan exists" if n == 1 else f"no plan exists ({n} reasons)"
        super().__init__(f"{head}: " + "; ".join(reasons), None)
        self.reasons = list(reasons)


@dataclass(frozen=True)
class _Disk:
    centre: tuple[float, float]
    radius: float
    what: str  # e.g. "its start (1.50, 0.50)"


def _fmt(p: Any) -> str:
    return f"({float(p[0]):.2f}, {float(p[1]):.2f})"


def _reach_disks(scenario: Scenario, team: int, t: int, step: float) -> list[_Disk]:
    """Disks that contain every position team ``team`` (0-based) can have at step ``t``."""
    tm = scenario.teams[team]
    T = scenario.horizon
    return [
        _Disk(tuple(tm.start), step * t, f"within {step * t:.2f} m of its start {_fmt(tm.start)}"),
        _Disk(
            tuple(tm.goal),
            step * (T - t),
            f"within {step * (T - t):.2f} m of its goal {_fmt(tm.goal)}",
        ),
    ]


def _region_samples(poly: ConvexPolygon) -> Array:
    """Points of a convex region: a grid inside it, its vertices and points along its edges."""
    lo, hi = poly.vertices.min(axis=0), poly.vertices.max(axis=0)
    gx, gy = np.meshgrid(np.linspace(lo[0], hi[0], _GRID), np.linspace(lo[1], hi[1], _GRID))
    grid = np.stack([gx.ravel(), gy.ravel()], axis=1)
    grid = grid[poly.contains(grid, tol=1e-12)]
    lam = np.linspace(0.0, 1.0, 4 * _GRID, endpoint=False)[:, None, None]
    edges = (poly.vertices[None] + lam * poly.edges[None]).reshape(-1, 2)
    return np.concatenate([grid, edges])


def _far_bound(points: Array, disks: list[_Disk]) -> tuple[Array, Array]:
    """Upper bound of the distance from each point to any point of ``∩ disks`` (and which)."""
    d = np.stack(
        [np.linalg.norm(points - np.asarray(k.centre), axis=1) + k.radius for k in disks], axis=1
    )
    return d.min(axis=1), d.argmin(axis=1)


def infeasibilities(
    scenario: Scenario,
    schedule: Iterable[Mapping[str, Any]] | None = None,
    secured: bool = True,
    margins: Any = None,
) -> list[str]:
    """Every reason found why no plan exists (empty: none found; see the module docstring).

    ``schedule`` defaults to the scenario's; ``margins`` is a :class:`~.planner.Margins`
    (default: the planner's defaults).
    """
    from baselines.planners.admm.planner import Margins, reachability_events

    margins = margins or Margins()
    items = (
        [{"teams": list(c.teams), "t": c.t} for c in scenario.schedule]
        if schedule is None
        else [{"teams": list(c["teams"]), "t": int(c["t"])} for c in schedule]
    )
    T = scenario.horizon
    true_step = scenario.step_length
    step = true_step * (1.0 - margins.velocity)
    speed_note = (
        f"v_max dt = {true_step:g} m per step less the planner's {margins.velocity:.0%} "
        f"speed margin: {step:.4g} m"
    )
    out: list[str] = []
    regions = [("obstacle", p) for p in scenario.obstacle_polygons()]
    regions += [("forbidden region", p) for p in scenario.forbidden_polygons()]

    for i, tm in enumerate(scenario.teams, 1):
        for key in ("start", "goal"):
            p = np.asarray(getattr(tm, key), dtype=np.float64)
            for kind, poly in regions:
                if poly.contains(p)[()]:
                    out.append(f"team {i}: its {key} {_fmt(p)} lies inside {kind} {poly.name!r}")
        gap = float(np.linalg.norm(np.subtract(tm.goal, tm.start)))
        if gap > step * T:
            out.append(
                f"team {i}: its goal {_fmt(tm.goal)} is {gap:.3f} m from its start "
                f"{_fmt(tm.start)}, farther than the {step * T:.3f} m it can travel in "
                f"{T} steps ({speed_note}; without the margin v_max dt T = {true_step * T:.3f} m)"
            )

    visits = [
        (f"waypoints[{k}]", w.team, w.position, w.window[0], w.window[1], w.radius)
        for k, w in enumerate(scenario.waypoints)
    ]
    for cam in scenario.cameras:
        visits += [
            (f"camera {cam.name!r} at t = {t}", team, cam.position, t, t, cam.range)
            for team in cam.teams
            for t in cam.times
        ]
    for what, team, pos, t1, t2, radius in visits:
        tm = scenario.teams[team - 1]
        p = np.asarray(pos, dtype=np.float64)
        r = radius * (1.0 - margins.waypoint)
        for kind, poly in regions:
            depth = -float(poly.signed_distance(p)[()])
            if depth > radius:
                out.append(
                    f"{what} (team {team}): its disk of radius {radius:g} m around {_fmt(p)} "
                    f"lies inside {kind} {poly.name!r} ({depth:.3f} m deep)"
                )
        to_start = max(0.0, float(np.linalg.norm(p - tm.start)) - r)
        to_goal = max(0.0, float(np.linalg.norm(p - tm.goal)) - r)
        window = f"t = {t1}" if t1 == t2 else f"t in [{t1}, {t2}]"
        earliest, latest = to_start / step, T - to_goal / step
        if earliest > t2:
            out.append(
                f"{what} (team {team}, {window}): its disk (radius {r:.3g} m) is {to_start:.3f} m "
                f"from the team's start, more than the {step * t2:.3f} m the team can travel by "
                f"t = {t2} ({speed_note})"
            )
        elif latest < t1:
            out.append(
                f"{what} (team {team}, {window}): its disk (radius {r:.3g} m) is {to_goal:.3f} m "
                f"from the team's goal, more than the {step * (T - t1):.3f} m the team can "
                f"travel after t = {t1} ({speed_note})"
            )
        elif earliest > latest:
            out.append(
                f"{what} (team {team}, {window}): the team reaches its disk at t = "
                f"{earliest:.2f} at the earliest but must leave it by t = {latest:.2f} to "
                f"reach its goal ({to_start:.3f} m from the start, {to_goal:.3f} m to the goal, "
                f"{step * T:.3f} m in all; {speed_note})"
            )

    d_co = scenario.d_max * (1.0 - margins.coobservation)
    for k, c in enumerate(items):
        a, b = c["teams"]
        t = c["t"]
        da, db = _reach_disks(scenario, a - 1, t, step), _reach_disks(scenario, b - 1, t, step)
        best, why = -np.inf, ("", "")
        for u, v in itertools.product(da, db):
            gap = float(np.linalg.norm(np.subtract(u.centre, v.centre))) - u.radius - v.radius
            if gap > best:
                best, why = gap, (u.what, v.what)
        if best > d_co:
            out.append(
                f"co-observation {k} (teams {a} and {b} at t = {t}): the teams must be within "
                f"{d_co:.3f} m (d_max = {scenario.d_max:g} m less the planner's "
                f"{margins.coobservation:.0%} margin) but at t = {t} team {a} is {why[0]} and "
                f"team {b} {why[1]}, so they are at least {best:.3f} m apart ({speed_note})"
            )

    if secured:
        out += _necessarily_attackable(scenario, items, reachability_events)
    return out


def _necessarily_attackable(scenario: Scenario, items: list[dict[str, Any]], events_of) -> list:
    """Windows attackable in every plan (module docstring), with the detour that proves it."""
    step = scenario.step_length
    cams = {c.name: c for c in scenario.cameras}
    samples = [(poly, _region_samples(poly)) for poly in scenario.forbidden_polygons()]
    out = []
    for p, tm in enumerate(scenario.teams, 1):
        events = events_of(scenario, items, p)
        for e1, e2 in itertools.pairwise(events):
            budget = step * (e2.t - e1.t)
            sets = []
            for e in (e1, e2):
                if e.kind == "start":
                    sets.append([_Disk(tuple(tm.start), 0.0, f"its start {_fmt(tm.start)}")])
                elif e.kind == "goal":
                    sets.append([_Disk(tuple(tm.goal), 0.0, f"its goal {_fmt(tm.goal)}")])
                else:
                    ds = _reach_disks(scenario, p - 1, e.t, step)
                    if e.kind == "camera":
                        cam = cams[e.verifier]
                        ds.append(
                            _Disk(
                                tuple(cam.position),
                                cam.range,
                                f"within {cam.range:g} m of camera {cam.name!r}",
                            )
                        )
                    sets.append(ds)
            for poly, pts in samples:
                f1, w1 = _far_bound(pts, sets[0])
                f2, w2 = _far_bound(pts, sets[1])
                total = f1 + f2
                j = int(np.argmin(total))
                if total[j] <= budget:
                    name = f"{e1.kind}@{e1.t} -> {e2.kind}@{e2.t}"
                    where1 = sets[0][w1[j]].what
                    where2 = sets[1][w2[j]].what
                    out.append(
                        f"team {p}: window {name} is attackable in every plan: from its "
                        f"position at t = {e1.t} ({where1}) to {_fmt(pts[j])} in forbidden "
                        f"region {poly.name!r} is at most {f1[j]:.3f} m, and from there to its "
                        f"position at t = {e2.t} ({where2}) at most {f2[j]:.3f} m: "
                        f"{total[j]:.3f} m, within the {budget:.3f} m that {e2.t - e1.t} steps "
                        f"at v_max allow (verify the team between t = {e1.t} and {e2.t})"
                    )
                    break
    return out


def check_feasible(
    scenario: Scenario,
    schedule: Iterable[Mapping[str, Any]] | None = None,
    secured: bool = True,
    margins: Any = None,
) -> None:
    """Raise :class:`InfeasibleError` naming every reason found why no plan exists."""
    reasons = infeasibilities(scenario, schedule, secured, margins)
    if reasons:
        raise InfeasibleError(reasons)
