"""``secenv plan SCENARIO`` with no ``--planner`` (or ``--planner auto``): the front door.

It tries, in order, until one finds a plan (:data:`STAGES`):

1. **the secured ADMM** (``admm``) on the given schedule (the scenario's, plus ``--coobs``);
2. **schedule synthesis** (issue 33 item 1; :data:`SYNTHESIS`: the ``admm`` planner with
   ``--schedule auto``): co-observations added where the audit finds windows vulnerable, the
   trajectories re-planned secured, and those not needed removed
   (``baselines.planners.synthesis``), from the given schedule (``--schedule fresh``: from
   ``--coobs`` alone). With ``--schedule auto`` or ``fresh`` stage 1 is skipped (synthesis is
   asked for at once);
3. **the flow planner** (``flow``): extra, cross-trajectory robots co-observe the teams of an
   unsecured plan (Ch. 5).

A stage passes to the next when it proves that no plan exists for what it was given
(:class:`~secenv.errors.InfeasibleProblem`, e.g. a schedule no secure plan can meet) or finds
none (:class:`~secenv.errors.SolverError`); any other bad input or option (an
:class:`~secenv.errors.InputError`) ends the run at once (exit 2), since no later stage would
read it differently. Each stage prints one line saying what it did and, when it found no plan,
why the next runs; the line of the stage that found the plan names it, and the plan keeps the
record (``metadata["front_door"]``). When no stage found a plan the error line names each
stage's outcome and the exit status is that of the last stage tried: 2 when it proved that no
plan exists (or refused its input), 3 when it found none (the first stage's last iterate is
kept in ``OUTPUT.failed.json``).

This module knows the planners by their registered names only (the library never imports
``baselines``).
"""

from __future__ import annotations

import argparse
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

from secenv import registry
from secenv.contracts import PlannerOptions, Progress, ProgressFn
from secenv.errors import InfeasibleProblem, InputError, SolverError
from secenv.plan import Plan
from secenv.scenario import Scenario

#: the value of ``--planner`` (and its default) that selects the front door
AUTO = "auto"


@dataclass(frozen=True)
class Stage:
    """One stage: a registered planner (``None``: not available, skipped) and the settings it
    gets on top of its own command-line ones."""

    name: str
    planner: str | None
    settings: dict[str, Any] = field(default_factory=dict)
    why_skipped: str = ""


#: the schedule-synthesis stage: ``(planner name, extra settings)`` (issue 33 item 1);
#: ``None``: the stage is skipped
SYNTHESIS: tuple[str, dict[str, Any]] | None = ("admm", {"schedule": "auto"})
#: the ``--schedule`` values that ask for synthesis (stage 1 is skipped then)
SYNTHESIZED = ("auto", "fresh")


def stages() -> list[Stage]:
    """The front door's stages, in order (module docstring)."""
    synthesis = (
        Stage(
            "schedule synthesis (co-observations added where windows are vulnerable)",
            SYNTHESIS[0],
            dict(SYNTHESIS[1]),
        )
        if SYNTHESIS is not None
        else Stage(
            "schedule synthesis",
            None,
            why_skipped="not available yet (issue 33 item 1: the co-observations chosen with the "
            "trajectories)",
        )
    )
    return [
        Stage("secured ADMM on the given schedule", "admm"),
        synthesis,
        Stage("flow planner (extra robots co-observe the teams, Ch. 5)", "flow"),
    ]


@dataclass
class Outcome:
    """What the front door found: the plan and the planner that made it, or the exit code,
    the one-line error and the first stage's kept iterate."""

    plan: Plan | None = None
    planner: Any = None
    code: int = 0
    error: str = ""
    partial: dict | None = None
    records: list[dict[str, Any]] = field(default_factory=list)


def _schedule_note(target: Scenario | Plan, args: argparse.Namespace) -> str:
    sc = target.scenario if isinstance(target, Plan) else target
    n = len(sc.schedule) + len(getattr(args, "coobs", None) or ())
    return f"{n} co-observation" + ("" if n == 1 else "s")


