"""IPOPT as a backend of the ADMM planner (``secenv plan --planner admm --solver ipopt|auto``).

:func:`plan_ipopt` solves the planner's problem through the reference program of
:mod:`baselines.planners.nlp` (the same objective and constraints with the planner's margins;
reachability sampled at the forbidden regions' boundaries; the lifted ``diag(Y_T)`` formulation
with exact derivatives, CasADi's bundled IPOPT) and returns a normal :class:`~secenv.plan.Plan`:
checked against the true constraints by the independent check
(:func:`~baselines.planners.admm.check.violations`, the audit's exact reachability margin
included) and refused (:class:`IpoptError`, CLI exit 3) when it does not meet them.

:func:`choose_solver` is the rule of ``--solver auto``, from the measurement in
``docs/results/planner_ipopt.md`` (issue 33 item 4): IPOPT for a secured problem of at most
:data:`AUTO_MAX_TEAMS` teams whose program has at most :data:`AUTO_MAX_ROWS` rows and whose
field at most :data:`AUTO_MAX_FIELD_POINTS` points (IPOPT 5-14x faster at equal objective up
to 4 teams, 21% higher objective at equal time at 8 teams x 40 steps, 22,116 rows); the ADMM
otherwise: unsecured problems (the ADMM 3.9x faster on Sec. 3.4 at equal objective), more
teams, rows or field points than measured (16 teams x 60, 131,632 rows: only the ADMM
converged, in 420 s), what the program has no rows for (obstacles, waypoints, cameras), or
CasADi missing.
"""

from __future__ import annotations

import time
from collections.abc import Mapping
from dataclasses import asdict
from typing import Any

import numpy as np

from baselines.planners.admm.check import violations
from baselines.planners.admm.feasibility import check_feasible
from baselines.planners.admm.planner import FEASIBILITY_TOL, Margins, check_size
from baselines.planners.admm.planner import _schedule as checked_schedule
from secenv.contracts import Progress, ProgressFn
from secenv.errors import InputError, SolverError
from secenv.plan import Plan
from secenv.scenario import Scenario

#: ``auto`` picks IPOPT for secured problems of at most this many teams ...
AUTO_MAX_TEAMS = 8
#: ... whose program has at most this many rows (the largest rung IPOPT won had 22,116) ...
AUTO_MAX_ROWS = 25_000
#: ... and whose field has at most this many points (the largest measured: Sec. 3.4's 100; the
#: secured rungs had 20-77). IPOPT's Hessian has a dense block of field points x field points
AUTO_MAX_FIELD_POINTS = 100
#: IPOPT's iteration limit with ``--solver ipopt`` (``--max-iter`` is the ADMM's, per stage)
MAX_ITER = 3000
#: IPOPT's iteration limit under ``auto`` before it falls back to the ADMM (the measured
#: solves that won took 88-310 iterations)
AUTO_MAX_ITER = 1000
#: under ``auto`` with a time budget, IPOPT's share of it (the ADMM fallback gets the rest)
AUTO_BUDGET_SHARE = 0.5
#: how to install the IPOPT backend when CasADi is missing
CASADI_INSTALL = "pip install 'casadi>=3.8,<4'"
#: where the rule of ``auto`` was measured
MEASURED = "docs/results/planner_ipopt.md"
#: the formulation the backend runs (chosen by ``benchmarks/planner.py --variants``)
FORMULATION: dict[str, Any] = {"formulation": "lifted", "hessian": "exact", "tol": 1e-8}


class IpoptError(SolverError):
    """IPOPT gave no plan that meets the true constraints (CLI exit 3); ``partial`` keeps the
    last iterate and the iteration log (``OUTPUT.failed.json``)."""


def casadi_missing() -> str | None:
    """Why CasADi (IPOPT) cannot be used here, or ``None`` when it can."""
    try:
        import casadi  # noqa: F401
    except ImportError as exc:
        return f"casadi is not installed ({exc}); install it with {CASADI_INSTALL}"
    return None


