"""Co-observation schedule synthesis (issue 33 item 1; the dissertation's Sec. 7.1 future work):
choose the co-observations together with the trajectories so that the plan audits secure.

:func:`synthesize_schedule` grows a schedule from the given one (the scenario's, or none) by
splitting the windows the audit finds vulnerable, re-planning with the secured ADMM planner
after each round, and then removes the co-observations it added that the final trajectories do
not need. The start is an unsecured plan with the given schedule, from straight lines, or, where
a straight line crosses an obstacle or a forbidden region, from :func:`detour_lines` (shortest
paths round the regions' corners: a straight line through a region's middle is a symmetric
start the ADMM does not leave; ``thesis_6_6`` with no schedule failed its unsecured solve in 90
s from straight lines and converges in 5 s from the detour). One round:

1. **pre-check** the schedule (:func:`~baselines.planners.admm.feasibility.infeasibilities`):
   when it proves that no secure plan meets it, no solve is tried this round;
2. otherwise **re-plan secured** (reachability constraints, the ``--solver`` backend) from the
   last trajectories, at most :data:`SOLVE_ITERS` ADMM iterations per stage; a plan that audits
   secure ends the growth;
3. **audit** the last trajectories with the schedule (the failed solve's last iterate, or the
   previous plan) and **split** every vulnerable window (one per team and window): a new
   co-observation at an interior step of the window, the step nearest its middle first, with
   the other team nearest the robot at that step on the current trajectories. A candidate the
   pre-check's reachable-set test proves the two teams cannot meet (farther apart than
   ``d_max`` in every plan) is skipped for the next step or team. When the audit finds no
   vulnerable window (a failed solve's iterate can be insecure only through the constraints
   it misses), the longest attackable window of each team is split.

What is **proved** and what is **heuristic**:

- the returned plan is audited secure (:func:`secenv.security.audit`, exact for single
  integrators) and valid (:meth:`secenv.plan.Plan.validate`): every claim of security is the
  audit's, never the heuristic's;
- removing a co-observation (the pruning pass) keeps the trajectories and re-audits them with
  the smaller schedule: a co-observation is removed only when the same trajectories stay
  secure without it (fewer events never break a constraint, so the plan stays valid). The
  user's schedule (``start``) is never removed;
- a candidate skipped by the pre-check is proved unmeetable; a round whose schedule the
  pre-check refuses is proved to have no secure plan (so the solve is skipped, not guessed);
- which windows to split, which step and which team, the per-solve iteration limit and the
  order of the pruning are heuristics: the schedule is not proved minimal, and a failure (no
  secure plan within the budget or :data:`MAX_ROUNDS`) proves nothing about the scenario
  (:class:`SynthesisError`, a :class:`~secenv.errors.SolverError`, CLI exit 3).

**Repeatable**: every solve stops by its iteration count (the ADMM's ``max_iter`` per stage,
IPOPT's iteration limit), never by a clock of its own; the whole ``time_budget`` is a backstop,
checked between rounds and handed to each solve as what is left of it. While it does not run
out, the same input gives the same rounds, schedule and plan on a quiet or a loaded machine
(before, a per-solve wall-clock cap cut each failed solve where the load left it, and the next
round split the windows of that iterate: ``thesis_4_5_1`` was secure in 1 of 3 runs). A
``solve_cap`` puts a per-solve clock back, for whoever prefers speed to repeatability.

After pruning, one more secured solve from the final trajectories with the smaller schedule
(fewer constraints) may raise the objective; it is kept only when it audits secure and its
objective is not lower, and the pruning pass runs once more on it.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from secenv.contracts import Progress, ProgressFn
from secenv.errors import InfeasibleProblem, InputError, SolverError
from secenv.plan import Plan
from secenv.scenario import Scenario
from secenv.security import AuditReport, WindowAudit, audit

Array = NDArray[np.float64]

#: default total time budget of a synthesis (seconds; ``--time-budget`` sets it)
DEFAULT_BUDGET = 240.0
#: growth rounds at most (each adds at least one co-observation)
MAX_ROUNDS = 12
#: ADMM iterations per stage of one solve (``max_iter``; the caller's ``admm`` settings do not
#: change it, ``SynthesisSettings.solve_iters`` does): a solve stops by its iteration count,
#: not the wall clock, so the same input gives the same rounds on a loaded machine. Measured
#: (docs/results/synthesis.md): ``thesis_4_5_1`` with no schedule is secure at 150 (round 3,
#: 399 iterations), not at 400 (round 2 ran 1,200 iterations, 426 s, and failed; its last
#: iterate led to other splits); the secured ADMM with the hand schedule needs 105 + 166 + 44
#: iterations, ``thesis_6_6``'s shipped schedule 95 + 112. About what the 30 s wall-clock cap
#: before allowed at load 8 (0.16-0.35 s an iteration)
SOLVE_ITERS = 150
#: how far :func:`detour_lines` keeps its corners from a region (metres)
DETOUR_MARGIN = 0.3


class SynthesisError(SolverError):
    """No secure plan found within the budget or the rounds (CLI exit 3); proves nothing about
    the scenario. ``partial`` keeps the last trajectories and the schedule reached."""


@dataclass(frozen=True)
class SynthesisSettings:
    """Settings of :func:`synthesize_schedule` (the secured solves' are the ADMM planner's)."""

    time_budget: float = DEFAULT_BUDGET
    max_rounds: int = MAX_ROUNDS
    #: ADMM iterations per stage of each solve (None: :data:`SOLVE_ITERS`); the solves stop
    #: by iterations, so a run is repeatable
    solve_iters: int | None = None
    #: wall-clock seconds one solve may run (None: no per-solve clock, only the whole
    #: ``time_budget``); a clock makes the rounds depend on the machine's load
    solve_cap: float | None = None
    prune: bool = True
    polish: bool = True
    #: the unsecured start's initialization: "detour" (:func:`detour_lines` where a straight
    #: line crosses a region) or "straight" (the straight lines of Sec. 3.4 always)
    start: str = "detour"


Solve = Callable[[list[dict[str, Any]], Plan | None, bool, float], Plan]


def _key(c: Mapping[str, Any]) -> tuple[int, int, int]:
    a, b = sorted(int(x) for x in c["teams"])
    return a, b, int(c["t"])


def _meetable(scenario: Scenario, c: dict[str, Any], margins: Any) -> bool:
    """The pre-check's reachable-set test alone: can the two teams meet at ``c["t"]``?"""
    from baselines.planners.admm.feasibility import infeasibilities

    return not any(
        r.startswith("co-observation") for r in infeasibilities(scenario, [c], False, margins)
    )


