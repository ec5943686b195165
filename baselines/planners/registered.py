"""The planners of this package as :class:`secenv.contracts.Planner` objects, with their
command-line options: ``admm`` (secured, Ch. 4), ``admm-unsecured`` (Ch. 3), ``flow``
(cross-trajectory robots secure a plan, Ch. 5), ``apmapf+admm`` (Sec. 4.5.1's pipeline) and
``apmapf`` (its grid plan alone, one cell per step). They are registered through the entry points
of ``pyproject.toml`` (group ``secenv.planners``), so ``secenv plan --planner NAME`` finds them.

This module imports the planners only when one plans, so listing them stays fast.
"""

from __future__ import annotations

import argparse
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any

from secenv.contracts import Progress, ProgressFn
from secenv.errors import InputError
from secenv.plan import Plan, load_plan
from secenv.scenario import Scenario

#: settings of :class:`ADMMPlanner` and their defaults (the ``secenv plan`` options' defaults
#: are read from here; those the solver also has equal its ``ADMMSettings``'s, a test checks)
ADMM_DEFAULTS: dict[str, Any] = {
    "init": None,  # a Plan or a plan file; default: the source plan, else straight lines
    "coobs": (),  # extra co-observations "A,B,T" (or (A, B, T)) added to the schedule
    "max_iter": 400,
    "time_budget": None,
    "rho": 1.0,
    "clearance": None,  # metres kept from regions beyond v_max dt / 2 (Margins.region)
    "strategy": "continuation",  # or "single" (baselines.planners.admm.STRATEGIES)
    # "auto" (IPOPT where it was measured to win, else the ADMM), "admm" or "ipopt"
    # (baselines.planners.ipopt)
    "solver": "auto",
    # "given" (the scenario's schedule and --coobs), "auto" (synthesized from them) or "fresh"
    # (synthesized from --coobs alone, the scenario's schedule dropped;
    # baselines.planners.synthesis)
    "schedule": "given",
}
#: the values of the ``schedule`` setting (``--schedule``)
SCHEDULES = ("given", "auto", "fresh")
#: the values of the ``solver`` setting of the ADMM planners (``--solver``; the IPOPT backend
#: and the rule of ``auto``: :mod:`baselines.planners.ipopt`)
SOLVERS = ("auto", "admm", "ipopt")
#: settings of :class:`FlowPlanner` (a scenario source is planned admm-unsecured first, with
#: the ADMM settings above); the options' defaults are read from here, and a test keeps them
#: equal to ``FlowSettings``'s and ``RRTSettings``'s
FLOW_DEFAULTS: dict[str, Any] = {
    "w_t": 1.0,
    "w_c": 10.0,
    "flow_rho": 0.01,
    "method": "mcf",
    "rrt_iterations": 400,
    "seed": 0,
}


def _settings(given: Mapping[str, Any] | None, defaults: Mapping[str, Any], who: str) -> dict:
    given = dict(given or {})
    unknown = sorted(set(given) - set(defaults))
    if unknown:
        raise InputError(f"{who}: unknown settings {unknown}; known: {sorted(defaults)}")
    return {**defaults, **given}


def _schedule(scenario: Scenario, coobs: Any) -> list[dict[str, Any]]:
    """The scenario's co-observation schedule plus the extra ones, checked."""
    schedule = [{"teams": list(c.teams), "t": c.t} for c in scenario.schedule]
    n, T = len(scenario.teams), scenario.horizon
    for spec in coobs or ():
        try:
            parts = spec.split(",") if isinstance(spec, str) else list(spec)
            a, b, t = (int(x) for x in parts)
        except (ValueError, TypeError):
            raise InputError(f"--coobs {spec!r}: expected TEAM_A,TEAM_B,STEP") from None
        if not (1 <= a <= n and 1 <= b <= n and a != b and 0 <= t <= T):
            raise InputError(
                f"--coobs {spec!r}: need two different teams in 1..{n} and a step in 0..{T}"
            )
        schedule.append({"teams": [a, b], "t": t})
    return schedule


