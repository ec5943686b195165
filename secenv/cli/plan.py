"""``secenv plan``: run a planner of :data:`secenv.registry.planners` on a scenario or a plan,
audit the result and save it. Each planner adds its own options (``PlannerOptions``)."""

from __future__ import annotations

import argparse
import shlex
import sys
from pathlib import Path
from typing import Any

from secenv import registry
from secenv.cli.common import load_any
from secenv.cli.front import AUTO
from secenv.contracts import PlannerOptions, Progress
from secenv.errors import EXIT_SOLVER, InputError, SolverError
from secenv.outputs import PLAN_SUFFIXES, OutputError, atomic_write_text, check_file, dumps

EPILOG = (
    "with no --planner (or --planner auto) the stages run in turn until one finds a plan: the "
    "secured ADMM on the given schedule (the scenario's and --coobs), schedule synthesis "
    "(co-observations added where the audit finds windows vulnerable, as --schedule auto; with "
    "--schedule auto or fresh the first stage is skipped), then the flow planner (extra robots "
    "co-observe the teams); each stage says what it did and why the next runs, the plan records "
    "which found it (metadata front_door). exit status: 0 plan written (a feasible ADMM iterate "
    "at the iteration limit or the time budget is written too, reported as not converged); 2 bad"
    " input, including a problem proved to have no plan before iterating (the reasons are "
    "printed: a goal out of reach, a waypoint or camera that cannot be visited in time, teams "
    "that cannot meet for a co-observation, a window attackable in every plan, a co-observation "
    "whose two teams have no places from which their windows can be secured), and with no "
    "--planner: the last stage proved it; 3 no plan found (ADMM did not reach a feasible point "
    "in --max-iter iterations or --time-budget seconds, or schedule synthesis or the flow planner "
    "failed; the last "
    "iterate goes to OUTPUT.failed.json); 4 internal error; 130 interrupted"
)
SOLVER_EPILOG = (
    "solver of admm and admm-unsecured: --solver auto (default) runs IPOPT on secured problems "
    "of at most 8 teams, 25,000 program rows and 100 field points without obstacles, "
    "waypoints or cameras, where "
    "it was measured 5-14x faster at equal objective (docs/results/planner_ipopt.md), and the "
    "ADMM otherwise or when IPOPT does not converge in half of --time-budget; a line says "
    "which ran and why. With --solver ipopt an iterate that misses the true constraints is "
    "exit 3, and a missing casadi exit 2 (pip install 'casadi>=3.8,<4')"
)


class _Bar:
    """Planner progress: a tqdm bar for counted steps, a line for each phase."""

    def __init__(self) -> None:
        self.bar: Any = None  # a tqdm bar while a counted phase runs

    def __call__(self, p: Progress) -> None:
        if p.total is None:
            self.close()
            print(p.message, flush=True)
            return
        if self.bar is None:
            from tqdm import tqdm

            self.bar = tqdm(total=p.total, desc=p.message, unit="it")
        self.bar.update(p.step - self.bar.n)
        self.bar.set_postfix(p.values)

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()
            self.bar = None


def _summary(name: str) -> str:
    try:
        return registry.planners.summary(name)
    except InputError as exc:
        return f"(not available: {exc})"


class PlanCommand:
    help = (
        "plan a scenario: with no --planner the secured ADMM, then schedule synthesis, then the "
        "flow planner's extra robots; or one planner by name (ADMM, Ch. 3-4; flow, Ch. 5)"
    )
    epilog = f"{EPILOG}. {SOLVER_EPILOG}"

    def add_arguments(self, parser: argparse.ArgumentParser) -> None:
        parser.add_argument(
            "target", help="scenario (or a plan: admm uses it as initialization, flow secures it)"
        )
        names = registry.planners.names()
        parser.add_argument(
            "--planner",
            default=AUTO,
            help=f"{AUTO} (default): the stages in turn, the secured ADMM, schedule synthesis "
            "(--schedule auto), the flow planner, until one finds a plan; "
            + "; ".join(f"{n}: {_summary(n)}" for n in names)
            + " (or a package.module:planner reference; secenv list planners)",
        )
        parser.add_argument("-o", "--output", default="plan.json", help="plan file to write")
        seen: set[type] = set()
        for n in names:
            try:
                planner = registry.planners.get(n)
            except InputError as exc:  # a broken plugin must not break the other planners
                print(f"secenv: planner {n!r} is not available: {exc}", file=sys.stderr)
                continue
            if isinstance(planner, PlannerOptions) and type(planner) not in seen:
                seen.add(type(planner))
                planner.add_arguments(parser)

    def run(self, args: argparse.Namespace) -> int:
        check_file(args.output, PLAN_SUFFIXES, "plan file (-o)")
        if args.planner == AUTO:
            return self._front_door(args)
        planner = registry.planners.get(args.planner)
        settings = planner.settings_from_args(args) if isinstance(planner, PlannerOptions) else {}
        target = load_any(args.target)
        bar = _Bar()
        try:
            plan = planner.plan(target, settings, progress=bar)
        except InputError:  # a problem proved to have no plan, before iterating: exit 2
            raise
        except SolverError as exc:
            bar.close()
            print(f"error: {exc}", file=sys.stderr)
            _keep_partial(args, exc.partial)
            return EXIT_SOLVER
        finally:
            bar.close()
        return self._finish(args, planner, plan)

    def _front_door(self, args: argparse.Namespace) -> int:
        """No ``--planner``: the stages of :mod:`secenv.cli.front` in turn."""
        from secenv.cli.front import front_door, progress_line

        target = load_any(args.target)
        bar = _Bar()
        try:
            out = front_door(target, args, bar, progress_line(bar))
        finally:
            bar.close()
        if out.plan is None:
            print(f"error: {out.error}", file=sys.stderr)
            _keep_partial(args, out.partial)
            return out.code
        return self._finish(args, out.planner, out.plan)

    def _finish(self, args: argparse.Namespace, planner: Any, plan: Any) -> int:
        """The plan found: its summary, its audit, the file."""
        from secenv.security import audit

        argv = getattr(args, "argv", None)
        if argv is not None:
            plan.metadata["command"] = shlex.join(["secenv", *argv])
        if isinstance(planner, PlannerOptions):
            for line in planner.summary_lines(plan):
                print(line)
        report = audit(plan)
        print(f"audit: {len(report.vulnerable)} vulnerable windows of {len(report.windows)}")
        print(f"wrote {plan.save(args.output)}")
        return 0


def _keep_partial(args: argparse.Namespace, partial: dict | None) -> None:
    """Keep a failed solve's last iterate and log (not a valid plan) in OUTPUT.failed.json."""
    if partial is None:
        return
    failed = Path(args.output).with_suffix(".failed.json")
    try:
        atomic_write_text(failed, dumps(partial))
    except OutputError as lost:  # the solver's failure stays the answer (exit 3)
        print(f"the last iterate was not kept: {lost}", file=sys.stderr)
    else:
        print(f"last iterate and iteration log written to {failed}", file=sys.stderr)


COMMAND = PlanCommand()
