"""IPOPT as a backend of the ADMM planner (issue 33 item 4): ``--solver ipopt`` plans the small
secured problem as the ADMM does (constraints met by the independent check, audit secure),
``--solver auto`` picks by the measured rule and falls back to the ADMM, a missing CasADi is
one clear line, and the time budget and Ctrl-C / SIGTERM behave as for the ADMM."""

import json
import os
import signal
import sys
import threading

import pytest

from baselines.planners import ipopt
from baselines.planners.admm import Margins
from baselines.planners.admm.check import violations
from baselines.planners.admm.problems import SMALL_SECURED
from baselines.planners.registered import SECURED
from secenv.cli import main
from secenv.errors import EXIT_INTERRUPTED
from secenv.mapping import InformationField
from secenv.plan import load_plan
from secenv.scenario import Scenario, load_scenario
from secenv.security import audit

pytest.importorskip("casadi", reason="casadi is not installed (pip install -e .)")


def _schedule(sc):
    return [{"teams": list(c.teams), "t": c.t} for c in sc.schedule]


@pytest.fixture
def small(tmp_path):
    path = tmp_path / "small.yaml"
    path.write_text(json.dumps(SMALL_SECURED))  # JSON is YAML
    return path


def test_solver_ipopt_plans_the_small_secured_problem(small, tmp_path, capsys):
    out = tmp_path / "p.json"
    assert main(["plan", str(small), "--planner", "admm", "--solver", "ipopt", "-o", str(out)]) == 0
    text = capsys.readouterr().out
    assert "admm (ipopt): objective" in text and "Solve_Succeeded" in text
    assert "ipopt small: building the program (60 variables, 579 rows" in text  # a phase line
    assert "0 vulnerable windows of 8" in text
    plan = load_plan(out)
    m = plan.metadata
    assert m["planner"] == "admm" and m["solver"] == "ipopt" and m["converged"]
    assert m["solver_choice"] == {
        "requested": "ipopt",
        "solver": "ipopt",
        "reason": "--solver ipopt",
    }
    assert m["iterations"] > 0 and m["solve_time_s"] > 0 and len(m["log"]) >= m["iterations"]
    sc = plan.scenario
    v = violations(sc, plan.trajectories, _schedule(sc), secured=True)  # independent check
    assert max(v.values()) <= 1e-6, v
    assert audit(plan).secure
    # the same problem as the ADMM's: the objective of the ADMM's plan at its defaults is
    # 4.3352, SLSQP's 4.3365 (docs/results/planner_ipopt.md)
    assert m["objective"] >= 4.3352 - 1e-3
    field = InformationField.from_scenario(sc)
    assert m["objective"] == pytest.approx(field.objective(plan.trajectories), abs=1e-9)
    assert main(["audit", str(out)]) == 0


def test_auto_picks_ipopt_when_secured_and_small_and_the_admm_otherwise(small, tmp_path, capsys):
    sc = Scenario.from_dict(SMALL_SECURED)
    m = Margins()
    solver, why = ipopt.choose_solver(sc, _schedule(sc), True, m)
    assert solver == "ipopt" and "579 rows" in why
    free = load_scenario("thesis_3_4_free")  # Sec. 3.4, unsecured: the ADMM 3.9x faster
    solver, why = ipopt.choose_solver(free, [], False, m)
    assert solver == "admm" and "unsecured" in why
    s451 = load_scenario("thesis_4_5_1")  # an obstacle and a camera: no rows for them
    solver, why = ipopt.choose_solver(s451, _schedule(s451), True, m)
    assert solver == "admm" and "obstacle, camera" in why
    many = {**SMALL_SECURED, "teams": SMALL_SECURED["teams"] * 5, "schedule": []}
    solver, why = ipopt.choose_solver(Scenario.from_dict(many), [], True, m)
    assert solver == "admm" and "10 teams > 8" in why
    dense = Scenario.from_dict({**SMALL_SECURED, "field": {"spacing": 0.25}})
    solver, why = ipopt.choose_solver(dense, _schedule(dense), True, m)
    assert solver == "admm" and "320 field points > 100" in why
    # through the command line: the default is auto, and a line says what ran and why (one
    # ADMM iteration a stage: the line comes before the ADMM, its own failure after it)
    args = ["--planner", "admm-unsecured", "--max-iter", "1"]
    assert main(["plan", str(small), *args, "-o", str(tmp_path / "u.json")]) == 3
    captured = capsys.readouterr()
    assert "solver: admm (auto: unsecured problem: the ADMM was 3.9x faster" in captured.out
    assert "largest violations of the true constraints" in captured.err