def _stage_bars(
    progress: ProgressFn | None, label: str, max_iter: int
) -> Callable[[dict[str, float]], None] | None:
    """The ADMM's per-iteration callback as progress bars, one per stage (``None`` without
    ``progress``)."""
    if progress is None:
        return None
    stage = {"k": 0}

    def on_iteration(entry: dict[str, float]) -> None:
        if entry["stage"] != stage["k"]:  # a new stage: a new bar
            stage["k"] = entry["stage"]
            progress(Progress(0, None, f"stage {entry['stage']:g} of {entry['stages']:g}"))
        progress(
            Progress(
                int(entry["iter"]),
                max_iter,
                f"{label} stage {entry['stage']:g}/{entry['stages']:g}",
                {
                    "obj": f"{entry['objective']:.3f}",
                    "r": f"{entry['primal']:.1e}",
                    "rho": f"{entry['rho']:.2g}",
                    "ok": bool(entry["feasible"]),
                },
            )
        )

    return on_iteration


def _check_limits(s: Mapping[str, Any]) -> None:
    """The ADMM's ``max_iter`` and ``time_budget`` settings, or an ``InputError`` naming them."""
    if isinstance(s["max_iter"], bool) or not isinstance(s["max_iter"], int):
        raise InputError(f"--max-iter must be an integer, got {s['max_iter']!r}")
    if s["max_iter"] < 1:
        raise InputError(f"--max-iter must be at least 1, got {s['max_iter']}")
    budget = s["time_budget"]
    if budget is not None and not budget > 0:
        raise InputError(f"--time-budget must be positive seconds, got {budget}")


