"""``secenv`` command line: show, audit, plan, evaluate, scenarios, demo.

``secenv plan`` and ``secenv evaluate`` use ``baselines.planners`` and ``baselines.attackers``
(imported when the command runs; the library itself never depends on them).
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

from secenv.errors import EXIT_INPUT, EXIT_INTERNAL, EXIT_INTERRUPTED, InputError
from secenv.outputs import IMAGE_SUFFIXES, PLAN_SUFFIXES, check_dir, check_file, dumps
from secenv.plan import Plan, PlanError, atomic_write_text, load_plan
from secenv.scenario import (
    CONFIG_DIR,
    SCENARIO_DIR,
    Scenario,
    load_scenario,
    load_yaml,
)

PLAN_DIR = CONFIG_DIR / "plans"
DEMO_PLANS = [
    PLAN_DIR / "thesis_4_5_1_admm.json",
    PLAN_DIR / "thesis_4_5_1_admm_unsecured.json",
    PLAN_DIR / "thesis_4_5_1_naive.yaml",
]


def load_any(name_or_path: str) -> Scenario | Plan:
    """A scenario or a plan, from a file or the name of a shipped one."""
    p = Path(name_or_path)
    if not p.exists():
        for cand in (PLAN_DIR / f"{name_or_path}.yaml", PLAN_DIR / f"{name_or_path}.json"):
            if cand.exists():
                return load_plan(cand)
        return load_scenario(name_or_path)
    if p.suffix == ".json":
        return load_plan(p)
    data = load_yaml(p)
    if isinstance(data, dict) and "trajectories" in data:
        return load_plan(p)
    return Scenario.from_dict(data, source=str(p))


def _cmd_show(args: argparse.Namespace) -> int:
    from secenv.plotting import figure
    from secenv.security import audit

    check_file(args.output, IMAGE_SUFFIXES, "image file (-o)")
    obj = load_any(args.target)
    report = audit(obj) if isinstance(obj, Plan) and not args.no_windows else None
    out = figure(obj, args.output, report)
    print(f"wrote {out}")
    return 0


def _cmd_audit(args: argparse.Namespace) -> int:
    from secenv.runtime import Deviation, certify
    from secenv.security import audit

    if args.json:
        check_file(args.json, (".json",), "report file (--json)")
    obj = load_any(args.plan)
    if not isinstance(obj, Plan):
        print(f"error: {args.plan} is a scenario, not a plan", file=sys.stderr)
        return 2
    devs = []
    for spec in args.deviation or []:
        parts = spec.split(",")
        try:
            rid, t_d, t_r, ver = parts[0], int(parts[1]), int(parts[2]), parts[3]
            if len(parts) != 4:
                raise ValueError
        except (ValueError, IndexError):
            print(
                f"error: --deviation {spec!r}: expected ROBOT,T_DEPART,T_REGROUP,VERIFIER "
                "(e.g. robot_1_2,4,12,robot_1_1)",
                file=sys.stderr,
            )
            return 2
        devs.append(Deviation(rid, t_d, t_r, ver))
    report = audit(obj)
    print(report.table())
    cert = None
    if devs:
        cert = certify(obj, devs)
        print()
        print("run-time deviations (realized chains):")
        print(cert.table())
    if args.json:
        data = report.to_dict()
        if cert is not None:
            data["deviations"] = {
                "certified": cert.certified,
                "requested": [d.to_dict() for d in devs],
                "problems": cert.problems,
                "unsafe": [
                    {"first": w.first.label(), "second": w.second.label(), "status": w.status}
                    for w in cert.unsafe
                ],
            }
        atomic_write_text(Path(args.json), dumps(data, indent=1))
        print(f"wrote {args.json}")
    return 0 if report.secure and (cert is None or cert.certified) else 1


def _cmd_plan(args: argparse.Namespace) -> int:
    if args.planner == "flow":
        return _cmd_plan_flow(args)
    from tqdm import tqdm

    from baselines.planners.admm import (
        ADMMError,
        ADMMSettings,
        InfeasibleError,
        Margins,
        plan_admm,
    )
    from secenv.security import audit

    def command_line() -> str:
        """The ``secenv plan`` command line that reproduces an ADMM plan (kept in its metadata)."""
        parts = ["secenv plan", str(args.target), "--planner", args.planner]
        parts += ["--max-iter", str(args.max_iter), "--rho", f"{args.rho:g}"]
        for flag, key in (("--init", "init"), ("--time-budget", "time_budget")):
            if getattr(args, key, None) is not None:
                parts += [flag, str(getattr(args, key))]
        if getattr(args, "clearance", None) is not None:
            parts += ["--clearance", f"{args.clearance:g}"]
        for spec in getattr(args, "coobs", None) or []:
            parts += ["--coobs", spec]
        return " ".join([*parts, "-o", str(args.output)])

    check_file(args.output, PLAN_SUFFIXES, "plan file (-o)")
    if args.max_iter < 1:
        raise InputError(f"--max-iter must be at least 1, got {args.max_iter}")
    target = load_any(args.target)
    scenario = target.scenario if isinstance(target, Plan) else target
    init = target if isinstance(target, Plan) else None
    if args.init:
        init = load_plan(args.init, scenario=scenario)
    secured = args.planner == "admm"
    margins = Margins()
    if getattr(args, "clearance", None) is not None:
        margins = Margins(region=args.clearance)
    budget = getattr(args, "time_budget", None)
    if budget is not None and not budget > 0:
        print(f"error: --time-budget must be positive seconds, got {budget}", file=sys.stderr)
        return 2
    schedule = [{"teams": list(c.teams), "t": c.t} for c in scenario.schedule]
    for spec in getattr(args, "coobs", None) or []:
        try:
            a, b, t = (int(x) for x in spec.split(","))
        except ValueError:
            print(f"error: --coobs {spec!r}: expected TEAM_A,TEAM_B,STEP", file=sys.stderr)
            return 2
        n, T = len(scenario.teams), scenario.horizon
        if not (1 <= a <= n and 1 <= b <= n and a != b and 0 <= t <= T):
            print(
                f"error: --coobs {spec!r}: need two different teams in 1..{n} and a step in 0..{T}",
                file=sys.stderr,
            )
            return 2
        schedule.append({"teams": [a, b], "t": t})
    settings = ADMMSettings(max_iter=args.max_iter, rho=args.rho, time_budget=budget)
    bars = []  # created on the first iteration (nothing to show when the problem is refused)

    def progress(entry: dict[str, float]) -> None:
        if not bars:
            bars.append(
                tqdm(total=settings.max_iter, desc=f"{args.planner} {scenario.name}", unit="it")
            )
        bar = bars[0]
        bar.update(1)
        bar.set_postfix(
            obj=f"{entry['objective']:.3f}",
            r=f"{entry['primal']:.1e}",
            rho=f"{entry['rho']:.2g}",
            ok=bool(entry["feasible"]),
        )

    try:
        plan = plan_admm(
            scenario,
            schedule=schedule,
            init=init,
            secured=secured,
            settings=settings,
            margins=margins,
            progress=progress,
        )
    except InfeasibleError as exc:  # proved before iterating: an input error
        print(f"error: {exc}", file=sys.stderr)
        return 2
    except ADMMError as exc:  # no convergence, the time budget ran out, NaN
        for bar in bars:
            bar.close()
        print(f"error: {exc}", file=sys.stderr)
        if exc.result is not None:  # keep the last iterate and the log (not a valid plan)
            failed = Path(args.output).with_suffix(".failed.json")
            dump = {
                "error": str(exc),
                "scenario": scenario.to_dict(),
                "planner": args.planner,
                "trajectories": exc.result.X.tolist(),
                "log": exc.result.log,
            }
            atomic_write_text(failed, dumps(dump))
            print(f"last iterate and iteration log written to {failed}", file=sys.stderr)
        return 3
    for bar in bars:
        bar.close()
    m = plan.metadata
    m["command"] = command_line()
    print(
        f"{m['planner']}: objective {m['objective']:.4f}, diag(Y_T) min {m['info_min']:.3f} "
        f"max {m['info_max']:.3f}, {m['iterations']} iterations, {m['solve_time_s']:.1f} s"
    )
    if not m["converged"]:
        why = "time budget" if m["stop"] == "time_budget" else "iteration limit"
        print(f"not converged: a feasible iterate at the {why} (stop = {m['stop']})")
    print(
        "max violation per constraint: "
        + ", ".join(f"{k} {v:.2e}" for k, v in m["max_violation"].items())
    )
    report = audit(plan)
    print(f"audit: {len(report.vulnerable)} vulnerable windows of {len(report.windows)}")
    print(f"wrote {plan.save(args.output)}")
    return 0


def _cmd_plan_flow(args: argparse.Namespace) -> int:
    """``plan --planner flow``: secure a plan (or a scenario, planned unsecured first)."""
    from baselines.planners.flow import FlowPlanError, FlowSettings, RRTSettings, plan_flow
    from baselines.planners.flow.checkpoints import CheckpointError
    from secenv.security import audit

    check_file(args.output, PLAN_SUFFIXES, "plan file (-o)")
    settings = FlowSettings(
        w_t=args.w_t,
        w_c=args.w_c,
        rho=args.flow_rho,
        method=args.method,
        rrt=RRTSettings(iterations=args.rrt_iterations, seed=args.seed),
    )
    target = load_any(args.target)
    if isinstance(target, Plan):
        base = target
    else:
        # the unsecured input keeps d_max + v_max dt / 2 + 0.1 m from every region: closer
        # waypoints cannot be secured by any checkpoint spacing (baselines.planners.flow)
        with tempfile.TemporaryDirectory() as tmp:
            first = argparse.Namespace(**vars(args))
            first.planner, first.output = "admm-unsecured", str(Path(tmp) / "unsecured.json")
            first.clearance = target.d_max + 0.1
            if _cmd_plan(first):
                return 3
            base = load_plan(first.output)
    try:
        plan = plan_flow(base, settings, progress=lambda msg: print(msg, flush=True))
    except (FlowPlanError, CheckpointError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 3
    m = plan.metadata
    for row in m["sequence"]:
        obj = "infeasible" if row["objective"] is None else f"{row['objective']:.4f}"
        print(f"K = {row['K']}: objective {obj}, {row['flows']} non-empty flows")
    print(
        f"flow: {m['flows']} cross-trajectory robots, {m['cross_edges_covered']} cross edges "
        f"covered, objective {m['objective']:.4f}, {m['solve_time_s']:.1f} s"
    )
    report = audit(plan)
    print(f"audit: {len(report.vulnerable)} vulnerable windows of {len(report.windows)}")
    print(f"wrote {plan.save(args.output)}")
    return 0


def _cmd_scenarios(args: argparse.Namespace) -> int:
    for p in sorted(SCENARIO_DIR.glob("*.yaml")):
        sc = load_scenario(p)
        print(f"{sc.name:<24} {sc.description}")
    for p in sorted(PLAN_DIR.glob("*.*")):
        print(f"plan: {p.relative_to(CONFIG_DIR.parent)}")
    return 0


ATTACKERS = ("oracle", "bold", "random", "honest")


def _attacker_factories(names: Sequence[str], plans: dict[str, Plan] | None = None) -> dict:
    """Attacker factories by name; ``ppo:PATH`` (repeatable) is a trained model (``model.zip``
    or its run folder), checked against the plans' digests: every plan needs one."""
    from baselines.attackers import BoldAttacker, HonestAttacker, OracleAttacker, RandomAttacker

    known = {
        "oracle": OracleAttacker,
        "bold": BoldAttacker,
        "random": RandomAttacker,
        "honest": HonestAttacker,
    }
    models: dict[str, str] = {}
    out: dict = {}
    for n in names:
        if n.startswith("ppo:"):
            path = Path(n[4:])
            model = path / "model.zip" if path.is_dir() else path
            meta = model.with_suffix(".json")
            if not model.exists() or not meta.exists():
                raise ValueError(f"{n}: no trained model ({model} and {meta.name} next to it)")
            models[json.loads(meta.read_text())["plan_digest"]] = str(model)
            out.setdefault("ppo", None)
        elif n.startswith("generalist:"):
            path = Path(n[len("generalist:") :])
            model = path / "model.zip" if path.is_dir() else path
            if not model.exists() or not (model.parent / "generalist.json").exists():
                raise ValueError(f"{n}: no generalist run ({model} and generalist.json)")
            out["generalist"] = GeneralistFactory(str(model))
        elif n in known:
            out[n] = known[n]
        else:
            raise ValueError(
                f"unknown attackers {[n]}; known: {sorted(known)}, ppo:PATH and generalist:PATH"
            )
    if models:
        missing = [name for name, p in (plans or {}).items() if p.digest() not in models]
        if missing:
            raise ValueError(
                f"no PPO model given was trained on {missing} (models are checked against the "
                "plan digest: pass one ppo:PATH per plan)"
            )
        out["ppo"] = PPOFactory(models)
    return out