def _events_at(scenario: Scenario, schedule: list[dict[str, Any]], team: int) -> set[int]:
    times = {int(c["t"]) for c in schedule if team in c["teams"]}
    times |= {t for cam in scenario.cameras if team in cam.teams for t in cam.times}
    return times


def _targets(report: AuditReport, plan: Plan) -> list[WindowAudit]:
    """The windows to split: the vulnerable ones (one per team and window), else the longest
    attackable window of each team."""
    team_of = {r.id: r.team for r in plan.robots}
    seen: set[tuple[int, int, int]] = set()
    out = []
    for w in sorted(report.vulnerable, key=lambda w: w.margin):
        k = (team_of[w.robot], w.first.t, w.second.t)
        if k not in seen:
            seen.add(k)
            out.append(w)
    if out:
        return out
    longest: dict[int, WindowAudit] = {}
    for w in report.windows:
        p = team_of[w.robot]
        if w.attackable and w.t2 - w.t1 >= 2:
            if p not in longest or w.t2 - w.t1 > longest[p].t2 - longest[p].t1:
                longest[p] = w
    return list(longest.values())


def _split(
    scenario: Scenario,
    X: Array,
    schedule: list[dict[str, Any]],
    team: int,
    w: WindowAudit,
    margins: Any,
) -> dict[str, Any] | None:
    """A co-observation inside window ``w`` of ``team`` (module docstring, step 3), or ``None``."""
    lo, hi = max(w.t1, w.first.t), w.second.t
    mid = 0.5 * (lo + hi)
    taken = _events_at(scenario, schedule, team)
    have = {_key(c) for c in schedule}
    others = [q for q in range(1, len(scenario.teams) + 1) if q != team]
    for t in sorted(range(lo + 1, hi), key=lambda t: (abs(t - mid), t)):
        if t in taken:
            continue
        near = sorted(others, key=lambda q: float(np.linalg.norm(X[q - 1, t] - X[team - 1, t])))
        for q in near:
            c = {"teams": sorted([team, q]), "t": t}
            if _key(c) in have:
                continue
            if _meetable(scenario, c, margins):
                return c
    return None