@dataclass(frozen=True)
class ADMMPlanner:
    """ADMM trajectory optimization (Secs. 3.2, 4.3); ``secured``: with reachability
    constraints, so the plan audits with no vulnerable window."""

    secured: bool

    @property
    def summary(self) -> str:
        if self.secured:
            return "ADMM with reachability constraints (secured, Ch. 4)"
        return "ADMM without reachability constraints (Ch. 3)"

    def add_arguments(self, parser: argparse.ArgumentParser) -> None:
        g = parser.add_argument_group("admm and admm-unsecured")
        g.add_argument("--init", help="plan file to initialize from (default: straight lines)")
        g.add_argument(
            "--coobs",
            action="append",
            metavar="A,B,T",
            help="an extra co-observation of teams A and B at step T, added to the "
            "scenario's schedule (repeatable); kept in the plan's verification events",
        )
        g.add_argument(
            "--strategy",
            choices=("continuation", "single"),
            default=ADMM_DEFAULTS["strategy"],
            help="continuation (default): velocity only, then regions, waypoints and "
            "co-observations, then reachability, each stage warm-started from the last (a "
            "single-shot solve follows if the last stage fails); single: one solve of the "
            "whole problem",
        )
        g.add_argument(
            "--max-iter",
            type=int,
            default=ADMM_DEFAULTS["max_iter"],
            help="ADMM iteration limit (of each stage)",
        )
        g.add_argument(
            "--time-budget",
            type=float,
            default=ADMM_DEFAULTS["time_budget"],
            metavar="S",
            help="ADMM wall-clock budget in seconds (default: none); at an infeasible iterate "
            "the error names the residuals and the most violated constraint family (exit 3)",
        )
        g.add_argument(
            "--rho",
            type=float,
            default=ADMM_DEFAULTS["rho"],
            help="initial ADMM penalty (smaller: the first iterations favour the objective)",
        )
        g.add_argument(
            "--clearance",
            type=float,
            default=ADMM_DEFAULTS["clearance"],
            help="metres kept from regions beyond v_max dt / 2 (default 0.02)",
        )
        g.add_argument(
            "--solver",
            choices=SOLVERS,
            default=ADMM_DEFAULTS["solver"],
            help="auto (default): IPOPT for secured problems of at most 8 teams, 25,000 "
            "program rows and 100 field points without obstacles, waypoints or cameras "
            "(measured 5-14x faster at "
            "equal objective, docs/results/planner_ipopt.md), the ADMM otherwise or when "
            "IPOPT does not converge (half of --time-budget, 1000 iterations); a line says "
            "which ran and why. ipopt: the same problem by IPOPT (CasADi); admm: the ADMM "
            "(--strategy, --max-iter and --rho are the ADMM's)",
        )
        g.add_argument(
            "--schedule",
            choices=SCHEDULES,
            default=ADMM_DEFAULTS["schedule"],
            help="given (default): the scenario's co-observations and --coobs; auto: "
            "synthesize the co-observations with the trajectories, starting from those "
            "(split vulnerable windows, re-plan secured, remove the ones not needed; the "
            "plan audits secure or exit 3; --time-budget is the whole synthesis's, default "
            "240 s); fresh: the same from --coobs alone, the scenario's schedule dropped",
        )

    def settings_from_args(self, args: argparse.Namespace) -> dict[str, Any]:
        return {k: getattr(args, k) for k in ADMM_DEFAULTS}

    def plan(
        self,
        source: Scenario | Plan,
        settings: Mapping[str, Any] | None = None,
        progress: ProgressFn | None = None,
    ) -> Plan:
        """The plan by the solver of ``settings["solver"]`` (:func:`_solve`)."""
        from baselines.planners.admm import Margins

        name = "admm" if self.secured else "admm-unsecured"
        s = _settings(settings, ADMM_DEFAULTS, name)
        _check_limits(s)
        if s["solver"] not in SOLVERS:
            raise InputError(f"--solver must be one of {list(SOLVERS)}, got {s['solver']!r}")
        scenario = source.scenario if isinstance(source, Plan) else source
        init = source if isinstance(source, Plan) else None
        if s["init"] is not None:
            init = s["init"]
            if not isinstance(init, Plan):
                init = load_plan(init, scenario=scenario)
        if s["schedule"] not in SCHEDULES:
            raise InputError(f"--schedule must be one of {list(SCHEDULES)}, got {s['schedule']!r}")
        if s["schedule"] != "given":
            return self._synthesize(scenario, init, s, progress)
        schedule = _schedule(scenario, s["coobs"])
        margins = Margins() if s["clearance"] is None else Margins(region=s["clearance"])
        return self._solve(scenario, schedule, init, margins, s, progress)

    def _synthesize(
        self,
        scenario: Scenario,
        init: Plan | None,
        s: Mapping[str, Any],
        progress: ProgressFn | None,
    ) -> Plan:
        """``--schedule auto`` / ``fresh``: :func:`~baselines.planners.synthesis.
        synthesize_schedule` from the given schedule (``fresh``: ``--coobs`` alone)."""
        from baselines.planners.synthesis import (
            DEFAULT_BUDGET,
            SynthesisSettings,
            scenario_without,
            synthesize_schedule,
        )

        if not self.secured:
            raise InputError(
                f"--schedule {s['schedule']} synthesizes a schedule for a secure plan: use "
                "--planner admm (or no --planner), not admm-unsecured"
            )
        base = scenario_without(scenario) if s["schedule"] == "fresh" else scenario
        start = _schedule(base, s["coobs"])
        budget = DEFAULT_BUDGET if s["time_budget"] is None else float(s["time_budget"])
        admm = {k: s[k] for k in ("solver", "max_iter", "rho", "strategy", "clearance")}
        return synthesize_schedule(
            scenario, start, SynthesisSettings(time_budget=budget), admm, init, progress
        )

    def _solve(
        self,
        scenario: Scenario,
        schedule: list[dict[str, Any]],
        init: Plan | None,
        margins: Any,
        s: Mapping[str, Any],
        progress: ProgressFn | None,
    ) -> Plan:
        """``--solver admm``: the ADMM; ``ipopt``: IPOPT (:func:`~baselines.planners.ipopt.
        plan_ipopt`); ``auto``: :func:`~baselines.planners.ipopt.choose_solver`'s pick, and
        the ADMM with the rest of the time budget when IPOPT does not converge in its share
        (:data:`~baselines.planners.ipopt.AUTO_BUDGET_SHARE`, at most
        :data:`~baselines.planners.ipopt.AUTO_MAX_ITER` iterations); were the ADMM to fail
        then, IPOPT's unconverged iterate that meets the constraints is returned.
        ``metadata["solver"]`` names the solver that made the plan, ``metadata["solver_choice"]``
        what was asked and why it ran."""
        from baselines.planners import ipopt
        from baselines.planners.admm import ADMMError

        def say(message: str) -> None:
            if progress is not None:
                progress(Progress(0, None, message))

        def chose(plan: Plan, reason: str, **more: Any) -> Plan:
            plan.metadata["solver_choice"] = {
                "requested": s["solver"],
                "solver": plan.metadata["solver"],
                "reason": reason,
                **more,
            }
            return plan

        budget = s["time_budget"]
        if s["solver"] == "admm":
            return chose(
                self._admm(scenario, schedule, init, margins, s, budget, progress), "--solver admm"
            )
        if s["solver"] == "ipopt":
            plan = ipopt.plan_ipopt(
                scenario, schedule, init, self.secured, margins, budget, ipopt.MAX_ITER, progress
            )
            return chose(plan, "--solver ipopt")
        solver, reason = ipopt.choose_solver(scenario, schedule, self.secured, margins)
        say(f"solver: {solver} (auto: {reason})")
        if solver == "admm":
            return chose(self._admm(scenario, schedule, init, margins, s, budget, progress), reason)
        start = time.perf_counter()
        share = None if budget is None else budget * ipopt.AUTO_BUDGET_SHARE
        kept: Plan | None = None
        try:
            plan = ipopt.plan_ipopt(
                scenario,
                schedule,
                init,
                self.secured,
                margins,
                share,
                ipopt.AUTO_MAX_ITER,
                progress,
            )
        except ipopt.IpoptError as exc:
            failed = str(exc).split("; to try:")[0]
        else:
            if plan.metadata["converged"]:
                return chose(plan, reason)
            kept = plan
            failed = (
                f"stopped unconverged ({plan.metadata['stop']}, {plan.metadata['ipopt_status']}) "
                f"after {plan.metadata['iterations']} iterations"
            )
        spent = time.perf_counter() - start
        say(f"solver: admm (auto fallback: ipopt {failed}, {spent:.1f} s)")
        rest = None if budget is None else max(budget - spent, 1e-3)
        try:
            plan = self._admm(scenario, schedule, init, margins, s, rest, progress)
        except ADMMError as exc:
            if kept is None:
                raise
            say(f"solver: ipopt's unconverged plan kept (the admm fallback failed: {exc})")
            return chose(kept, f"{reason}; the admm fallback failed", admm_error=str(exc))
        return chose(plan, f"auto fallback: ipopt {failed}", ipopt_time_s=spent)

    def _admm(
        self,
        scenario: Scenario,
        schedule: list[dict[str, Any]],
        init: Plan | None,
        margins: Any,
        s: Mapping[str, Any],
        budget: float | None,
        progress: ProgressFn | None,
    ) -> Plan:
        from baselines.planners.admm import ADMMError, ADMMSettings, plan_admm

        name = "admm" if self.secured else "admm-unsecured"
        cfg = ADMMSettings(max_iter=s["max_iter"], rho=s["rho"], time_budget=budget)
        on_iteration = _stage_bars(progress, f"{name} {scenario.name}", cfg.max_iter)
        try:
            plan = plan_admm(
                scenario,
                schedule=schedule,
                init=init,
                secured=self.secured,
                settings=cfg,
                margins=margins,
                progress=on_iteration,
                strategy=s["strategy"],
            )
        except ADMMError as exc:
            if exc.result is not None and exc.partial is None:  # keep the last iterate
                exc.partial = {
                    "error": str(exc),
                    "scenario": scenario.to_dict(),
                    "planner": name,
                    "trajectories": exc.result.X.tolist(),
                    "log": exc.result.log,
                }
            raise
        plan.metadata["solver"] = "admm"
        return plan

    def summary_lines(self, plan: Plan) -> list[str]:
        m = plan.metadata
        solver = m.get("solver", "admm")
        lines = []
        if "synthesis" in m:
            y = m["synthesis"]
            lines.append(
                f"schedule synthesis: {y['coobservations']} co-observations ({len(y['start'])} "
                f"given, {len(y['added'])} added, {len(y['removed'])} removed) in "
                f"{len(y['rounds'])} rounds, {y['time_s']:.1f} s: "
                + " ".join(f"--coobs {a},{b},{t}" for a, b, t in y["schedule"])
            )
        lines += [
            f"{m['planner']} ({solver}): objective {m['objective']:.4f}, diag(Y_T) min "
            f"{m['info_min']:.3f} max {m['info_max']:.3f}, {m['iterations']} iterations, "
            f"{m['solve_time_s']:.1f} s"
            + (f" (IPOPT {m['ipopt_status']})" if solver == "ipopt" else "")
        ]
        for st in m.get("stages", ()):
            if "error" in st:
                lines.append(f"  stage {st['stage']}: failed ({st['time_s']:.1f} s), went on")
            else:
                lines.append(
                    f"  stage {st['stage']} ({', '.join(st['families'])}): {st['iterations']} "
                    f"iterations, objective {st['objective']:.4f}, {st['time_s']:.1f} s"
                    + ("" if st["converged"] else f", not converged ({st['stop']})")
                )
        if not m["converged"]:
            why = "time budget" if m["stop"] == "time_budget" else "iteration limit"
            which = "the last iterate" if solver == "ipopt" else "the best feasible iterate"
            lines.append(
                f"not converged: {which} (iteration {m['kept_iteration']}) at "
                f"the {why} (stop = {m['stop']})"
            )
        lines.append(
            "max violation per constraint: "
            + ", ".join(f"{k} {v:.2e}" for k, v in m["max_violation"].items())
        )
        return lines


