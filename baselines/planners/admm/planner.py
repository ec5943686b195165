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
import time
from collections.abc import Callable, Iterable, Mapping
from dataclasses import asdict, dataclass, replace
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from baselines.planners.admm.check import reachability_violation, violations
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
    BudgetError,
    family_violations,
    solve,
)
from secenv.errors import InputError
from secenv.mapping import DEFAULT_BETA, InformationField
from secenv.plan import Plan, VerificationEvent
from secenv.scenario import Scenario

Array = NDArray[np.float64]

LOG_COLUMNS = ("iter", "objective", "primal", "dual", "rho", "feasible", "stage")
"""Columns of the iteration log kept in ``plan.metadata["log"]`` (``stage``: 1-based)."""

STRATEGIES = ("continuation", "single")
"""How :func:`plan_admm` reaches a plan (the default first; see :data:`STAGES`)."""

STAGES: tuple[tuple[str, frozenset[str]], ...] = (
    ("velocity", frozenset({"velocity", "bounds"})),
    ("constraints", frozenset({"region", "waypoint", "coobservation"})),
    ("reachability", frozenset({"reachability"})),
)
"""The stages of the ``continuation`` strategy, each adding constraint families (by
``Constraint.kind``) to those of the stages before and warm-started from the last stage's
iterate. Sec. 3.4 and 4.5 build their figures the same way (Fig. 3-1 -> 3-2 -> 4-5): the
velocity-only stage lets the objective spread the robots out before the regions, waypoints and
co-observations bind, which is what a small initial penalty did by hand (thesis_4_5_1: objective
0.59 with ``rho = 1`` in one shot, 1.75 with ``rho = 0.01``, 1.74 staged with ``rho = 1``); the
secured problem starts from the unsecured plan. A stage that adds no family is skipped.

Every warm-started solve (a later stage, or the first from a given ``init``) starts at
``settings.warm_rho`` times the initial penalty (0.1): its iterate already meets the earlier
families, and a stiff start freezes it where it stands (``thesis_6_6`` with the two extra
co-observations of its shipped plan, secured: objective -0.115 with the full penalty, 0.736
with a tenth; the shipped plan, chained by hand with ``--rho 0.1``, has 0.738)."""

#: violation types of :func:`~.check.violations` each stage's families answer for
_CHECKED = {
    "velocity": ("velocity", "start_goal"),
    "constraints": ("region", "waypoint", "coobservation"),
    "reachability": ("reachability",),
}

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
    strategy: str = "continuation",
) -> Plan:
    """Plan trajectories maximizing the smooth-min map information under the constraints.

    ``schedule`` defaults to the scenario's co-observation schedule; ``init`` is a plan or
    trajectories ``(P, T+1, 2)`` (default: :func:`straight_lines`; a plan's own
    co-observations are not taken over, pass them as ``schedule``).

    ``strategy``: ``"continuation"`` (default) solves the :data:`STAGES` in turn, each
    warm-started from the last; with a given ``init``, the stages whose constraints it already
    meets are taken as done. When its last stage fails after earlier ones, one single-shot
    solve of the whole problem from the initialization follows (``metadata["fallback"]``).
    ``"single"`` is that solve alone. ``settings.max_iter`` bounds each stage and
    ``settings.time_budget`` the whole call. ``progress`` gets every iteration's log entry,
    with its ``stage`` and ``stages``.

    Before iterating, :func:`~.feasibility.check_feasible` looks for proofs that no plan exists
    (a goal out of reach, a waypoint or camera that cannot be visited in time, teams that cannot
    meet for a co-observation, a window attackable in every plan, ...) and raises
    :class:`InfeasibleError` naming them. Raises :class:`ADMMError` (with the last iterate
    attached; the message names the violated constraint families and what to try) when no
    feasible point is found, :class:`BudgetError` (a subclass) when ``settings.time_budget`` ran
    out first; the best feasible iterate at the iteration limit or the time budget is returned
    with ``metadata["converged"] = False`` and ``metadata["stop"]`` saying which.
    """
    settings = settings or ADMMSettings()
    margins = margins or Margins()
    budget = settings.time_budget
    if budget is not None and not budget > 0:
        raise ValueError(f"time_budget must be positive seconds or None, got {budget}")
    if strategy not in STRATEGIES:
        raise InputError(f"strategy must be one of {list(STRATEGIES)}, got {strategy!r}")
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

    def feasible_for(checked: tuple[str, ...]) -> Callable[[Array], bool]:
        def feasible(X: Array) -> bool:
            # reachability (an audit of every window) only once the cheaper families hold
            v = violations(scenario, X, items, secured=False)
            if max(v.get(k, 0.0) for k in checked) > FEASIBILITY_TOL:
                return False
            if not (secured and "reachability" in checked):
                return True
            return reachability_violation(scenario, X, items) <= FEASIBILITY_TOL

        return feasible

    stages = _stages(cons, strategy)
    if strategy == "continuation" and init is not None:  # stages the init already meets are done
        while len(stages) > 1 and feasible_for(stages[0][2])(X0):
            stages = stages[1:]  # (each stage checks the families of the stages before it too)
    start = time.perf_counter()
    log: list[dict[str, float]] = []
    records: list[dict[str, Any]] = []
    fallback = False

    def run(k: int, name: str, sub: list[Constraint], checked: tuple[str, ...], X: Array):
        budget = settings.time_budget
        elapsed = time.perf_counter() - start
        if budget is not None and elapsed >= budget:
            its = f"{len(log)} iteration" + "s" * (len(log) != 1)
            last = log[-1] if log else {"primal": np.inf, "dual": np.inf}
            fam = family_violations(cons, X)
            top = max(fam, key=fam.__getitem__)
            raise BudgetError(
                f"time budget of {budget:g} s ran out after {its} ({elapsed:.2f} s), before "
                f"stage {name} (the last stage's primal residual {last['primal']:.3g}, dual "
                f"residual {last['dual']:.3g}); most violated constraint family: {top} "
                f"({fam[top]:.3g})",
                ADMMResult(
                    X,
                    float("nan"),
                    0,
                    False,
                    np.inf,
                    np.inf,
                    settings.rho,
                    elapsed,
                    [],
                    stop="time_budget",
                ),
            )

        def report(entry: dict[str, float]) -> None:
            entry["stage"], entry["stages"] = k, len(stages)
            log.append(entry)
            if progress is not None:
                progress(entry)

        t0, offset = time.perf_counter(), len(log)
        try:
            feasible = feasible_for(checked)
            warm = X is not X0 or init is not None  # a stage after the first, or a given init
            cfg = replace(settings, rho=settings.rho * settings.warm_rho) if warm else settings
            res = solve(field.value_and_gradient, sub, X, free, feasible, cfg, report, start)
        except ADMMError as exc:
            records.append({"stage": name, "error": str(exc), "time_s": time.perf_counter() - t0})
            raise
        if res.kept:
            res.kept += offset
        records.append(
            {
                "stage": name,
                "families": sorted({c.kind for c in sub}),
                "iterations": res.iterations,
                "converged": res.converged,
                "stop": res.stop,
                "objective": res.objective,
                "time_s": time.perf_counter() - t0,
            }
        )
        return res

    X = X0
    result: ADMMResult | None = None
    staged = len(stages) > 1  # else the restart would repeat the very same solve
    try:
        for k, (name, sub, checked) in enumerate(stages, 1):
            last = k == len(stages)
            try:
                result = run(k, name, sub, checked, X)
            except BudgetError:
                raise
            except ADMMError as exc:
                if exc.result is None or (last and not staged):
                    raise
                if not last:  # go on from the last iterate: the next stage holds these too
                    X = exc.result.X
                    continue
                fallback = True  # the staged path failed: one single-shot solve, as a restart
                every = _stages(cons, "single")[0]
                stages.append(("single (fallback)", every[1], every[2]))
                result = run(k + 1, *stages[-1], X0)
                break
            X = result.X
    except ADMMError as exc:
        if exc.result is None:
            raise
        exc.result.log = log
        msg = _failure(scenario, items, secured, exc)
        if fallback:
            msg = f"stage {stages[-2][0]} and a single-shot restart both failed: {msg}"
        raise type(exc)(msg, exc.result) from None
    assert result is not None
    result.log = log
    result.iterations = len(log)
    result.solve_time = time.perf_counter() - start
    plan = _as_plan(scenario, items, result, field, secured, settings, beta, margins)
    plan.metadata.update(
        init=init_name,
        strategy=strategy,
        stages=records,
        fallback=fallback,
    )
    return plan


