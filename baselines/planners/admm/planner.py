"""``plan_admm``: scenario (+ co-observation schedule) -> Plan, by the ADMM of Ch. 3-4.

Constraints (each a class in :mod:`.constraints`): fixed start and goal (removed from the
variables, Sec. 3.3.2), velocity, workspace bounds, obstacles and forbidden regions at the
waypoints (enlarged so the segments stay out too), waypoints with time windows and camera checks
(en route), co-observations of the schedule and, for ``secured=True``, reachability of every
window between consecutive verification events against every forbidden region.

Reachability uses the audit's sensing-radius slack: an event verified by a disk ``B(c, r)``
(co-observation: the verifier's planned position and ``d_max``; camera: its position and range;
goal: ``goal_radius``; start: radius 0) lets the robot be anywhere in the disk, and the set of
points with ``dist(p, B1) + dist(p, B2) <= v_max dt (t2 - t1)`` lies inside the ellipse with foci
``c1, c2`` and ``2a = v_max dt (t2 - t1) + r1 + r2``. Keeping that ellipse (plus a margin) off
the forbidden regions therefore makes every window safe for :func:`secenv.security.audit`.
"""

from __future__ import annotations

import itertools
from collections.abc import Callable, Iterable, Mapping
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from baselines.planners.admm.check import violations
from baselines.planners.admm.constraints import (
    Bounds,
    Constraint,
    CoObservation,
    Focus,
    Reachability,
    RegionAvoidance,
    Velocity,
    WaypointWindow,
)
from baselines.planners.admm.feasibility import check_feasible
from baselines.planners.admm.solver import (
    ADMMError,
    ADMMResult,
    ADMMSettings,
    solve,
)
from secenv.errors import InputError
from secenv.mapping import DEFAULT_BETA, InformationField
from secenv.plan import Plan, VerificationEvent
from secenv.scenario import Scenario

Array = NDArray[np.float64]

LOG_COLUMNS = ("iter", "objective", "primal", "dual", "rho", "feasible")
"""Columns of the iteration log kept in ``plan.metadata["log"]``."""

FEASIBILITY_TOL = 1e-6
"""Largest violation (metres) of a true constraint a returned plan may have."""


@dataclass(frozen=True)
class Margins:
    """Safety margins built into the constraints (the true ones are checked without them)."""

    velocity: float = 1e-2  # fraction of v_max dt taken off the speed limit
    coobservation: float = 0.02  # fraction of d_max taken off the co-observation distance
    waypoint: float = 0.02  # fraction of a waypoint's (or camera's) radius taken off
    region: float = 0.02  # metres added to v_max dt / 2 around obstacles and forbidden regions
    reach: float = 0.02  # metres added to every window ellipse's semi-major axis
    bounds: float = 0.01  # metres kept from the workspace boundary


def _schedule(
    scenario: Scenario, schedule: Iterable[Mapping[str, Any]] | None
) -> list[dict[str, Any]]:
    if schedule is None:
        return [{"teams": list(c.teams), "t": c.t} for c in scenario.schedule]
    items = [{"teams": list(c["teams"]), "t": int(c["t"])} for c in schedule]
    n, T = len(scenario.teams), scenario.horizon
    for i, c in enumerate(items):
        a, b = c["teams"]
        if not (1 <= a <= n and 1 <= b <= n and a != b):
            raise ValueError(f"schedule[{i}]: teams {c['teams']} invalid for {n} teams")
        if not 0 <= c["t"] <= T:
            raise ValueError(f"schedule[{i}]: t = {c['t']} outside 0..{T}")
    return items


def straight_lines(scenario: Scenario) -> Array:
    """Initialization of Sec. 3.4: start to goal in straight lines at uniform speed."""
    T = scenario.horizon
    s = np.array([t.start for t in scenario.teams], dtype=np.float64)
    g = np.array([t.goal for t in scenario.teams], dtype=np.float64)
    lam = np.linspace(0.0, 1.0, T + 1)[None, :, None]
    return s[:, None, :] + lam * (g - s)[:, None, :]


def reachability_events(
    scenario: Scenario, schedule: list[dict[str, Any]], team: int, template: Plan | None = None
) -> tuple[VerificationEvent, ...]:
    """The chain of verification events of every robot of ``team`` (1-based) in a plan."""
    template = template or Plan.from_simple(scenario, straight_lines(scenario), schedule)
    return next(r for r in template.robots if r.team == team).events