@dataclass(frozen=True)
class FlowPlanner:
    """Sub-team flow planning (Ch. 5): cross-trajectory robots co-observe the teams so that the
    plan audits secure; a scenario is planned admm-unsecured first."""

    summary: str = "cross-trajectory robots secure a plan (Ch. 5; a scenario: admm-unsecured first)"

    def add_arguments(self, parser: argparse.ArgumentParser) -> None:
        g = parser.add_argument_group("flow")
        d = FLOW_DEFAULTS
        g.add_argument("--w-t", type=float, default=d["w_t"], help="trajectory-edge weight (5.1)")
        g.add_argument("--w-c", type=float, default=d["w_c"], help="cross-edge weight (5.1)")
        g.add_argument("--flow-rho", type=float, default=d["flow_rho"], help="rho of (5.2a)")
        g.add_argument(
            "--method",
            choices=["mcf", "ip"],
            default=d["method"],
            help="min-cost flow (default, faster) or the K-commodity integer program",
        )
        g.add_argument(
            "--rrt-iterations",
            type=int,
            default=d["rrt_iterations"],
            help="RRT* samples per tree",
        )
        g.add_argument("--seed", type=int, default=d["seed"], help="RRT* seed")

    def settings_from_args(self, args: argparse.Namespace) -> dict[str, Any]:
        keys = [*FLOW_DEFAULTS, *(k for k in ADMM_DEFAULTS if k not in ("clearance", "schedule"))]
        return {k: getattr(args, k) for k in keys if hasattr(args, k)}

    def plan(
        self,
        source: Scenario | Plan,
        settings: Mapping[str, Any] | None = None,
        progress: ProgressFn | None = None,
    ) -> Plan:
        from baselines.planners.flow import FlowSettings, RRTSettings, plan_flow

        admm_keys = set(ADMM_DEFAULTS) - {"clearance", "schedule"}  # a scenario's unsecured plan
        s = _settings(
            settings, {**FLOW_DEFAULTS, **{k: ADMM_DEFAULTS[k] for k in admm_keys}}, "flow"
        )
        flow = FlowSettings(
            w_t=s["w_t"],
            w_c=s["w_c"],
            rho=s["flow_rho"],
            method=s["method"],
            rrt=RRTSettings(iterations=s["rrt_iterations"], seed=s["seed"]),
        )
        if isinstance(source, Plan):
            base = source
        else:
            # the unsecured input keeps d_max + v_max dt / 2 + 0.1 m from every region: closer
            # waypoints cannot be secured by any checkpoint spacing (baselines.planners.flow)
            first = {k: s[k] for k in admm_keys}
            base = ADMMPlanner(secured=False).plan(
                source, {**first, "clearance": source.d_max + 0.1}, progress
            )
        say = None
        if progress is not None:

            def say(msg: str) -> None:
                progress(Progress(0, None, msg))

        return plan_flow(base, flow, progress=say)

    def summary_lines(self, plan: Plan) -> list[str]:
        m = plan.metadata
        lines = []
        for row in m["sequence"]:
            obj = "infeasible" if row["objective"] is None else f"{row['objective']:.4f}"
            lines.append(f"K = {row['K']}: objective {obj}, {row['flows']} non-empty flows")
        lines.append(
            f"flow: {m['flows']} cross-trajectory robots, {m['cross_edges_covered']} cross "
            f"edges covered, objective {m['objective']:.4f}, {m['solve_time_s']:.1f} s"
        )
        return lines