def _next(k: int, n: int) -> str:
    return ", so the next stage runs" if k < n else ""


def _first_line(exc: BaseException) -> str:
    return " ".join(str(exc).split())


def front_door(
    target: Scenario | Plan,
    args: argparse.Namespace,
    progress: ProgressFn,
    say: Callable[[str], None],
    plan_stages: list[Stage] | None = None,
) -> Outcome:
    """Run the stages on ``target`` (module docstring); ``say`` prints one stage line."""
    from secenv.errors import EXIT_INPUT, EXIT_SOLVER

    out = Outcome()
    todo = plan_stages if plan_stages is not None else stages()
    n = len(todo)
    last_code = EXIT_SOLVER
    for k, stage in enumerate(todo, 1):
        head = f"plan: stage {k} of {n}, {stage.name}"
        if k == 1:
            head += f" ({_schedule_note(target, args)})"
        asked = getattr(args, "schedule", None)
        why_skipped = stage.why_skipped
        if (
            stage.planner is not None
            and asked in SYNTHESIZED
            and stage.planner == (SYNTHESIS or ("",))[0]
            and "schedule" not in stage.settings
        ):
            why_skipped = f"--schedule {asked} asks for schedule synthesis"
        if stage.planner is None or why_skipped:
            say(f"{head}: skipped, {why_skipped}")
            out.records.append({"stage": stage.name, "outcome": "skipped"})
            continue
        planner = registry.planners.get(stage.planner)
        settings = planner.settings_from_args(args) if isinstance(planner, PlannerOptions) else {}
        settings = {**settings, **stage.settings}
        if stage.settings.get("schedule") in SYNTHESIZED and asked in SYNTHESIZED:
            settings["schedule"] = asked  # --schedule fresh: from --coobs alone
        say(f"{head}: {stage.planner} ...")
        start = time.perf_counter()
        try:
            plan = planner.plan(target, settings, progress=progress)
        except InfeasibleProblem as exc:  # proved: this stage cannot; the next may
            took = time.perf_counter() - start
            say(
                f"plan: stage {k} proved in {took:.1f} s that it has no plan"
                f"{_next(k, n)}: {_first_line(exc)}"
            )
            out.records.append({"stage": stage.name, "outcome": "proved infeasible"})
            out.error += f"{'; ' if out.error else ''}{stage.planner}: {_first_line(exc)}"
            last_code = EXIT_INPUT
            continue
        except InputError:  # a bad option or file: no later stage reads it differently
            raise
        except SolverError as exc:
            took = time.perf_counter() - start
            say(f"plan: stage {k} found no plan in {took:.1f} s{_next(k, n)}: {_first_line(exc)}")
            out.records.append({"stage": stage.name, "outcome": "no plan found"})
            out.error += f"{'; ' if out.error else ''}{stage.planner}: {_first_line(exc)}"
            if out.partial is None and exc.partial is not None:
                out.partial = exc.partial
            last_code = EXIT_SOLVER
            continue
        took = time.perf_counter() - start
        out.records.append({"stage": stage.name, "outcome": "found the plan", "time_s": took})
        earlier = [r for r in out.records[:-1] if r["outcome"] != "skipped"]
        because = (
            " (" + "; ".join(f"{r['stage']}: {r['outcome']}" for r in earlier) + ")"
            if earlier
            else ""
        )
        say(f"plan: stage {k} of {n} ({stage.name}) found the plan in {took:.1f} s{because}")
        plan.metadata["front_door"] = {"stage": k, "planner": stage.planner, "stages": out.records}
        out.plan, out.planner = plan, planner
        return out
    out.code = last_code
    tried = ", ".join(f"{r['stage']}: {r['outcome']}" for r in out.records)
    out.error = f"no stage found a plan ({tried}); {out.error}"
    return out


def progress_line(progress: ProgressFn) -> Callable[[str], None]:
    """A stage line through the progress display (it closes an open bar first)."""

    def say(message: str) -> None:
        progress(Progress(0, None, message))

    return say