#: two teams, one co-observation, ten steps: the ADMM's secured plan in about 130 iterations
TINY = {
    **SMALL_SECURED,
    "name": "tiny",
    "bounds": [[0, 0], [4, 3]],
    "horizon": 10,
    "forbidden": [{"name": "F", "vertices": [[1.8, 2.4], [2.2, 2.4], [2.2, 2.9], [1.8, 2.9]]}],
    "teams": [{"start": [0.5, 1.0], "goal": [3.5, 1.0]}, {"start": [0.5, 2.0], "goal": [3.5, 2.0]}],
    "schedule": [{"teams": [1, 2], "t": 5}],
}


def test_auto_falls_back_to_the_admm_when_ipopt_does_not_converge(monkeypatch):
    monkeypatch.setattr(ipopt, "AUTO_MAX_ITER", 3)  # IPOPT stops far from feasible
    lines = []
    plan = SECURED.plan(Scenario.from_dict(TINY), {}, lambda p: lines.append(p.message))
    assert lines[0].startswith("solver: ipopt (auto: secured, 2 teams <= 8"), lines
    fell = [x for x in lines if x.startswith("solver: admm (auto fallback: ipopt")]
    assert len(fell) == 1 and "Maximum_Iterations_Exceeded" in fell[0], lines
    m = plan.metadata
    assert m["solver"] == "admm" and m["converged"] and audit(plan).secure
    assert m["solver_choice"]["reason"].startswith("auto fallback: ipopt")
    assert max(violations(plan.scenario, plan.trajectories, TINY["schedule"]).values()) <= 1e-6