#: settings of :class:`APMAPFPlanner` (the ADMM stage's; the grid stage has none)
APMAPF_DEFAULTS: dict[str, Any] = {
    k: ADMM_DEFAULTS[k] for k in ("max_iter", "time_budget", "rho", "strategy")
}


@dataclass(frozen=True)
class APMAPFPlanner:
    """Sec. 4.5.1's pipeline: an attack-proof grid plan (APMAPF, against the covering
    attacker) gives the co-observation schedule and the initialization; the secured ADMM makes
    it continuous and information-optimal. The scenario's own schedule is not used."""

    summary: str = (
        "APMAPF grid plan -> its schedule and initialization -> secured ADMM (Sec. 4.5.1; the "
        "scenario's schedule is not used)"
    )

    def add_arguments(self, parser: argparse.ArgumentParser) -> None:
        """None of its own: the admm group's --max-iter, --time-budget, --rho and --strategy
        set its ADMM stage."""

    def settings_from_args(self, args: argparse.Namespace) -> dict[str, Any]:
        return {k: getattr(args, k) for k in APMAPF_DEFAULTS if hasattr(args, k)}

    def plan(
        self,
        source: Scenario | Plan,
        settings: Mapping[str, Any] | None = None,
        progress: ProgressFn | None = None,
    ) -> Plan:
        from baselines.planners.admm import ADMMSettings
        from baselines.planners.apmapf.pipeline import plan_apmapf_admm

        s = _settings(settings, APMAPF_DEFAULTS, "apmapf+admm")
        _check_limits(s)
        scenario = source.scenario if isinstance(source, Plan) else source
        cfg = ADMMSettings(max_iter=s["max_iter"], rho=s["rho"], time_budget=s["time_budget"])
        if progress is not None:
            progress(Progress(0, None, f"apmapf {scenario.name}: grid plan (SAT)"))
        on_iteration = _stage_bars(progress, f"apmapf+admm {scenario.name}", cfg.max_iter)
        return plan_apmapf_admm(scenario, cfg, on_iteration, strategy=s["strategy"])

    def summary_lines(self, plan: Plan) -> list[str]:
        return [GRID.summary_lines(plan)[0], *SECURED.summary_lines(plan)]