def _last_iterate(exc: BaseException) -> Array | None:
    result = getattr(exc, "result", None)
    if result is not None and getattr(result, "X", None) is not None:
        return np.asarray(result.X, dtype=np.float64)
    partial = getattr(exc, "partial", None)
    if isinstance(partial, dict) and partial.get("trajectories") is not None:
        return np.asarray(partial["trajectories"], dtype=np.float64)
    return None


def _iterations(exc: BaseException) -> int | None:
    """Iterations a failed solve ran (its log), where it kept one."""
    result = getattr(exc, "result", None)
    log = getattr(result, "log", None)
    if log is None and isinstance(getattr(exc, "partial", None), dict):
        log = exc.partial.get("log")  # type: ignore[attr-defined]
    return None if log is None else len(log)


def _fmt(c: Mapping[str, Any]) -> str:
    a, b, t = _key(c)
    return f"{a},{b},{t}"


def synthesize_schedule(
    scenario: Scenario,
    start: Iterable[Mapping[str, Any]] | None = None,
    settings: SynthesisSettings | None = None,
    admm: Mapping[str, Any] | None = None,
    init: Plan | None = None,
    progress: ProgressFn | None = None,
) -> Plan:
    """A secure plan with a synthesized co-observation schedule (module docstring).

    ``start``: the schedule to grow (items ``{"teams": [a, b], "t": t}``; default the
    scenario's; ``[]`` for none); it is kept whole. ``admm``: settings of the secured ADMM
    planner for each solve (:data:`~baselines.planners.registered.ADMM_DEFAULTS`: ``solver``,
    ``max_iter``, ``rho``, ``strategy``, ``clearance``); ``init``: a plan to start from
    (default: an unsecured plan with ``start``). ``progress`` gets one line per round.

    Returns the plan with ``metadata["synthesis"]``: the start, added and removed
    co-observations, each round's record and the time. Raises :class:`SynthesisError` when no
    secure plan is found in time, :class:`~secenv.errors.InfeasibleProblem` when ``start``
    itself has a co-observation the teams cannot meet or the scenario no plan at all.
    """
    from baselines.planners.admm import Margins
    from baselines.planners.admm.feasibility import infeasibilities
    from baselines.planners.registered import ADMM_DEFAULTS, SECURED, UNSECURED

    cfg = settings or SynthesisSettings()
    if not cfg.time_budget > 0:
        raise InputError(f"--time-budget must be positive seconds, got {cfg.time_budget}")
    if cfg.start not in ("detour", "straight"):
        raise InputError(f"synthesis start must be 'detour' or 'straight', got {cfg.start!r}")
    began = time.perf_counter()
    empty = scenario_without(scenario)
    opts = {**ADMM_DEFAULTS, **dict(admm or {})}
    opts["max_iter"] = SOLVE_ITERS if cfg.solve_iters is None else cfg.solve_iters
    if not int(opts["max_iter"]) >= 1:
        raise InputError(f"synthesis solve_iters must be >= 1, got {opts['max_iter']}")
    for name in ("init", "coobs", "time_budget", "schedule"):
        opts.pop(name, None)
    margins = Margins() if opts.get("clearance") is None else Margins(region=opts["clearance"])
    given: list[Mapping[str, Any]] = (
        list(start)
        if start is not None
        else [{"teams": list(c.teams), "t": c.t} for c in scenario.schedule]
    )
    fixed = [{"teams": sorted(int(x) for x in c["teams"]), "t": int(c["t"])} for c in given]

    def say(message: str) -> None:
        if progress is not None:
            progress(Progress(0, None, f"synthesis: {message}"))

    def left() -> float:
        return cfg.time_budget - (time.perf_counter() - began)

    def solve(schedule: list[dict[str, Any]], base: Plan | None, secured: bool) -> Plan:
        # the whole budget is a backstop; the solve stops by its iterations (repeatable)
        budget = max(left() if cfg.solve_cap is None else min(left(), cfg.solve_cap), 1e-3)
        planner = SECURED if secured else UNSECURED
        s = {**opts, "coobs": [_key(c) for c in schedule], "time_budget": budget, "init": base}
        return planner.plan(empty, s, progress=None)

    schedule = list(fixed)
    rounds: list[dict[str, Any]] = []
    added: list[dict[str, Any]] = []
    if init is not None:
        X = np.array(init.trajectories, dtype=np.float64)
        say(f"starting from the given plan, {len(schedule)} co-observations")
    else:
        t0 = time.perf_counter()
        round_ = detour_lines(empty) if cfg.start == "detour" else None
        first = None if round_ is None else Plan.from_simple(empty, round_, schedule)
        try:  # may prove the start unmeetable (InfeasibleProblem): exit 2
            current = solve(schedule, first, False)
        except InputError:
            raise
        except SolverError as exc:  # its last iterate (else straight lines) is the start
            from baselines.planners.admm.planner import straight_lines

            got = _last_iterate(exc)
            if got is None or not np.all(np.isfinite(got)):
                got = straight_lines(scenario) if round_ is None else round_
            X = got
            say(
                f"the unsecured plan with the {len(schedule)} given co-observations failed in "
                f"{time.perf_counter() - t0:.1f} s; its last iterate is the start"
            )
        else:
            X = np.array(current.trajectories, dtype=np.float64)
            say(
                f"unsecured plan with the {len(schedule)} given co-observations in "
                f"{time.perf_counter() - t0:.1f} s (objective "
                f"{current.metadata['objective']:.4f})"
            )
    found: Plan | None = None
    stop = f"{cfg.max_rounds} rounds"
    for k in range(1, cfg.max_rounds + 1):
        if left() <= 0:
            stop = f"the time budget of {cfg.time_budget:g} s"
            break
        rec: dict[str, Any] = {"round": k, "coobservations": len(schedule)}
        reasons = infeasibilities(empty, schedule, True, margins)
        t0 = time.perf_counter()
        if reasons:
            rec["outcome"] = "pre-check: no secure plan"
            say(
                f"round {k}: {len(schedule)} co-observations, the pre-check proves no secure "
                f"plan meets them ({len(reasons)} reason{'s' * (len(reasons) != 1)}), so more "
                "are added"
            )
        else:
            base = Plan.from_simple(empty, X, schedule)
            try:
                plan = solve(schedule, base, True)
            except InfeasibleProblem as exc:  # a backend's own proof (its margins): split on
                rec["outcome"] = "solver: no secure plan"
                rec["time_s"] = time.perf_counter() - t0
                say(
                    f"round {k}: {len(schedule)} co-observations, the solver proves no secure "
                    f"plan meets them ({str(exc)[:80]}...), so more are added"
                )
            except InputError:
                raise
            except SolverError as exc:
                took = time.perf_counter() - t0
                rec["outcome"] = "secured solve failed"
                rec["time_s"] = took
                rec["iterations"] = _iterations(exc)
                got = _last_iterate(exc)
                if got is not None and got.shape == X.shape and np.all(np.isfinite(got)):
                    X = got
                say(
                    f"round {k}: {len(schedule)} co-observations, the secured solve found no "
                    f"plan in {took:.1f} s, so more are added"
                )
            else:
                took = time.perf_counter() - t0
                X = np.array(plan.trajectories, dtype=np.float64)
                report = audit(plan)
                rec["time_s"] = took
                rec["iterations"] = int(plan.metadata.get("iterations", 0))
                if report.secure:
                    rec["outcome"] = "secure"
                    rounds.append(rec)
                    found = plan
                    say(
                        f"round {k}: {len(schedule)} co-observations, secure plan in "
                        f"{took:.1f} s (objective {plan.metadata['objective']:.4f})"
                    )
                    break
                rec["outcome"] = f"{len(report.vulnerable)} windows vulnerable"
                say(
                    f"round {k}: {len(schedule)} co-observations, secured solve in {took:.1f} "
                    f"s, {len(report.vulnerable)} of {len(report.windows)} windows vulnerable"
                )
        trial = Plan.from_simple(empty, X, schedule)
        report = audit(trial)
        new: list[dict[str, Any]] = []
        team_of = {r.id: r.team for r in trial.robots}
        for w in _targets(report, trial):
            if left() <= 0:  # the candidates' pre-checks cost time too
                break
            p, lo, hi = team_of[w.robot], max(w.t1, w.first.t), w.second.t
            if any(p in c["teams"] and lo < c["t"] < hi for c in new):
                continue  # split already by a co-observation added for the other team
            c = _split(scenario, X, schedule + new, p, w, margins)
            if c is not None:
                new.append(c)
        rec["added"] = [_key(c) for c in new]
        rounds.append(rec)
        if not new and left() <= 0:
            stop = f"the time budget of {cfg.time_budget:g} s"
            break
        if not new:
            stop = (
                f"scenario {scenario.name!r} has one team, and a co-observation needs two"
                if len(scenario.teams) < 2
                else "no vulnerable window left that a co-observation can split"
            )
            break
        say(f"round {k}: adding " + " ".join(f"--coobs {_fmt(c)}" for c in new))
        schedule = sorted(schedule + new, key=lambda c: (c["t"], c["teams"]))
        added += new
    if found is None:
        raise SynthesisError(
            f"schedule synthesis found no secure plan ({stop}; {len(schedule)} co-observations "
            f"reached, {time.perf_counter() - began:.1f} s): to try: a larger --time-budget, or "
            "extra robots that co-observe the teams (--planner flow)",
            {
                "error": "schedule synthesis found no secure plan",
                "scenario": scenario.to_dict(),
                "planner": "admm --schedule auto",
                "schedule": schedule,
                "trajectories": X.tolist(),
                "rounds": rounds,
            },
        )

    plan = found
    removed: list[tuple[int, int, int]] = []
    keep = {_key(c) for c in fixed}
    if cfg.prune:
        plan, gone = _prune(scenario, plan, schedule, keep)
        removed += gone
        schedule = list(plan.metadata["schedule"])
        if gone:
            say(f"pruned {len(gone)}: {len(schedule)} co-observations stay secure")
        if gone and cfg.polish and left() > 1.0:
            t0 = time.perf_counter()
            try:
                better = solve(schedule, plan, True)
            except SolverError:
                better = None
            if (
                better is not None
                and audit(better).secure
                and better.metadata["objective"] >= plan.metadata["objective"]
            ):
                plan, gone = _prune(scenario, better, schedule, keep)
                removed += gone
                schedule = list(plan.metadata["schedule"])
                say(
                    f"re-planned with the {len(schedule)} co-observations left in "
                    f"{time.perf_counter() - t0:.1f} s (objective "
                    f"{plan.metadata['objective']:.4f})"
                )
    plan = _finish(scenario, plan, schedule)
    plan.metadata["synthesis"] = {
        "start": [list(_key(c)) for c in fixed],
        "added": [list(_key(c)) for c in added],
        "removed": [list(r) for r in removed],
        "schedule": [list(_key(c)) for c in schedule],
        "coobservations": len(schedule),
        "rounds": rounds,
        "time_s": time.perf_counter() - began,
        "time_budget": cfg.time_budget,
    }
    say(
        f"{len(schedule)} co-observations ({len(fixed)} given, {len(added)} added, "
        f"{len(removed)} removed), objective {plan.metadata['objective']:.4f}, "
        f"{time.perf_counter() - began:.1f} s"
    )
    return plan


