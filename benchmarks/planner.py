"""ADMM planner vs scipy SLSQP and IPOPT (through CasADi) on the same problems: the Sec. 3.4
scenario (velocity constraints), a small secured problem (co-observations and reachability) and,
with ``--ladder``, a ladder of sizes (2 to 16 teams, T 20 to 60, secured and not).

Same objective (smooth-min information), same constraints with the planner's margins (speed
limit, workspace bounds, fixed start/goal, co-observations; secured: reachability), same
straight-line initialization. The reference program is :class:`baselines.planners.nlp.NLP`:
SLSQP gets its numpy rows with their exact Jacobians, IPOPT the same rows as CasADi expressions
with exact derivatives by CasADi's AD (the lifted formulation, chosen by ``--variants``: see
:data:`~baselines.planners.nlp.FORMULATIONS`). Reachability is sampled there:
``|p - f1| + |p - f2| - 2a >= 0`` at 64 points ``p`` on every forbidden region's boundary for
every window ellipse (foci ``f1, f2``, semi-major axis ``a`` with the audit's slack and the
planner's margin); the ADMM uses the exact ellipse-polygon map. Region avoidance is not a row:
the reachability rows keep every window's ellipse, which holds the whole path of the window, off
the regions, and the independent check covers it.

Every result is scored the same way: the objective by :meth:`InformationField.objective` on its
trajectories, the largest true-constraint violation by
:func:`~baselines.planners.admm.check.violations` (no margins; region avoidance and, secured,
the audit's exact reachability margin included) and the audit (:func:`secenv.security.audit`:
vulnerable windows of the plan, on the world with its forbidden regions also for the unsecured
problems, which are the same worlds without their regions). Times are wall seconds of the whole
call (IPOPT: building the CasADi expressions and derivatives, then the solve, both shown).
Each solve is capped by ``--budget`` seconds (ADMM: ``time_budget``; SLSQP: stopped at the
first evaluation past it, its last iterate kept; IPOPT: ``max_wall_time``); a capped solve is
reported as a timeout.

The ladder's problems (:func:`lanes`) stack the small secured problem: pairs of teams crossing
the field in lanes, co-observing every 4 steps, with a forbidden square beside each pair.

    python benchmarks/planner.py [--scenario thesis_3_4_free] [--maxiter 300] [--budget 90]
        [--ladder] [--variants] [--out docs/results/planner_ipopt.md]

CasADi (with its bundled IPOPT) is a reference the benchmark needs: without it the script exits
with a message (``pip install -e '.[dev]'``).
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from scipy.optimize import minimize

from baselines.planners.admm import ADMMSettings, plan_admm
from baselines.planners.admm.check import violations
from baselines.planners.admm.problems import SMALL_SECURED
from baselines.planners.admm.solver import ADMMError, BudgetError
from baselines.planners.nlp import NLP, solve_ipopt
from secenv.mapping import InformationField
from secenv.outputs import atomic_write_text
from secenv.plan import Plan
from secenv.scenario import Scenario, load_scenario
from secenv.security import audit

#: the secured problem (a copy with its own name: the tests plan the same one)
SECURED = {**SMALL_SECURED, "name": "secured_small"}
#: the ladder: (teams, horizon)
LADDER = ((2, 20), (4, 30), (8, 40), (16, 60))
#: IPOPT as the tables run it (chosen by ``--variants``)
IPOPT = {"formulation": "lifted", "hessian": "exact"}
#: SLSQP is not run where its dense constraint Jacobian alone would exceed this (bytes)
SLSQP_MAX_JACOBIAN = 2**30
#: two objectives count as equal within this fraction (of the larger magnitude)
EQUAL = 0.01


def lanes(teams: int, horizon: int) -> dict[str, Any]:
    """The ladder's problem: :data:`SMALL_SECURED` stacked and stretched.

    ``teams / 2`` pairs, pair ``k`` in the band ``4k <= y <= 4k + 4`` with its two lanes at
    ``4k + 1.5`` and ``4k + 2.5`` from ``x = 0.5`` to ``W - 0.5`` (``W = 1 + T/4``: half the
    speed limit on the straight line), co-observing at ``t = 4, 8, ...``, and a 0.6 m forbidden
    square 0.6 m above the upper lane (at ``x = 2.5`` for ``T <= 16``, else ``W/2 +- 1``,
    alternating between pairs). ``lanes(2, 16)`` is :data:`SMALL_SECURED`. The field spacing
    grows with the area to keep about 80 field points (at least 1 m).
    """
    if teams < 2 or teams % 2:
        raise ValueError(f"lanes: an even number of teams from 2, got {teams}")
    if horizon < 8:
        raise ValueError(f"lanes: a horizon of at least 8 steps, got {horizon}")
    W, H = 1.0 + horizon / 4.0, 2.0 * teams
    spacing = max(1.0, math.ceil(math.sqrt(W * H / 80.0) * 4) / 4)
    team_list: list[dict[str, Any]] = []
    schedule: list[dict[str, Any]] = []
    forbidden: list[dict[str, Any]] = []
    for k in range(teams // 2):
        y = 4.0 * k
        team_list += [
            {"start": [0.5, y + 1.5], "goal": [W - 0.5, y + 1.5]},
            {"start": [0.5, y + 2.5], "goal": [W - 0.5, y + 2.5]},
        ]
        schedule += [{"teams": [2 * k + 1, 2 * k + 2], "t": t} for t in range(4, horizon, 4)]
        cx = 2.5 if horizon <= 16 else W / 2 + (-1.0 if k % 2 else 1.0)
        box = [[cx - 0.3, y + 3.1], [cx + 0.3, y + 3.1], [cx + 0.3, y + 3.7], [cx - 0.3, y + 3.7]]
        forbidden.append({"name": f"F{k + 1}", "vertices": box})
    return {
        "name": f"lanes_{teams}x{horizon}",
        "bounds": [[0, 0], [W, H]],
        "horizon": horizon,
        "v_max": 0.5,
        "d_max": 0.4,
        "forbidden": forbidden,
        "teams": team_list,
        "schedule": schedule,
        "field": {"spacing": spacing},
    }


def unsecured(spec: dict[str, Any]) -> Scenario:
    """The world without its forbidden regions (the unsecured problem of the ladder)."""
    return Scenario.from_dict({**spec, "name": f"{spec['name']}_free", "forbidden": []})


@dataclass
class Result:
    """One solver on one problem, scored the same way for every solver."""

    solver: str
    status: str  # "ok", "timeout", "failed: ...", "not run: ..."
    time: float = float("nan")
    objective: float = float("nan")
    violation: float = float("nan")
    vulnerable: str = "-"
    notes: str = ""
    X: Any = field(default=None, repr=False)

    def valid(self, secured: bool) -> bool:
        """A plan: it meets every true constraint (and, secured, audits secure)."""
        if self.X is None or not self.violation <= 1e-6:
            return False
        return not secured or self.vulnerable.startswith("0 ")


def score(r: Result, sc: Scenario, world: Scenario, secured: bool) -> Result:
    if r.X is None:
        return r
    X = np.asarray(r.X)
    r.objective = InformationField.from_scenario(sc).objective(X)
    r.violation = max(violations(sc, X, secured=secured).values())
    schedule = [{"teams": list(c.teams), "t": c.t} for c in sc.schedule]
    rep = audit(Plan.from_simple(world, X, schedule))
    r.vulnerable = f"{len(rep.vulnerable)} of {len(rep.windows)}"
    return r


def run_admm(sc: Scenario, secured: bool, budget: float) -> Result:
    t0 = time.perf_counter()
    try:
        plan = plan_admm(sc, secured=secured, settings=ADMMSettings(time_budget=budget))
    except BudgetError as exc:
        X = exc.result.X if exc.result is not None else None
        why = "no feasible iterate yet"
        return Result("ADMM", "timeout", time.perf_counter() - t0, notes=why, X=X)
    except ADMMError as exc:
        X = exc.result.X if exc.result is not None else None
        msg = str(exc).split(";")[0][:80]
        return Result("ADMM", f"failed: {msg}", time.perf_counter() - t0, X=X)
    elapsed = time.perf_counter() - t0
    m = plan.metadata
    status = "timeout" if m["stop"] == "time_budget" else "ok"
    notes = f"{m['iterations']} iterations ({m['strategy']}), stop: {m['stop']}"
    return Result("ADMM", status, elapsed, notes=notes, X=np.array(plan.trajectories))


class _OutOfTime(Exception):
    pass


def run_slsqp(nlp: NLP, maxiter: int, budget: float) -> Result:
    rows = nlp.constraints(nlp.X0).size
    need = 8 * rows * nlp.n
    if need > SLSQP_MAX_JACOBIAN:
        return Result(
            "SLSQP",
            f"not run: {rows:,} rows x {nlp.n:,} variables, a dense Jacobian of "
            f"{need / 2**30:.1f} GiB",
        )
    t0 = time.perf_counter()
    last = {"x": nlp.X0[nlp.free].copy(), "nit": 0}
    free = nlp.free.ravel()

    def clock() -> None:
        if time.perf_counter() - t0 > budget:
            raise _OutOfTime

    def fun(x: np.ndarray) -> tuple[float, np.ndarray]:
        clock()
        return nlp.objective(x)

    def keep(x: np.ndarray) -> None:
        last["x"], last["nit"] = x.copy(), last["nit"] + 1

    constraints = [
        {
            "type": "ineq",
            "fun": lambda x: nlp.velocity(nlp.full(x)),
            "jac": lambda x: nlp.velocity_jac(nlp.full(x))[:, free],
        }
    ]
    if nlp.pairs or nlp.windows:
        constraints.append(
            {
                "type": "ineq",
                "fun": lambda x: nlp.rows(nlp.full(x)),
                "jac": lambda x: (clock(), nlp.rows_jac(nlp.full(x))[:, free])[1],
            }
        )
    try:
        res = minimize(
            fun,
            nlp.X0[nlp.free],
            jac=True,
            method="SLSQP",
            bounds=list(zip(nlp.lo, nlp.hi, strict=True)),
            constraints=constraints,
            callback=keep,
            options={"maxiter": maxiter, "ftol": 1e-9},
        )
    except _OutOfTime:
        elapsed = time.perf_counter() - t0
        notes = f"stopped after {last['nit']} iterations, the last iterate kept"
        return Result("SLSQP", "timeout", elapsed, notes=notes, X=nlp.full(last["x"]))
    elapsed = time.perf_counter() - t0
    status = "ok" if res.status == 0 else f"failed: status {res.status}"
    if res.status == 9:
        status = "iteration limit"
    notes = f"{res.nit} iterations, status {res.status}: {res.message}"
    return Result("SLSQP", status, elapsed, notes=notes, X=nlp.full(res.x))


def run_ipopt(nlp: NLP, budget: float, **how: Any) -> Result:
    how = {**IPOPT, **how}
    r = solve_ipopt(nlp, budget, **how)
    status = "ok" if r.success else r.status
    if r.status == "Maximum_WallTime_Exceeded":
        status = "timeout"
    notes = f"{r.iterations} iterations, {r.status}; set-up {r.setup:.2f} s + solve {r.time:.2f} s"
    return Result("IPOPT", status, r.setup + r.time, notes=notes, X=r.X)


def _verdict(a: Result, i: Result, secured: bool) -> str:
    """IPOPT against ADMM on one problem (module constants: :data:`EQUAL`)."""
    if not (a.valid(secured) and i.valid(secured)):
        bad = [r.solver for r in (a, i) if not r.valid(secured)]
        return f"{' and '.join(bad)}: no valid plan"
    big = max(abs(a.objective), abs(i.objective), 1e-9)
    d = (i.objective - a.objective) / big
    faster = "IPOPT" if i.time < a.time else "ADMM"
    ratio = max(a.time, i.time) / min(a.time, i.time)
    if abs(d) <= EQUAL:
        return f"equal objective ({100 * d:+.1f}%): {faster} {ratio:.1f}x faster"
    better = "IPOPT" if d > 0 else "ADMM"
    if better == faster:
        return f"{better} wins: {100 * abs(d):.1f}% higher objective and {ratio:.1f}x faster"
    return f"trade-off: {better} {100 * abs(d):.1f}% higher objective, {faster} {ratio:.1f}x faster"


#: (problem, secured, IPOPT against ADMM) of every :func:`compare` call
verdicts: list[tuple[str, bool, str]] = []

HEADER = (
    "| problem | secured | variables / rows | solver | status | time [s] | objective | "
    "max violation [m] | vulnerable windows | time / ADMM | objective - ADMM | notes |",
    "|---|---|---|---|---|---|---|---|---|---|---|---|",
)


def compare(
    label: str,
    sc: Scenario,
    world: Scenario,
    secured: bool,
    maxiter: int,
    budget: float,
    lines: list[str],
) -> list[Result]:
    """The three solvers on one problem; its table rows appended to ``lines`` (and printed)."""
    nlp = NLP.build(sc, secured)
    size = f"{nlp.n} / {nlp.constraints(nlp.X0).size}"
    out = [
        score(run_admm(sc, secured, budget), sc, world, secured),
        score(run_slsqp(nlp, maxiter, budget), sc, world, secured),
        score(run_ipopt(nlp, budget), sc, world, secured),
    ]
    a = out[0]
    for r in out:
        ratio = f"{r.time / a.time:.3g}x" if r.time == r.time and a.time == a.time else "-"
        diff = r.objective - a.objective
        diff_s = f"{diff:+.4f}" if diff == diff else "-"
        obj = f"{r.objective:.4f}" if r.objective == r.objective else "-"
        viol = f"{r.violation:.1e}" if r.violation == r.violation else "-"
        t = f"{r.time:.2f}" if r.time == r.time else "-"
        lines.append(
            f"| {label} | {'yes' if secured else 'no'} | {size} | {r.solver} | {r.status} | {t} | "
            f"{obj} | {viol} | {r.vulnerable} | {ratio} | {diff_s} | {r.notes} |"
        )
        print(lines[-1], flush=True)
    verdicts.append((label, secured, _verdict(a, out[2], secured)))
    return out


def variants(budget: float, lines: list[str]) -> None:
    """The IPOPT formulations side by side (how :data:`IPOPT` was chosen)."""
    lines += [
        "",
        "| problem | formulation | Hessian | status | set-up [s] | solve [s] | iterations | "
        "objective | max violation [m] |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    problems = [
        (Scenario.from_dict(SECURED), True),
        (load_scenario("thesis_3_4_free"), False),
        (Scenario.from_dict(lanes(4, 30)), True),
    ]
    for sc, secured in problems:
        nlp = NLP.build(sc, secured)
        runs = [
            ("lifted", "exact"),
            ("lifted", "limited-memory"),
            ("direct", "limited-memory"),
            ("callback", "limited-memory"),
        ]
        if nlp.n <= 100:  # its dense Hessian: minutes to build beyond (module doc)
            runs.append(("direct", "exact"))
        for form, hess in runs:
            r = solve_ipopt(nlp, budget, hessian=hess, formulation=form)
            viol = max(violations(sc, r.X, secured=secured).values())
            lines.append(
                f"| {sc.name} | {form} | {hess} | {r.status} | {r.setup:.2f} | {r.time:.2f} | "
                f"{r.iterations} | {nlp.field.objective(r.X):.4f} | {viol:.1e} |"
            )
            print(lines[-1], flush=True)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--scenario", default="thesis_3_4_free", help="a velocity-only scenario")
    ap.add_argument("--maxiter", type=int, default=300, help="SLSQP iteration limit")
    ap.add_argument("--budget", type=float, default=90.0, help="seconds per solve (each solver)")
    ap.add_argument("--ladder", action="store_true", help="also the ladder of sizes")
    ap.add_argument(
        "--rungs", help="the ladder's rungs to run, as TEAMSxT,... (default: all of LADDER)"
    )
    ap.add_argument("--secured-only", action="store_true", help="the ladder: secured only")
    ap.add_argument("--no-base", action="store_true", help="skip Sec. 3.4 and secured_small")
    ap.add_argument("--variants", action="store_true", help="also IPOPT's formulations")
    ap.add_argument("--out", help="write the tables (Markdown) to this file")
    args = ap.parse_args(argv)
    try:
        import casadi
    except ImportError:
        raise SystemExit(
            "benchmarks/planner.py: CasADi (the IPOPT reference) is not installed; "
            "pip install -e . (a core dependency since issue 33; or pip install 'casadi>=3.8,<4')"
        ) from None
    sc = load_scenario(args.scenario)
    if sc.forbidden or sc.obstacles or sc.schedule or sc.waypoints or sc.cameras:
        raise SystemExit("this benchmark compares velocity-only problems (e.g. thesis_3_4_free)")
    t_start = time.perf_counter()
    lines: list[str] = [*HEADER]
    for h in HEADER:
        print(h)
    # the benchmark's own two problems: SLSQP keeps its iteration limit (it needs about 2 min
    # for 300 iterations of Sec. 3.4)
    base = max(args.budget, 300.0)
    if not args.no_base:
        compare(sc.name, sc, sc, False, args.maxiter, base, lines)
        small = Scenario.from_dict(SECURED)
        compare(small.name, small, small, True, args.maxiter, base, lines)
    rungs = LADDER
    if args.rungs:
        rungs = tuple(tuple(int(v) for v in r.split("x")) for r in args.rungs.split(","))
    for teams, horizon in rungs if args.ladder else ():
        spec = lanes(teams, horizon)
        world = Scenario.from_dict(spec)
        label = f"{spec['name']} ({teams} teams, T {horizon})"
        if not args.secured_only:
            compare(label, unsecured(spec), world, False, args.maxiter, args.budget, lines)
        compare(label, world, world, True, args.maxiter, args.budget, lines)
    lines += ["", "| problem | secured | IPOPT against ADMM |", "|---|---|---|"]
    lines += [f"| {p} | {'yes' if s else 'no'} | {v} |" for p, s, v in verdicts]
    for line in lines[-len(verdicts) - 2 :]:
        print(line)
    if args.variants:
        variants(args.budget, lines)
    total = time.perf_counter() - t_start
    print(f"total {total:.0f} s; casadi {casadi.__version__}")
    if args.out:
        command = "python " + " ".join(["benchmarks/planner.py", *sys.argv[1:]])
        head = [
            f"<!-- written by `{command}`: {total:.0f} s, CasADi {casadi.__version__} -->",
            "",
        ]
        atomic_write_text(Path(args.out), "\n".join(head + lines) + "\n")
        print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