def reachability_windows(
    scenario: Scenario, schedule: list[dict[str, Any]], margin: float
) -> list[tuple[Focus, Focus, float]]:
    """Every team's windows as ``(focus1, focus2, a)`` with the audit's slack (module doc).

    Windows whose two foci are both fixed cannot be changed by the planner and are skipped.
    """
    template = Plan.from_simple(scenario, straight_lines(scenario), schedule)
    team_of = {r.id: r.team for r in template.robots}
    out = []
    for p in range(1, len(scenario.teams) + 1):
        robot = next(r for r in template.robots if r.team == p)
        foci = []
        for e in reachability_events(scenario, schedule, p, template):
            centre, radius = template.disk(robot.id, e)
            if e.kind in ("coobs", "regroup"):
                foci.append((Focus(team=team_of[e.verifier] - 1, t=e.t), radius, e.t))
            else:
                foci.append((Focus(point=(float(centre[0]), float(centre[1]))), radius, e.t))
        for (f1, r1, t1), (f2, r2, t2) in itertools.pairwise(foci):
            if f1.team < 0 and f2.team < 0:
                continue
            a = 0.5 * (scenario.step_length * (t2 - t1) + r1 + r2) + margin
            out.append((f1, f2, a))
    return out


def build_constraints(
    scenario: Scenario,
    schedule: list[dict[str, Any]],
    secured: bool,
    margins: Margins | None = None,
) -> list[Constraint]:
    """All constraint families of the problem (module docstring)."""
    margins = margins or Margins()
    T, P = scenario.horizon, len(scenario.teams)
    inner = range(1, T)
    step = scenario.step_length
    cons: list[Constraint] = [
        Velocity(P, T, step * (1.0 - margins.velocity)),
        Bounds(
            P,
            T,
            inner,
            np.add(scenario.bounds[0], margins.bounds),
            np.subtract(scenario.bounds[1], margins.bounds),
        ),
    ]
    links = [(c["teams"][0] - 1, c["teams"][1] - 1, c["t"]) for c in schedule]
    for poly in scenario.obstacle_polygons() + scenario.forbidden_polygons():
        cons.append(RegionAvoidance(poly, T, P, inner, 0.5 * step + margins.region, links))
    visits = [
        (w.team - 1, tuple(w.position), w.window[0], w.window[1], w.radius * (1 - margins.waypoint))
        for w in scenario.waypoints
    ]
    for cam in scenario.cameras:
        visits += [
            (team - 1, tuple(cam.position), t, t, cam.range * (1 - margins.waypoint))
            for team in cam.teams
            for t in cam.times
        ]
    if visits:
        cons.append(WaypointWindow(T, visits))
    if schedule:
        pairs = [(c["teams"][0] - 1, c["teams"][1] - 1, c["t"]) for c in schedule]
        cons.append(CoObservation(T, pairs, scenario.d_max * (1 - margins.coobservation)))
    if secured:
        windows = reachability_windows(scenario, schedule, margins.reach)
        if windows:
            for poly in scenario.forbidden_polygons():
                cons.append(Reachability(poly, T, windows))
    return cons


#: Largest working memory of the mapping objective's evaluation accepted (bytes): about six
#: float64 arrays of teams x (horizon + 1) x field points per gradient.
MAX_PLANNER_BYTES = 4 * 2**30


def check_size(scenario: Scenario) -> None:
    """Refuse, before any allocation, a problem whose objective would need more than
    :data:`MAX_PLANNER_BYTES` (an ``InputError``: the CLI exits 2 naming the sizes)."""
    points = len(scenario.field_points())
    teams, steps = len(scenario.teams), scenario.horizon + 1
    need = 6 * 8 * teams * steps * points
    if need > MAX_PLANNER_BYTES:
        raise InputError(
            f"scenario {scenario.name!r} is too large for the ADMM planner: {teams} teams x "
            f"{steps} steps x {points:,} field points need about {need / 2**30:.1f} GiB per "
            f"objective evaluation (limit {MAX_PLANNER_BYTES / 2**30:.0f} GiB); use a larger "
            "field spacing, a shorter horizon or fewer teams"
        )