def detour_lines(scenario: Scenario, margin: float = DETOUR_MARGIN) -> Array | None:
    """Start-to-goal paths around the obstacles and forbidden regions, at uniform speed, or
    ``None`` when every straight line is already clear (then the straight lines of Sec. 3.4
    are the start).

    A straight line through a region's middle (``thesis_6_6``'s team 2 through Zone 1) is a
    symmetric start the unsecured ADMM does not leave in its budget; the shortest path of the
    visibility graph over the regions' corners, each pushed ``margin`` outwards, is not. A
    heuristic start only: the solves that follow enforce every constraint."""
    from baselines.planners.admm.planner import straight_lines

    X = straight_lines(scenario)
    polys = scenario.obstacle_polygons() + scenario.forbidden_polygons()
    if not polys:
        return None

    def clear(p: Array, q: Array, tol: float) -> bool:
        return not any(bool(poly.segment_hits(p, q, tol)[0]) for poly in polys)

    ends = [
        (np.asarray(t.start, dtype=np.float64), np.asarray(t.goal, dtype=np.float64))
        for t in scenario.teams
    ]
    if all(clear(s, g, 0.0) for s, g in ends):
        return None
    (x0, y0), (x1, y1) = scenario.bounds
    corners = []
    for poly in polys:
        v = poly.vertices
        for k in range(len(v)):
            a, b = v[k - 1] - v[k], v[(k + 1) % len(v)] - v[k]
            out = -(a / np.linalg.norm(a) + b / np.linalg.norm(b))
            size = float(np.linalg.norm(out))
            if size < 1e-9:
                continue
            p = v[k] + out / size * margin * np.sqrt(2.0)
            if x0 <= p[0] <= x1 and y0 <= p[1] <= y1:
                corners.append(p)
    T = scenario.horizon
    for i, (s0, g0) in enumerate(ends):
        if clear(s0, g0, 0.0):
            continue
        nodes = [s0, g0, *corners]
        n = len(nodes)
        dist = np.full(n, np.inf)
        prev = np.full(n, -1)
        dist[0] = 0.0
        done = np.zeros(n, dtype=bool)
        for _ in range(n):  # Dijkstra on the visibility graph (a few dozen nodes)
            u = int(np.argmin(np.where(done, np.inf, dist)))
            if not np.isfinite(dist[u]) or u == 1:
                break
            done[u] = True
            for w in range(n):
                if done[w] or not clear(nodes[u], nodes[w], 0.9 * margin):
                    continue
                d = dist[u] + float(np.linalg.norm(nodes[w] - nodes[u]))
                if d < dist[w]:
                    dist[w], prev[w] = d, u
        if not np.isfinite(dist[1]):
            continue  # no way round: keep the straight line
        path = [1]
        while path[-1] != 0:
            path.append(int(prev[path[-1]]))
        pts = np.array([nodes[k] for k in reversed(path)])
        seg = np.linalg.norm(np.diff(pts, axis=0), axis=1)
        arc = np.concatenate([[0.0], np.cumsum(seg)])
        s = np.linspace(0.0, arc[-1], T + 1)
        X[i] = np.stack([np.interp(s, arc, pts[:, 0]), np.interp(s, arc, pts[:, 1])], axis=1)
    return X