def program_rows(
    scenario: Scenario, schedule: list[dict[str, Any]], secured: bool, margins: Margins
) -> int:
    """Rows of the IPOPT program (no CasADi needed; the scenario must be supported)."""
    from baselines.planners.nlp import NLP

    return NLP.build(scenario, secured, margins, schedule).n_rows


def choose_solver(
    scenario: Scenario, schedule: list[dict[str, Any]], secured: bool, margins: Margins
) -> tuple[str, str]:
    """``(solver, why)`` by the measured rule (module docstring): ``"ipopt"`` or ``"admm"``."""
    from baselines.planners.nlp import unsupported

    teams = len(scenario.teams)
    if not secured:
        return "admm", (
            "unsecured problem: the ADMM was 3.9x faster than IPOPT at equal objective on "
            f"Sec. 3.4 ({MEASURED})"
        )
    if teams > AUTO_MAX_TEAMS:
        return "admm", (
            f"{teams} teams > {AUTO_MAX_TEAMS}: at 16 teams only the ADMM converged ({MEASURED})"
        )
    missing = unsupported(scenario, secured)
    if missing is not None:
        return "admm", f"the IPOPT program has no {missing} rows"
    points = len(scenario.field_points())
    if points > AUTO_MAX_FIELD_POINTS:
        return "admm", (
            f"{points:,} field points > {AUTO_MAX_FIELD_POINTS}: IPOPT was measured up to "
            f"{AUTO_MAX_FIELD_POINTS} ({MEASURED})"
        )
    rows = program_rows(scenario, schedule, secured, margins)
    if rows > AUTO_MAX_ROWS:
        return "admm", (
            f"{rows:,} rows > {AUTO_MAX_ROWS:,}: IPOPT was measured to win up to 22,116 "
            f"({MEASURED})"
        )
    why = casadi_missing()
    if why is not None:
        return "admm", why
    return "ipopt", (
        f"secured, {teams} teams <= {AUTO_MAX_TEAMS}, {rows:,} rows <= {AUTO_MAX_ROWS:,}, "
        f"{points} field points <= {AUTO_MAX_FIELD_POINTS}: IPOPT was 5-14x faster at equal "
        f"objective there ({MEASURED})"
    )