def plan_admm(
    scenario: Scenario,
    schedule: Iterable[Mapping[str, Any]] | None = None,
    init: Plan | ArrayLike | None = None,
    secured: bool = True,
    settings: ADMMSettings | None = None,
    beta: float = DEFAULT_BETA,
    margins: Margins | None = None,
    progress: Callable[[dict[str, float]], None] | None = None,
) -> Plan:
    """Plan trajectories maximizing the smooth-min map information under the constraints.

    ``schedule`` defaults to the scenario's co-observation schedule; ``init`` is a plan or
    trajectories ``(P, T+1, 2)`` (default: :func:`straight_lines`; a plan's own
    co-observations are not taken over, pass them as ``schedule``).

    Before iterating, :func:`~.feasibility.check_feasible` looks for proofs that no plan exists
    (a goal out of reach, a waypoint or camera that cannot be visited in time, teams that cannot
    meet for a co-observation, a window attackable in every plan, ...) and raises
    :class:`InfeasibleError` naming them. Raises :class:`ADMMError` (with the last iterate
    attached) when the solver does not reach a feasible point, :class:`BudgetError` (a
    subclass) when ``settings.time_budget`` ran out first; a feasible point at the iteration
    limit or the time budget is returned with ``metadata["converged"] = False`` and
    ``metadata["stop"]`` saying which.
    """
    settings = settings or ADMMSettings()
    margins = margins or Margins()
    check_size(scenario)
    items = _schedule(scenario, schedule)
    check_feasible(scenario, items, secured, margins)
    T, P = scenario.horizon, len(scenario.teams)
    if init is None:
        X0 = straight_lines(scenario)
        init_name = "straight lines"
    else:
        init_name = (
            f"plan {init.metadata.get('planner', 'given')} {init.digest()[:12]}"
            if isinstance(init, Plan)
            else "trajectories given"
        )
        X0 = np.array(init.trajectories if isinstance(init, Plan) else init, dtype=np.float64)
        if X0.shape != (P, T + 1, 2):
            raise ValueError(f"init trajectories have shape {X0.shape}, need {(P, T + 1, 2)}")
        X0[:, 0] = [t.start for t in scenario.teams]
        X0[:, -1] = [t.goal for t in scenario.teams]
    field = InformationField.from_scenario(scenario, beta=beta)
    cons = build_constraints(scenario, items, secured, margins)
    free = np.zeros_like(X0, dtype=bool)
    free[:, 1:T] = True

    def feasible(X: Array) -> bool:
        return max(violations(scenario, X, items, secured).values()) <= FEASIBILITY_TOL

    try:
        result = solve(field.value_and_gradient, cons, X0, free, feasible, settings, progress)
    except ADMMError as exc:
        if exc.result is None:
            raise
        worst = violations(scenario, exc.result.X, items, secured)
        detail = ", ".join(f"{k} {v:.2e}" for k, v in worst.items())
        top = max(worst, key=worst.__getitem__)
        raise type(exc)(
            f"{exc}; largest violations of the true constraints (m): {detail} "
            f"(most violated: {top})",
            exc.result,
        ) from None
    plan = _as_plan(scenario, items, result, field, secured, settings, beta, margins)
    plan.metadata["init"] = init_name
    return plan


def _as_plan(
    scenario: Scenario,
    items: list[dict[str, Any]],
    result: ADMMResult,
    field: InformationField,
    secured: bool,
    settings: ADMMSettings,
    beta: float,
    margins: Margins,
) -> Plan:
    y = field.final_information(result.X)
    meta = {
        "planner": "admm" if secured else "admm-unsecured",
        "objective": result.objective,
        "objective_name": f"softmin_beta(diag(Y_T)), beta = {beta}",
        "info_min": float(y.min()),
        "info_max": float(y.max()),
        "iterations": result.iterations,
        "schedule": items,
        "converged": result.converged,
        "stop": result.stop,
        "primal_residual": result.primal_residual,
        "dual_residual": result.dual_residual,
        "rho": result.rho,
        "solve_time_s": result.solve_time,
        "max_violation": violations(scenario, result.X, items, secured),
        "log_columns": list(LOG_COLUMNS),
        "log": [[float(e[k]) for k in LOG_COLUMNS] for e in result.log],
        "settings": asdict(settings),
        "margins": asdict(margins),
    }
    return Plan.from_simple(scenario, result.X, items, metadata=meta).validate()