def scenario_without(scenario: Scenario) -> Scenario:
    """``scenario`` with no co-observation schedule (the synthesis passes its own, and the
    worlds of issue 33's "no schedule" tests are made with it)."""
    d = scenario.to_dict()
    d["schedule"] = []
    return Scenario.from_dict(d, source=f"{scenario.name} (schedule removed)")


def _prune(
    scenario: Scenario, plan: Plan, schedule: list[dict[str, Any]], keep: set[tuple[int, int, int]]
) -> tuple[Plan, list[tuple[int, int, int]]]:
    """Remove, latest first, each co-observation not in ``keep`` whose removal leaves the same
    trajectories secure by the audit (module docstring)."""
    X = np.array(plan.trajectories, dtype=np.float64)
    current = list(schedule)
    gone = []
    for c in sorted(schedule, key=lambda c: -c["t"]):
        if _key(c) in keep:
            continue
        trial = [d for d in current if _key(d) != _key(c)]
        cand = Plan.from_simple(scenario, X, trial)
        if audit(cand).secure:
            current = trial
            gone.append(_key(c))
    if not gone:
        return plan, gone
    meta = dict(plan.metadata)
    meta["schedule"] = current
    out = Plan.from_simple(scenario, X, current, metadata=meta)
    return out.validate(), gone


def _finish(scenario: Scenario, plan: Plan, schedule: list[dict[str, Any]]) -> Plan:
    """The plan on the caller's scenario (its own schedule), the synthesized one in the
    plan's verification events and ``metadata["schedule"]``."""
    meta = dict(plan.metadata)
    meta["schedule"] = schedule
    meta["planner"] = "admm"
    X = np.array(plan.trajectories, dtype=np.float64)
    out = Plan.from_simple(scenario, X, schedule, metadata=meta).validate()
    if not audit(out).secure:  # pragma: no cover - the same trajectories and events
        raise SynthesisError("schedule synthesis: the final plan does not audit secure")
    return out