def plan_ipopt(
    scenario: Scenario,
    schedule: list[dict[str, Any]],
    init: Plan | None = None,
    secured: bool = True,
    margins: Margins | None = None,
    time_budget: float | None = None,
    max_iter: int = MAX_ITER,
    progress: ProgressFn | None = None,
) -> Plan:
    """The ADMM planner's problem solved by IPOPT, as a plan (module docstring).

    ``schedule``: the co-observations (checked); ``init``: a plan to start from (default:
    straight lines). ``time_budget`` caps the whole call, set-up included (CasADi's solver
    construction, about a second at 4 teams x 30 steps, cannot be cut short). The proofs that
    no plan exists (:func:`~baselines.planners.admm.feasibility.check_feasible`) run first, as
    for the ADMM (``InfeasibleError``, exit 2). Returns the plan with
    ``metadata["converged"]`` true when IPOPT converged, or its last iterate as not converged
    (``metadata["stop"]``: ``time_budget`` or ``max_iter``) when that meets the true
    constraints; raises :class:`IpoptError` otherwise, ``InputError`` (exit 2) when CasADi is
    missing or the program cannot express the problem. ``progress`` gets a line per phase and
    each IPOPT iteration.
    """
    from baselines.planners.nlp import NLP, solve_ipopt, unsupported

    margins = margins or Margins()
    name = "admm" if secured else "admm-unsecured"
    start = time.perf_counter()
    missing = casadi_missing()
    if missing is not None:
        raise InputError(f"--solver ipopt: {missing}")
    why = unsupported(scenario, secured)
    if why is not None:
        raise InputError(
            f"--solver ipopt: scenario {scenario.name!r} needs {why} rows, which the IPOPT "
            "program does not have; use --solver admm (or auto)"
        )
    check_size(scenario)
    try:
        schedule = checked_schedule(scenario, schedule)
    except ValueError as exc:
        raise InputError(f"--solver ipopt: {exc}") from None
    check_feasible(scenario, schedule, secured, margins)

    def say(message: str) -> None:
        if progress is not None:
            progress(Progress(0, None, message))

    X0 = None if init is None else np.asarray(init.trajectories, dtype=np.float64)
    try:
        nlp = NLP.build(scenario, secured, margins, schedule, X0)
    except ValueError as exc:
        raise InputError(f"--solver ipopt: {exc}") from None
    init_name = (
        "straight lines"
        if init is None
        else f"plan {init.metadata.get('planner', 'given')} {init.digest()[:12]}"
    )
    say(
        f"ipopt {scenario.name}: building the program ({nlp.n:,} variables, {nlp.n_rows:,} "
        "rows, exact derivatives)"
    )
    label = f"ipopt {scenario.name}"

    def on_iteration(entry: Mapping[str, float]) -> bool:
        if progress is not None:
            if entry["iter"] == 0:
                say(f"ipopt {scenario.name}: solving")
            progress(
                Progress(
                    int(entry["iter"]),
                    max_iter,
                    label,
                    {"obj": f"{entry['objective']:.3f}", "inf": f"{entry['primal']:.1e}"},
                )
            )
        return False

    budget = None if time_budget is None else time_budget - (time.perf_counter() - start)
    if budget is not None:
        budget = max(budget, 1e-3)
    r = solve_ipopt(
        nlp,
        budget,
        FORMULATION["hessian"],
        FORMULATION["formulation"],
        FORMULATION["tol"],
        max_iter,
        on_iteration,
    )
    elapsed = time.perf_counter() - start
    say(f"ipopt {scenario.name}: {r.status} after {r.iterations} iterations ({elapsed:.1f} s)")
    worst = violations(scenario, r.X, schedule, secured)
    bad = {k: v for k, v in worst.items() if v > FEASIBILITY_TOL}
    log = [[e["iter"], e["objective"], e["primal"]] for e in r.log]
    if r.stop not in ("converged", "time_budget", "max_iter") or bad:
        detail = ", ".join(f"{k} {v:.2e}" for k, v in worst.items())
        if r.stop == "time_budget":
            head = (
                f"time budget of {time_budget:g} s ran out ({elapsed:.1f} s, "
                f"{r.iterations} IPOPT iterations)"
            )
        else:
            head = (
                f"IPOPT stopped with {r.status} after {r.iterations} iterations ({elapsed:.1f} s)"
            )
        violated = f"; its iterate violates the true constraints (m): {detail}" if bad else ""
        raise IpoptError(
            f"{head}{violated}; to try: --solver admm, or a larger --time-budget",
            {
                "error": head + violated,
                "scenario": scenario.to_dict(),
                "planner": name,
                "solver": "ipopt",
                "ipopt_status": r.status,
                "trajectories": r.X.tolist(),
                "log_columns": ["iter", "objective", "primal"],
                "log": log,
            },
        )
    field = nlp.field
    y = field.final_information(r.X)
    meta = {
        "planner": name,
        "solver": "ipopt",
        "objective": float(field.objective(r.X)),
        "objective_name": f"softmin_beta(diag(Y_T)), beta = {field.beta}",
        "info_min": float(y.min()),
        "info_max": float(y.max()),
        "iterations": r.iterations,
        "schedule": schedule,
        "converged": r.stop == "converged",
        "stop": r.stop,
        "ipopt_status": r.status,
        "solve_time_s": elapsed,
        "setup_time_s": r.setup,
        "variables": nlp.n,
        "rows": nlp.n_rows,
        "max_violation": worst,
        "log_columns": ["iter", "objective", "primal"],
        "log": log,
        "kept_iteration": r.iterations,
        "settings": {"max_iter": max_iter, "time_budget": time_budget, **FORMULATION},
        "margins": asdict(margins),
        "init": init_name,
        "strategy": "ipopt",
    }
    return Plan.from_simple(scenario, r.X, schedule, metadata=meta).validate()