def _stages(
    cons: list[Constraint], strategy: str
) -> list[tuple[str, list[Constraint], tuple[str, ...]]]:
    """``(name, constraints, checked violation types)`` of each stage of ``strategy``."""
    if strategy == "single":
        checked = tuple(k for name, _ in STAGES for k in _CHECKED[name])
        return [("single", list(cons), checked)]
    out: list[tuple[str, list[Constraint], tuple[str, ...]]] = []
    kinds: set[str] = set()
    checked: tuple[str, ...] = ()
    for name, families in STAGES:
        kinds |= families
        checked += _CHECKED[name]
        sub = [c for c in cons if c.kind in kinds]
        if out and len(sub) == len(out[-1][1]):
            out[-1] = (out[-1][0], sub, checked)  # nothing new: the stage is skipped
            continue
        out.append((name, sub, checked))
    return out


#: what to try when a constraint family stays violated (the failure message names it)
HINTS = {
    "velocity": "a longer horizon, or an --init plan that reaches the goals in time",
    "start_goal": "check the starts and goals",
    "region": "a smaller --clearance, --strategy single, or an --init plan that goes around "
    "the regions",
    "coobservation": "a co-observation time the two teams can both reach (--coobs), or a "
    "larger d_max",
    "waypoint": "a wider waypoint window or radius, or a camera nearer the trajectory",
    "reachability": "extra co-observations inside the violated windows (--coobs A,B,T), or "
    "the flow planner (Ch. 5)",
}


def _failure(scenario: Scenario, items: list[dict[str, Any]], secured: bool, exc: ADMMError) -> str:
    """The solver's message, the true violations per family and what to try."""
    assert exc.result is not None
    worst = violations(scenario, exc.result.X, items, secured)
    detail = ", ".join(f"{k} {v:.2e}" for k, v in worst.items())
    bad = [k for k, v in sorted(worst.items(), key=lambda kv: -kv[1]) if v > FEASIBILITY_TOL]
    if not bad:  # only the planner's safety margins are not met yet
        return (
            f"{exc}; the true constraints hold ({detail}) but not yet with the planner's "
            "safety margins; to try: a larger --max-iter / --time-budget"
        )
    tries = "; ".join(f"{k}: {HINTS[k]}" for k in bad)
    return (
        f"{exc}; largest violations of the true constraints (m): {detail} "
        f"(most violated: {bad[0]}); to try: {tries}; or a larger --max-iter / --time-budget"
    )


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
        "kept_iteration": result.kept or result.iterations,
        "settings": asdict(settings),
        "margins": asdict(margins),
    }
    return Plan.from_simple(scenario, result.X, items, metadata=meta).validate()