@dataclass(frozen=True)
class GridPlanner:
    """The grid stage alone: the attack-proof grid plan (covering attacker) as the plan, one
    cell per step, its meetings as the schedule (:func:`~baselines.planners.apmapf.pipeline.
    plan_grid`). Secure by construction, audited like any plan; the scenario's own schedule
    and trajectories are not used. No settings. A scenario with cameras is refused: the grid
    does not model them."""

    summary: str = (
        "APMAPF grid plan alone: one cell (v_max dt) per step, its meetings as the schedule "
        "(secure by construction; the scenario's schedule is not used)"
    )

    def add_arguments(self, parser: argparse.ArgumentParser) -> None:
        """None: the grid plan has no settings."""

    def settings_from_args(self, args: argparse.Namespace) -> dict[str, Any]:
        return {}

    def plan(
        self,
        source: Scenario | Plan,
        settings: Mapping[str, Any] | None = None,
        progress: ProgressFn | None = None,
    ) -> Plan:
        from baselines.planners.apmapf.pipeline import plan_grid

        _settings(settings, {}, "apmapf")
        scenario = source.scenario if isinstance(source, Plan) else source
        if scenario.cameras:
            n = len(scenario.cameras)
            raise InputError(
                f"apmapf: scenario {scenario.name!r} has {n} camera{'s' if n > 1 else ''}; "
                "the grid plan does not model cameras (its robots need not pass them when "
                "they check): use apmapf+admm, whose ADMM stage meets them, or a scenario "
                "without cameras"
            )
        if progress is not None:
            progress(Progress(0, None, f"apmapf {scenario.name}: grid plan (SAT)"))
        return plan_grid(scenario).plan

    def summary_lines(self, plan: Plan) -> list[str]:
        a = plan.metadata["apmapf"]
        return [
            f"apmapf: {a['grid']} x {a['grid']} grid of {a['cell']:g} m cells, "
            f"{len(a['safe_cells'])} safe cells, {len(a['schedule'])} co-observations, "
            f"SAT {a['sat_s']:.1f} s"
        ]


SECURED = ADMMPlanner(secured=True)
UNSECURED = ADMMPlanner(secured=False)
FLOW = FlowPlanner()
APMAPF = APMAPFPlanner()
GRID = GridPlanner()