def _run_matrix(
    plans: dict[str, Plan],
    factories: dict,
    episodes: int,
    seed: int,
    out: Path,
    backend: str = "process",
    workers: int | None = None,
) -> None:
    import time

    from tqdm import tqdm

    from secenv.evaluate import default_workers, evaluate, markdown, write_report

    n = default_workers(backend) if workers is None else workers
    where = "in this process" if backend == "serial" or n == 1 else f"{backend}, {n} workers"
    bar = tqdm(total=len(plans) * len(factories), desc=f"evaluate ({where})", unit="cell")

    def progress(cell) -> None:
        bar.update(1)
        bar.set_postfix(plan=cell.plan, attacker=cell.attacker)

    cells = evaluate(
        plans,
        factories,
        episodes=episodes,
        seed=seed,
        progress=progress,
        backend=backend,
        workers=workers,
    )
    bar.close()
    print(markdown(cells))
    start = time.perf_counter()
    files = write_report(cells, out, workers=1 if backend == "serial" else n)
    print(
        f"wrote {', '.join(str(p) for p in files[:3])} and {len(files) - 3} example figures "
        f"in {out / 'examples'} ({time.perf_counter() - start:.1f} s)"
    )


def plan_names(targets: Sequence[str]) -> list[str]:
    """Unique row names for plans given as files or names: the file stem, with as many parent
    folders as it takes to tell two apart (``a/plan`` and ``b/plan``)."""
    parts = [Path(t).with_name(Path(t).name.split(".")[0]).parts for t in targets]
    depth = 1
    while True:
        names = ["/".join(p[-depth:]) for p in parts]
        if len(set(names)) == len(names) or depth > max(len(p) for p in parts):
            break
        depth += 1
    seen: dict[str, int] = {}
    out = []
    for n in names:  # the same file given twice: numbered
        seen[n] = seen.get(n, 0) + 1
        out.append(n if seen[n] == 1 else f"{n}#{seen[n]}")
    return out


