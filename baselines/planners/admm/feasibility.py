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
- with ``secured=True`` and none of the above found: a co-observation whose two teams have no
  pair of positions at its step, within ``d_max`` of each other, from which every window of
  both teams next to the step can be safe (:func:`coupled_window_bounds`). Both ends of those
  windows may be free (the yard of issue 33: start -> co-observation -> goal for each team);
  the sets are covered by cells that carry their radius as slack, so the test errs towards
  "feasible" and refuses only what no valid plan can meet (true ``v_max``, ``d_max`` and
  ``goal_radius``, the plan's own tolerances; about 0.2 s per co-observation).

Each refusal of a schedule ends with what to try (:data:`REMEDY`): another schedule (by hand,
or synthesized: ``--schedule auto``), or the flow planner's extra robots; ``secenv plan
SCENARIO`` with no ``--planner`` tries both next.
"""

from __future__ import annotations

import itertools
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from baselines.planners.admm.solver import ADMMError
from secenv.errors import InfeasibleProblem
from secenv.geometry.polygon import ConvexPolygon
from secenv.scenario import Scenario

Array = NDArray[np.float64]

_GRID = 24  # forbidden points sampled per axis of a region's bounding box (plus its boundary)


class InfeasibleError(ADMMError, InfeasibleProblem):
    """The problem has no solution; ``reasons`` lists every proof found (no iterate attached).

    Also an :class:`~secenv.errors.InfeasibleProblem` (an ``InputError``): proved before
    iterating, it is a fault of the input (CLI exit 2), not of the solver."""

    def __init__(self, reasons: list[str]) -> None:
        n = len(reasons)
        head = "no plan exists" if n == 1 else f"no plan exists ({n} reasons)"
        ADMMError.__init__(self, f"{head}: " + "; ".join(reasons), None)
        self.reasons = list(reasons)


@dataclass(frozen=True)
class _Disk:
    centre: tuple[float, ...]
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
        if not out:  # the costlier test only where the cheap ones found nothing
            out += _coupled_windows(scenario, items, reachability_events)
    return out


#: what a refusal of a schedule proposes (the front door, ``secenv plan SCENARIO``, tries it)
REMEDY = (
    "to try: another schedule (--coobs A,B,T, a co-observation inside the windows, or "
    "--schedule auto to have co-observations chosen with the trajectories), or extra robots "
    "that co-observe the teams: --planner flow (Ch. 5; `secenv plan SCENARIO` with no "
    "--planner tries both after the secured ADMM)"
)


def _chain(names: list[str]) -> list[str]:
    """``["start@0 -> coobs@8", "coobs@8 -> goal@16"]`` as ``["start@0", "coobs@8", "goal@16"]``."""
    out: list[str] = []
    for n in names:
        for part in n.split(" -> "):
            if not out or out[-1] != part:
                out.append(part)
    return out


def _coupled_windows(scenario: Scenario, items: list[dict[str, Any]], events_of) -> list[str]:
    """Co-observations no secure plan can meet (:func:`coupled_window_bounds`), explained."""
    out = []
    for k, c in enumerate(items):
        r = coupled_window_bounds(scenario, items, k, events_of)
        if not r["proved"]:
            continue
        a, b = c["teams"]
        t = c["t"]
        wins = {
            p: " -> ".join(_chain(r["windows"][p])) or "none an attacker may use" for p in (a, b)
        }
        own = r["own"]
        where = "; ".join(
            f"team {p} ({wins[p]}) " + (f"in {own[p].box()}" if len(own[p].centre) else "nowhere")
            for p in (a, b)
        )
        if "own_gap" in r:
            where += f", at least {max(r['own_gap'], 0.0):.2f} m apart"
        if r["empty"] is None:
            why = f"they are at least {r['gap']:.2f} m apart"
        else:
            why = f"no place is left for team {r['empty']}"
        out.append(
            f"co-observation {k} (teams {a} and {b} at t = {t}) cannot be secured: the places "
            f"at t = {t} from which both of a team's windows miss every forbidden region "
            f"(v_max = {scenario.v_max:g} m/s) are {where}; counting that each robot's check "
            f"accepts it anywhere within d_max = {scenario.d_max:g} m of the other (an "
            f"attacker may stand anywhere there) and that the two must be within d_max, {why}"
            f"; {REMEDY}"
        )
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


# --- windows whose two ends are both free: the co-observation test ---------------------------

#: cells per axis of the first grid of a team's position set at a co-observation
_CELLS = 32
#: times the surviving cells are split in four (each split halves their size) ...
_SPLITS = 3
#: ... while a team's set keeps at most this many cells, and until a split keeps this share
#: of both sets (then the sets hardly shrink any more: a heuristic stop, it only costs proofs)
_MAX_CELLS = 16_384
_KEEP = 0.9
#: rows of cells per batch of the detours
_CHUNK = 2048
#: largest spacing (m) of the forbidden points sampled along the regions' edges
_EDGE_STEP = 0.05
#: metres of path an attack must have to spare to count (far above the plans' tolerances)
_EPS = 1e-3


@dataclass(frozen=True)
class _Cells:
    """Axis-aligned cells (centres, half-sizes) that cover a team's possible positions."""

    centre: Array  # (n, 2)
    half: Array  # (2,) half-width and half-height of every cell

    @property
    def radius(self) -> float:
        """Distance from a cell's centre to its farthest point."""
        return float(np.hypot(*self.half))

    def split(self) -> _Cells:
        h = self.half / 2
        offs = np.array([[-1, -1], [-1, 1], [1, -1], [1, 1]], dtype=np.float64) * h
        return _Cells((self.centre[:, None, :] + offs[None]).reshape(-1, 2), h)

    def keep(self, mask: NDArray[np.bool_]) -> _Cells:
        return _Cells(self.centre[mask], self.half)

    def box(self) -> str:
        """The cells' bounding box and their area, as a message says them."""
        lo = self.centre.min(axis=0) - self.half
        hi = self.centre.max(axis=0) + self.half
        area = 4.0 * float(np.prod(self.half)) * len(self.centre)
        return f"[{lo[0]:.2f}, {hi[0]:.2f}] x [{lo[1]:.2f}, {hi[1]:.2f}] ({area:.2f} m2 of it)"


def _position_disks(scenario: Scenario, team: int, t: int) -> list[_Disk]:
    """Disks that contain the planned position at step ``t`` of team ``team`` (0-based) in
    *every* valid plan (:meth:`secenv.plan.Plan.check`): within ``(v_max dt + TOL) t`` of
    its start (exact), ``(v_max dt + TOL) (T - t)`` of its goal check's disk (``goal_radius``)
    and ``(v_max dt + TOL) |t - t_c|`` of every camera check of the team at ``t_c``. Waypoints
    are the planner's constraints, not the plan's, and are left out."""
    from secenv.plan import TOL, accepted

    tm, T = scenario.teams[team], scenario.horizon
    speed = scenario.step_length + TOL
    out = [
        _Disk(tuple(tm.start), accepted(0.0) + speed * t, f"its start {_fmt(tm.start)}"),
        _Disk(
            tuple(tm.goal),
            accepted(scenario.goal_radius) + speed * (T - t),
            f"its goal {_fmt(tm.goal)}",
        ),
    ]
    for cam in scenario.cameras:
        if team + 1 in cam.teams:
            for tc in cam.times:
                out.append(
                    _Disk(
                        tuple(cam.position),
                        accepted(cam.range) + speed * abs(t - tc),
                        f"camera {cam.name!r} at t = {tc}",
                    )
                )
    return out


@dataclass(frozen=True)
class _Window:
    """A window of a team next to the co-observation step, as the attack sees its far end.

    ``final``: the far end is the goal check, the last event: the attacker may end anywhere
    in its disk (``disks`` holds that one disk), so the detour ends at ``dist(f, disk)``.
    Otherwise the attacker is back at the team's own planned position there, which lies in
    every disk of ``disks`` (:func:`_position_disks`), so the detour ends within ``|f - c| +
    r`` of each."""

    name: str
    disks: list[_Disk]
    budget: float
    final: bool


def _boundary_points(polys: list[ConvexPolygon]) -> Array:
    """Forbidden points for the detours: every region's vertices and points along its edges,
    at most :data:`_EDGE_STEP` apart (the minimum of a detour through a convex region is on
    its boundary, so the sampled minimum exceeds it by at most that spacing)."""
    out = [np.zeros((0, 2))]
    for poly in polys:
        for v, e in zip(poly.vertices, poly.edges, strict=True):
            n = max(1, int(np.ceil(np.linalg.norm(e) / _EDGE_STEP)))
            out.append(v + np.linspace(0.0, 1.0, n, endpoint=False)[:, None] * e)
    return np.concatenate(out)


def _window_kills(cells: _Cells, w: _Window, points: Array) -> NDArray[np.bool_]:
    """Cells from every point ``x`` of which the window ``w`` is attackable (see
    :func:`coupled_window_bounds`): some forbidden point ``f`` of ``points`` has ``|x - f| +
    (the detour's far part from f) <= budget``."""
    n, rho = len(cells.centre), cells.radius
    dead = np.zeros(n, dtype=bool)
    if not (n and len(points)):
        return dead
    far = _far_part(points, w)  # the detour's far part from each forbidden point
    usable = far <= w.budget - rho - _EPS
    if not usable.any():
        return dead
    f, far = points[usable], far[usable]
    for lo in range(0, n, _CHUNK):
        z = cells.centre[lo : lo + _CHUNK]
        # |x - f| <= |z - f| + rho for every x of the cell of centre z
        near = np.linalg.norm(z[:, None, :] - f[None, :, :], axis=2) + far[None, :]
        dead[lo : lo + _CHUNK] = near.min(axis=1) + rho <= w.budget - _EPS
    return dead


@dataclass(frozen=True)
class _Side:
    """One team's part of a co-observation: its windows next to the step and its cells."""

    team: int  # 1-based
    windows: list[_Window]
    disks: list[_Disk]  # where the team's position at the step lies in every plan
    #: both windows usable and one check at the step: the attacker may stand anywhere in it
    free: bool = False


def _side(scenario: Scenario, items: list[dict[str, Any]], team: int, t: int, events_of) -> _Side:
    """The windows of team ``team`` (1-based) before and after step ``t`` that an attacker
    may use: the team has an attackable robot and the window starts at or after
    ``attacker.from_time`` (the attacker is honest, on the plan, until then)."""
    sc = scenario
    t_c = sc.attacker.from_time
    step = sc.step_length
    attackable = any(
        sc.attackable(f"robot_{team}_{k}") for k in range(1, sc.teams[team - 1].robots + 1)
    )
    events = events_of(sc, items, team)
    at = [i for i, e in enumerate(events) if e.t == t]
    windows = []
    pairs = []
    if at and at[0] > 0:  # (a step 0 or T holds the start or the goal: nothing on that side)
        pairs.append((events[at[0] - 1], events[at[0]]))
    if at and at[-1] + 1 < len(events):
        pairs.append((events[at[-1]], events[at[-1] + 1]))
    if attackable:
        for e1, e2 in pairs:
            if e1.t < t_c or e1.t == e2.t:
                continue
            far = e1 if e2.t == t else e2
            name = f"{e1.kind}@{e1.t} -> {e2.kind}@{e2.t}"
            budget = step * (e2.t - e1.t)
            if far is events[-1]:  # the goal check: the attack may end anywhere in its disk
                goal = sc.teams[team - 1].goal
                disk = _Disk(tuple(goal), sc.goal_radius, f"its goal check {_fmt(goal)}")
                windows.append(_Window(name, [disk], budget, True))
            else:
                windows.append(_Window(name, _position_disks(sc, team - 1, far.t), budget, False))
    free = len(at) == 1 and len(windows) == 2
    return _Side(team, windows, _position_disks(sc, team - 1, t), free)


def _far_part(points: Array, w: _Window) -> Array:
    """Upper bound of the path from each point to the far end of ``w`` (see :class:`_Window`)."""
    d = np.stack([np.linalg.norm(points - np.asarray(k.centre), axis=1) for k in w.disks])
    r = np.array([k.radius for k in w.disks])[:, None]
    return np.maximum(d - r, 0.0).min(axis=0) if w.final else (d + r).min(axis=0)


def _free_kills(cells: _Cells, side: _Side, points: Array, d_max: float) -> NDArray[np.bool_]:
    """Cells of the *partner's* position at the step (the centre of this team's check disk)
    from all of which this team is attackable, the attacker standing at a point ``y`` of the
    check disk ``B(x_partner, d_max)`` rather than at its own planned position: honest until
    the previous event, it drives to ``y`` and on through a forbidden point ``f`` to the next
    event (or through ``f`` to ``y`` and on to the next event), each leg within its window's
    budget. For a cell of centre ``z`` and radius ``rho``, ``y`` is tried at ``z`` and at the
    point of ``B(z, d_max - rho)`` nearest ``f``: both lie in the check disk of every point of
    the cell."""
    n = len(cells.centre)
    dead = np.zeros(n, dtype=bool)
    reach = d_max - cells.radius
    if not side.free or reach < 0 or n == 0 or not len(points):
        return dead
    w1, w2 = side.windows
    for attacked, other in ((w2, w1), (w1, w2)):  # the window attacked, the one that links y
        far = _far_part(points, attacked)
        use = far <= attacked.budget - _EPS
        if not use.any():
            continue
        f, far = points[use], far[use]
        for lo in range(0, n, _CHUNK // 4):
            idx = np.arange(lo, min(n, lo + _CHUNK // 4))
            idx = idx[~dead[idx]]
            if not idx.size:
                continue
            z = cells.centre[idx]
            diff = f[None, :, :] - z[:, None, :]
            dist = np.linalg.norm(diff, axis=2)
            move = np.minimum(reach, dist)
            y = z[:, None, :] + diff * (move / np.maximum(dist, 1e-12))[..., None]
            linked = _far_part(y.reshape(-1, 2), other).reshape(dist.shape)
            hit = (
                (dist - move + far <= attacked.budget - _EPS) & (linked <= other.budget - _EPS)
            ).any(axis=1)
            at_z = (_far_part(z, other) <= other.budget - _EPS) & (
                (dist + far).min(axis=1) <= attacked.budget - _EPS
            )
            dead[idx[hit | at_z]] = True
    return dead


def _cells_of(scenario: Scenario, side: _Side) -> _Cells:
    """The first grid: the workspace (its walls keep every robot inside) cut to the bounding
    box of the team's position disks."""
    lo = np.array(scenario.bounds[0], dtype=np.float64)
    hi = np.array(scenario.bounds[1], dtype=np.float64)
    for k in side.disks:
        lo = np.maximum(lo, np.subtract(k.centre, k.radius))
        hi = np.minimum(hi, np.add(k.centre, k.radius))
    if np.any(hi < lo):
        return _Cells(np.zeros((0, 2)), np.zeros(2))
    half = np.maximum((hi - lo) / (2 * _CELLS), 1e-9)
    ax = [lo[i] + half[i] * (2 * np.arange(_CELLS) + 1) for i in range(2)]
    gx, gy = np.meshgrid(*ax)
    return _Cells(np.stack([gx.ravel(), gy.ravel()], axis=1), half)


def _prune(scenario: Scenario, side: _Side, cells: _Cells, partner: _Side | None) -> _Cells:
    """The cells that may hold the team's position: inside every position disk, not deep in
    a forbidden region (a secure plan never enters one), with no window of the team
    attackable from all of the cell and no window of the partner attackable from a point of
    the partner's check disk centred anywhere in the cell (:func:`_free_kills`)."""
    rho = cells.radius
    keep = np.ones(len(cells.centre), dtype=bool)
    for k in side.disks:
        keep &= np.linalg.norm(cells.centre - np.asarray(k.centre), axis=1) - rho <= k.radius
    polys = scenario.forbidden_polygons()
    for poly in polys:
        keep &= poly.depth(cells.centre) <= rho  # no deeper inside than the cell radius
    cells = cells.keep(keep)
    points = _boundary_points(polys)
    for w in side.windows:
        cells = cells.keep(~_window_kills(cells, w, points))
    if partner is None:
        return cells
    return cells.keep(~_free_kills(cells, partner, points, scenario.d_max))


def _nearest(a: _Cells, b: _Cells) -> tuple[Array, NDArray[np.intp]]:
    """Distance from every centre of ``a`` to the nearest centre of ``b``, and which."""
    from scipy.spatial import cKDTree

    d, j = cKDTree(b.centre).query(a.centre)
    return np.asarray(d, dtype=np.float64), np.asarray(j, dtype=np.intp)


def coupled_window_bounds(
    scenario: Scenario, items: list[dict[str, Any]], k: int, events_of=None
) -> dict[str, Any]:
    """The co-observation test of :func:`infeasibilities` for ``items[k]``, with its numbers.

    For the co-observation of teams ``a`` and ``b`` at step ``t`` it covers, by cells, the set
    ``S_a`` of positions team ``a`` may have at ``t`` in a secure plan, and ``S_b`` alike, and
    bounds the distance between the two sets from below. What is proved: every valid plan
    (:meth:`secenv.plan.Plan.check`) whose positions stay in the workspace (its walls: the
    simulator keeps every robot inside, and so do the planners) has ``x_a(t) in S_a`` and
    ``x_b(t) in S_b`` or is not secure (:func:`secenv.security.audit`: a window that is not
    proved safe), where a point ``x`` is left out of ``S_a`` only when

    - it lies outside a position disk (:func:`_position_disks`: reach from the exact start,
      from the goal check's disk and from the team's camera checks at ``v_max dt`` plus the
      plan's tolerance per step), outside the workspace, or inside a forbidden region;
    - or a window of ``a`` next to ``t`` (previous event ``-> t`` or ``t ->`` next event) is
      attackable from it (:func:`_window_kills`): the attacker is honest up to the window's
      first event (at the robot's own planned position, which passes every earlier check),
      drives through a forbidden point ``f`` and is back at the robot's own planned position
      at the second event (which passes every later check) or, when that is the goal check,
      anywhere in its disk, within ``v_max dt (t2 - t1)`` of path. The far end's position is
      bounded by its position disks (the farthest point of each);
    - or, with ``x`` the centre of team ``b``'s check disk ``B(x, d_max)`` at ``t``, a window of
      ``b`` is attackable by a robot of ``b`` that stands at a point ``y`` of that disk at
      ``t`` (:func:`_free_kills`): honest until its previous event, then to ``y`` and through
      ``f`` to its next event, or through ``f`` to ``y`` and on to the next event, each leg
      within its window's budget. ``y`` is tried at the cell's centre and at the point of
      ``B(centre, d_max - rho)`` nearest ``f``, which lie in the check disk of every ``x`` of
      the cell (of radius ``rho``).

    Each such attack passes every check of the robot, so the audit's chain test cannot prove
    the window safe (its margin is <= 0). The forbidden points are sampled on the regions'
    boundaries (:func:`_boundary_points`): a sampled point is a real one, so every witness is
    real (sampling only misses some). Attacks must spare :data:`_EPS` of path. Only windows an
    attacker may use count (a robot of the team attackable, the window starting at or after
    ``attacker.from_time``; one starting before it is left out).

    Cells carry their radius as slack (a cell is dropped only when *all* of it fails one of
    the tests), so the covered sets contain ``S_a`` and ``S_b`` and the gap between them is a
    lower bound of ``min |x_a - x_b|``. A cell of one team farther than ``d_max`` from every
    cell of the other is dropped too (the co-observation needs ``|x_a(t) - x_b(t)| <= d_max``,
    the monitor's tolerance included). The survivors are split in four up to :data:`_SPLITS`
    times (fewer when a split keeps :data:`_KEEP` of both sets or the sets would pass
    :data:`_MAX_CELLS`: a heuristic stop, it costs only proofs). ``gap > d_max``, or an empty
    set, proves that no plan with this schedule is secure. Everything else (obstacles, other
    co-observations, the planners' waypoints and margins) is left out, which only enlarges the
    sets: the test errs towards "feasible".

    Returns ``{"proved": bool, "gap": float (inf when a set is empty), "empty": team or None,
    "cells": {team: _Cells}, "windows": {team: [names]}, "pair": (x_a, x_b)}``, and when proved
    ``"own"`` (each team's cells by its own windows alone, for the message) and ``"own_gap"``.
    """
    from baselines.planners.admm.planner import reachability_events
    from secenv.plan import accepted

    events_of = events_of or reachability_events
    c = items[k]
    a, b = c["teams"]
    t = int(c["t"])
    limit = accepted(scenario.d_max)
    sides = [_side(scenario, items, p, t, events_of) for p in (a, b)]
    pair_of = {0: sides[1], 1: sides[0]}
    cells = [_prune(scenario, s, _cells_of(scenario, s), pair_of[i]) for i, s in enumerate(sides)]
    gap, pair = np.inf, (np.full(2, np.nan), np.full(2, np.nan))
    last = _SPLITS
    for level in range(_SPLITS + 1):
        A, B = cells
        if not (len(A.centre) and len(B.centre)):
            break
        da, ja = _nearest(A, B)
        db, _ = _nearest(B, A)
        slack = A.radius + B.radius
        i = int(np.argmin(da))
        gap, pair = float(da[i]) - slack, (A.centre[i], B.centre[ja[i]])
        if gap > limit:
            break
        # a cell farther than d_max from every cell of the other team holds no position
        cells = [A.keep(da - slack <= limit), B.keep(db - slack <= limit)]
        if level == last or any(4 * len(x.centre) > _MAX_CELLS for x in cells):
            break
        split = [
            _prune(scenario, side, x.split(), pair_of[m])
            for m, (side, x) in enumerate(zip(sides, cells, strict=True))
        ]
        if all(
            len(y.centre) >= _KEEP * 4 * len(x.centre) for x, y in zip(cells, split, strict=True)
        ):
            last = level + 1  # splitting no longer shrinks the sets: one last test
        cells = split
    empty = [s.team for s, x in zip(sides, cells, strict=True) if not len(x.centre)]
    proved = bool(empty) or gap > limit
    out: dict[str, Any] = {
        "proved": proved,
        "gap": np.inf if empty else float(gap),
        "empty": empty[0] if empty else None,
        "cells": {s.team: x for s, x in zip(sides, cells, strict=True)},
        "windows": {s.team: [w.name for w in s.windows] for s in sides},
        "pair": pair,
    }
    if proved:  # for the message: each team's places by its own windows alone
        own = []
        for s in sides:
            x = _prune(scenario, s, _cells_of(scenario, s), None)
            for _ in range(_SPLITS - 1):  # one split fewer: only the message reads them
                if not len(x.centre) or 4 * len(x.centre) > _MAX_CELLS:
                    break
                x = _prune(scenario, s, x.split(), None)
            own.append(x)
        out["own"] = {s.team: x for s, x in zip(sides, own, strict=True)}
        if all(len(x.centre) for x in own):
            d, _ = _nearest(own[0], own[1])
            out["own_gap"] = float(d.min()) - own[0].radius - own[1].radius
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