def test_missing_casadi_is_one_line_with_the_install_command(small, tmp_path, capsys, monkeypatch):
    monkeypatch.setitem(sys.modules, "casadi", None)  # import casadi raises ImportError
    out = tmp_path / "p.json"
    assert main(["plan", str(small), "--planner", "admm", "--solver", "ipopt", "-o", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("error: --solver ipopt: casadi is not installed")
    assert ipopt.CASADI_INSTALL in err[0] and not out.exists()
    sc = Scenario.from_dict(SMALL_SECURED)
    solver, why = ipopt.choose_solver(sc, _schedule(sc), True, Margins())
    assert solver == "admm" and "casadi is not installed" in why  # auto: the ADMM runs


def test_solver_exit_codes(small, tmp_path, capsys):
    out = tmp_path / "p.json"
    with pytest.raises(SystemExit) as info:
        main(["plan", str(small), "--planner", "admm", "--solver", "snopt", "-o", str(out)])
    assert info.value.code == 2
    capsys.readouterr()
    # a scenario the program cannot express: 2, one line, nothing written
    assert (
        main(["plan", "thesis_4_5_1", "--planner", "admm", "--solver", "ipopt", "-o", str(out)])
        == 2
    )
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "needs obstacle, camera rows" in err[0] and "--solver admm" in err[0]
    # the time budget: IPOPT stops at once, its iterate is not a plan: 3, the iterate kept
    args = ["--planner", "admm", "--solver", "ipopt", "--time-budget", "0.001"]
    assert main(["plan", str(small), *args, "-o", str(out)]) == 3
    err = capsys.readouterr().err
    assert "time budget of 0.001 s ran out" in err and "reachability" in err
    failed = json.loads((tmp_path / "p.failed.json").read_text())
    assert failed["solver"] == "ipopt" and len(failed["log"]) <= 1 and not out.exists()


@pytest.mark.skipif(
    threading.current_thread() is not threading.main_thread(), reason="signals: main thread"
)
@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_an_interrupted_ipopt_solve_exits_130_and_writes_nothing(small, tmp_path, monkeypatch, sig):
    from secenv.cli import plan as plan_cli

    seen = []
    call = plan_cli._Bar.__call__

    def bar(self, p):  # the signal arrives in the middle of IPOPT's iterations
        seen.append(p)
        if p.total is not None and p.step == 5:
            os.kill(os.getpid(), sig)
        call(self, p)

    monkeypatch.setattr(plan_cli._Bar, "__call__", bar)
    out = tmp_path / "p.json"
    out.write_text("before")
    assert (
        main(["plan", str(small), "--planner", "admm", "--solver", "ipopt", "-o", str(out)])
        == EXIT_INTERRUPTED
    )
    steps = [p.step for p in seen if p.total is not None]
    assert max(steps) <= 6, steps  # stopped at the next iteration, not at the end (88)
    assert out.read_text() == "before" and not (tmp_path / "p.failed.json").exists()


def _ladder():
    """``lanes(teams, T)`` of ``benchmarks/planner.py``: the problems of the measurement."""
    import importlib.util
    from pathlib import Path

    path = Path(__file__).resolve().parents[2] / "benchmarks" / "planner.py"
    spec = importlib.util.spec_from_file_location("planner_benchmark", path)
    mod = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = mod  # dataclasses look their module up
    spec.loader.exec_module(mod)
    return mod.lanes


@pytest.mark.parametrize(
    ("teams", "horizon", "secured", "solver"),
    [  # docs/results/planner_ipopt.md: IPOPT won the secured rungs up to 8 x 40 (22,116 rows)
        (2, 20, True, "ipopt"),
        (4, 30, True, "ipopt"),
        (8, 40, True, "ipopt"),
        (16, 60, True, "admm"),  # only the ADMM converged (420 s)
        (8, 60, True, "admm"),  # more rows than any rung IPOPT won: not measured, the ADMM
        (8, 40, False, "admm"),  # unsecured: the ADMM as fast or faster
    ],
)
def test_auto_follows_the_measured_ladder(teams, horizon, secured, solver):
    spec = _ladder()(teams, horizon)
    if not secured:
        spec = {**spec, "forbidden": []}
    sc = Scenario.from_dict(spec)
    assert ipopt.choose_solver(sc, _schedule(sc), secured, Margins())[0] == solver


def test_auto_keeps_ipopts_feasible_iterate_when_the_admm_fallback_fails(monkeypatch):
    from baselines.planners.admm import ADMMError
    from baselines.planners.registered import ADMMPlanner

    real = ipopt.plan_ipopt

    def unconverged(*args, **kwargs):  # IPOPT's plan, as if its budget had run out
        plan = real(*args, **kwargs)
        plan.metadata.update(converged=False, stop="time_budget")
        return plan

    def admm_fails(*args, **kwargs):
        raise ADMMError("time budget of 1 s ran out")

    monkeypatch.setattr(ipopt, "plan_ipopt", unconverged)
    monkeypatch.setattr(ADMMPlanner, "_admm", admm_fails)
    lines = []
    plan = SECURED.plan(Scenario.from_dict(SMALL_SECURED), {}, lambda p: lines.append(p.message))
    assert any(
        x.startswith("solver: admm (auto fallback: ipopt stopped unconverged") for x in lines
    )
    assert any(x.startswith("solver: ipopt's unconverged plan kept") for x in lines)
    m = plan.metadata
    assert m["solver"] == "ipopt" and not m["converged"] and audit(plan).secure
    assert m["solver_choice"]["admm_error"] == "time budget of 1 s ran out"


def test_a_horizon_of_one_step_has_nothing_to_solve():
    spec = {**SMALL_SECURED, "horizon": 1, "v_max": 10.0, "schedule": [], "forbidden": []}
    plan = SECURED.plan(Scenario.from_dict(spec), {"solver": "ipopt"})
    m = plan.metadata
    assert m["converged"] and m["iterations"] == 0 and m["ipopt_status"] == "No_Free_Waypoints"
    assert plan.trajectories.shape == (2, 2, 2)