def _cmd_evaluate(args: argparse.Namespace) -> int:
    check_dir(args.out, "output folder (--out)")
    if args.episodes < 1:
        raise InputError(f"--episodes must be at least 1, got {args.episodes}")
    if args.workers is not None and args.workers < 1:
        raise InputError(f"--workers must be at least 1, got {args.workers}")
    names = [n.strip() for n in args.attackers.split(",") if n.strip()]
    if not names:
        raise InputError(f"--attackers: no attacker named; known: {', '.join(ATTACKERS)}")
    plans = {}
    for name, target in zip(plan_names(args.plans), args.plans, strict=True):
        obj = load_any(target)
        if not isinstance(obj, Plan):
            raise PlanError(f"{target!r} is a scenario, not a plan")
        plans[name] = obj
    try:
        factories = _attacker_factories(names, plans)
        _run_matrix(
            plans, factories, args.episodes, args.seed, Path(args.out), args.backend, args.workers
        )
    except (ValueError, RuntimeError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    return 0


def _cmd_train(args: argparse.Namespace) -> int:
    from dataclasses import replace

    from baselines.attackers.ppo import TrainingConfig, train

    check_dir(args.out, "output folder (--out)")
    cfg = TrainingConfig.load(args.config)
    if args.timesteps is not None:
        cfg = replace(cfg, timesteps=args.timesteps)  # validated like the file's value
    path = train(cfg, args.out, resume=args.resume)
    print(f"wrote {path} and {path.with_suffix('.json')} (checkpoints in {Path(args.out)})")
    if args.curve:
        from baselines.attackers.ppo import learning_curve

        print(f"learning curve: every checkpoint against the oracle, {args.curve} episodes each")
        print(f"wrote {learning_curve(args.out, episodes=args.curve)} (and .csv)")
    return 0


def _cmd_demo(args: argparse.Namespace) -> int:
    """Audit the shipped plans, then evaluate them against the scripted attackers."""
    from secenv.plotting import figure
    from secenv.security import audit

    out = check_dir(args.out, "output folder (--out)")
    if args.episodes < 1 or args.ppo_steps < 0:
        raise InputError("--episodes must be at least 1 and --ppo-steps at least 0")
    rows = []
    plans = {}
    for i, path in enumerate(DEMO_PLANS, 1):
        plan = load_plan(path)
        report = audit(plan)
        name = path.name.split(".")[0]
        plans[name] = plan
        print(f"[{i}/{len(DEMO_PLANS) + 1}] audit of {path.relative_to(CONFIG_DIR.parent)}:")
        print(report.table())
        atomic_write_text(out / f"{name}.audit.txt", report.table() + "\n")
        atomic_write_text(out / f"{name}.audit.json", dumps(report.to_dict(), indent=1))
        figure(plan, out / f"{name}.png", report, information=True)
        planner = plan.metadata.get("planner", "hand-written")
        rows.append(
            f"{name:<32} {planner:<16} {len(report.vulnerable):>3} of "
            f"{len(report.windows)} windows vulnerable"
        )
    summary = "\n".join(rows)
    atomic_write_text(out / "summary.txt", summary + "\n")
    print(summary)
    factories = _attacker_factories(ATTACKERS)
    if args.ppo_steps > 0:
        factories["ppo"] = _demo_ppo(plans, args.ppo_steps, out / "ppo")
    print(
        f"[{len(DEMO_PLANS) + 1}/{len(DEMO_PLANS) + 1}] plans x attackers, "
        f"{args.episodes} episodes per cell:"
    )
    _run_matrix(plans, factories, args.episodes, 0, out)
    return 0


def _demo_ppo(plans: dict[str, Plan], steps: int, out: Path):
    """Train one PPO attacker per plan briefly; a factory handing each plan its own model."""
    from dataclasses import replace

    from baselines.attackers.ppo import TrainingConfig, learning_curve, train

    base = TrainingConfig.load("default")
    models = {}
    for name, plan in plans.items():
        plan_file = out / f"{name}.plan.json"
        plan.save(plan_file)
        cfg = replace(base, plan=str(plan_file.resolve()), timesteps=steps)
        print(
            f"training a PPO attacker on {name} ({steps} steps, seed {cfg.seed}, check filter "
            f"{cfg.check_filter}, action prior {cfg.action_prior}, best of "
            f"{cfg.validation_episodes} validation episodes)"
        )
        models[plan.digest()] = str(train(cfg, out / name))
        curve = learning_curve(out / name, episodes=200)
        print(f"  learning curve (checkpoints vs the oracle, 200 episodes each): {curve}")
    return PPOFactory(models)


@dataclass(frozen=True)
class PPOFactory:
    """Attacker factory: the PPO model trained for a plan (by plan digest), loaded where the
    episodes run (picklable, so evaluation workers load the model themselves)."""

    models: dict[str, str]

    def __call__(self, plan: Plan):
        from baselines.attackers.ppo import load_policy

        if plan.digest() not in self.models:
            raise ValueError(f"no PPO model for plan {plan.digest()[:12]} ({plan.scenario.name})")
        return load_policy(self.models[plan.digest()], plan)


@dataclass(frozen=True)
class GeneralistFactory:
    """Attacker factory: the plan-conditioned generalist (any plan), loaded where the episodes
    run (:mod:`baselines.attackers.generalist`)."""

    model: str

    def __call__(self, plan: Plan):
        from baselines.attackers.generalist import load_generalist

        return load_generalist(self.model)(plan)


def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(
        prog="secenv",
        description=__doc__,
        epilog="exit status (every command): 0 ok; 1 not secure (audit: a vulnerable window or "
        "an uncertified deviation); 2 bad input or options (one line naming the file and field; "
        "output paths are checked before any work); 3 a solver did not converge or is "
        "infeasible (with the cause); 4 internal error (a traceback: please report it); 130 "
        "interrupted (Ctrl-C or SIGTERM; outputs written before stay intact)",
    )
    sub = ap.add_subparsers(dest="command", required=True)
    s = sub.add_parser("show", help="draw a scenario or a plan (with its audited windows)")
    s.add_argument("target", help="scenario or plan: a file, or the name of a shipped one")
    s.add_argument("-o", "--output", default="secenv.png", help="image file to write")
    s.add_argument("--no-windows", action="store_true", help="do not draw window regions")
    s.set_defaults(func=_cmd_show)
    a = sub.add_parser(
        "audit",
        help="audit a plan (and run-time deviations); exit status 1 when it is not secure",
    )
    a.add_argument("plan", help="plan file, or the name of a shipped plan")
    a.add_argument("--json", help="also write the full report as JSON here")
    a.add_argument(
        "--deviation",
        action="append",
        metavar="ROBOT,T_DEPART,T_REGROUP,VERIFIER",
        help="also certify this deviation for an online task on the realized chain "
        "(repeatable; exit status 1 when not certified)",
    )
    a.set_defaults(func=_cmd_audit)
    p = sub.add_parser(
        "plan",
        help="plan trajectories for a scenario (ADMM, Ch. 3-4) or secure one (flow, Ch. 5)",
        epilog="exit status: 0 plan written (a feasible ADMM iterate at the iteration limit or "
        "the time budget is written too, reported as not converged); 2 bad input, including a "
        "problem proved to have no plan before iterating (the reasons are printed: a goal out "
        "of reach, a waypoint or camera that cannot be visited in time, teams that cannot meet "
        "for a co-observation, a window attackable in every plan); 3 no plan found (ADMM did "
        "not reach a feasible point in --max-iter iterations or --time-budget seconds, or "
        "the flow planner failed; ADMM writes its last iterate to OUTPUT.failed.json)",
    )
    p.add_argument(
        "target",
        help="scenario (or a plan: admm uses it as initialization, flow secures it)",
    )
    p.add_argument(
        "--planner",
        choices=["admm", "admm-unsecured", "flow"],
        default="admm",
        help="admm: with reachability constraints (secured); admm-unsecured: without; "
        "flow: cross-trajectory robots secure an unsecured plan (a scenario is planned "
        "admm-unsecured first)",
    )
    p.add_argument("--init", help="plan file to initialize from (default: straight lines)")
    p.add_argument(
        "--coobs",
        action="append",
        metavar="A,B,T",
        help="admm: an extra co-observation of teams A and B at step T, added to the "
        "scenario's schedule (repeatable); kept in the plan's verification events",
    )
    p.add_argument("--max-iter", type=int, default=400, help="ADMM iteration limit")
    p.add_argument(
        "--time-budget",
        type=float,
        default=None,
        metavar="S",
        help="ADMM wall-clock budget in seconds (default: none); at an infeasible iterate "
        "the error names the residuals and the most violated constraint family (exit 3)",
    )
    p.add_argument(
        "--rho",
        type=float,
        default=1.0,
        help="initial ADMM penalty (smaller: the first iterations favour the objective)",
    )
    p.add_argument(
        "--clearance",
        type=float,
        default=None,
        help="admm: metres kept from regions beyond v_max dt / 2 (default 0.02)",
    )
    p.add_argument("--w-t", type=float, default=1.0, help="flow: trajectory-edge weight (5.1)")
    p.add_argument("--w-c", type=float, default=10.0, help="flow: cross-edge weight (5.1)")
    p.add_argument("--flow-rho", type=float, default=0.01, help="flow: rho of (5.2a)")
    p.add_argument(
        "--method",
        choices=["mcf", "ip"],
        default="mcf",
        help="flow: min-cost flow (default, faster) or the K-commodity integer program",
    )
    p.add_argument("--rrt-iterations", type=int, default=400, help="flow: RRT* samples per tree")
    p.add_argument("--seed", type=int, default=0, help="flow: RRT* seed")
    p.add_argument("-o", "--output", default="plan.json", help="plan file to write")
    p.set_defaults(func=_cmd_plan)
    c = sub.add_parser("scenarios", help="list shipped scenarios and plans")
    c.set_defaults(func=_cmd_scenarios)
    e = sub.add_parser("evaluate", help="plans x attackers matrix over seeded episodes")
    e.add_argument("plans", nargs="+", help="plan files or names of shipped plans")
    e.add_argument(
        "--attackers",
        default=",".join(ATTACKERS),
        help=f"comma-separated, from {', '.join(ATTACKERS)}, ppo:PATH (a trained model or "
        "its run folder, one per plan; checked against the plan digest) and generalist:PATH "
        "(a generalist run, any plan: python -m baselines.attackers.generalist)",
    )
    e.add_argument("--episodes", type=int, default=1000, help="episodes per cell")
    e.add_argument("--seed", type=int, default=0, help="first episode seed")
    e.add_argument("--out", default="runs/evaluate", help="output folder")
    e.add_argument(
        "--backend",
        choices=["process", "ray", "serial"],
        default="process",
        help="process: local process pool (default); ray: Ray tasks (pip install -e '.[ray]'; "
        "a local Ray unless ray.init(address=...) ran first); serial: this process",
    )
    e.add_argument(
        "--workers",
        type=int,
        default=None,
        help="worker processes / Ray CPUs (default: all CPUs; 1: no pool)",
    )
    e.set_defaults(func=_cmd_evaluate)
    tr = sub.add_parser("train", help="train a PPO attacker (stable-baselines3)")
    tr.add_argument("--config", default="default", help="configs/training/NAME.yaml or a path")
    tr.add_argument("--timesteps", type=int, help="override the config's total timesteps")
    tr.add_argument("--resume", action="store_true", help="continue from the newest checkpoint")
    tr.add_argument("--out", default="runs/ppo", help="output folder (model, checkpoints, tb)")
    tr.add_argument(
        "--curve",
        type=int,
        default=0,
        metavar="EPISODES",
        help="then evaluate every checkpoint against the oracle: learning_curve.png/.csv",
    )
    tr.set_defaults(func=_cmd_train)
    d = sub.add_parser("demo", help="the main job: audits and the plans x attackers matrix")
    d.add_argument("--out", default="runs/demo", help="output folder")
    d.add_argument("--episodes", type=int, default=1000, help="episodes per matrix cell")
    d.add_argument(
        "--ppo-steps",
        type=int,
        default=400_000,
        help="PPO training steps per plan (0: no PPO column)",
    )
    d.set_defaults(func=_cmd_demo)
    return ap


def _interrupt(signum: int, frame: object) -> None:
    """SIGTERM as Ctrl-C: ``finally`` blocks run, atomic writes remove their temporary file."""
    raise KeyboardInterrupt


def main(argv: Sequence[str] | None = None) -> int:
    """Run one command; the exit code follows :mod:`secenv.errors` (README "Command line")."""
    args = build_parser().parse_args(argv)  # bad options: argparse exits with 2
    import signal
    import threading

    previous = None
    if threading.current_thread() is threading.main_thread():
        previous = signal.signal(signal.SIGTERM, _interrupt)
    try:
        return int(args.func(args))
    except KeyboardInterrupt:
        print("interrupted: outputs written before are intact", file=sys.stderr)
        return EXIT_INTERRUPTED
    except InputError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return EXIT_INPUT
    except Exception:
        import traceback

        traceback.print_exc()
        print(
            "secenv: internal error (exit 4). Please report it with the command line and the "
            "traceback above.",
            file=sys.stderr,
        )
        return EXIT_INTERNAL
    finally:
        if previous is not None:
            signal.signal(signal.SIGTERM, previous)


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
