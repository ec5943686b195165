"""``secenv plan`` with no ``--planner``: the stages in turn, what each did, which found the
plan, and the exit codes of the contract (0 plan, 2 bad input or proved, 3 none found)."""

import time

import pytest

from secenv.cli import main
from secenv.cli.front import Stage, front_door
from secenv.plan import load_plan
from secenv.security import audit
from tests.conftest import ROOT
from tests.test_cli import TINY

YARD = ROOT / "examples" / "yard.yaml"


def _lanes(tmp_path):
    from tests.planners.test_flow_planner import lanes_scenario

    # two lanes past a forbidden box, no schedule: attackable in every plan of the secured
    # ADMM (proved at once), secured by the flow planner's extra robots in about 2 s
    plan = lanes_scenario([2.0, 4.5], [2.7, 3.8, 3.0, 5.0], horizon=30)
    return plan.save(tmp_path / "in.json")


def test_the_stages_run_in_turn_and_the_plan_says_which_found_it(tmp_path, capsys, monkeypatch):
    from secenv.cli import front

    # synthesis gets 2 s here (it needs more on these lanes), so the flow planner runs next
    monkeypatch.setattr(front, "SYNTHESIS", ("admm", {"schedule": "auto", "time_budget": 2.0}))
    out = tmp_path / "p.json"
    args = ["plan", str(_lanes(tmp_path)), "--rrt-iterations", "60", "-o", str(out)]
    assert main(args) == 0
    text = capsys.readouterr().out
    lines = [ln for ln in text.splitlines() if ln.startswith("plan: stage")]
    assert lines[0] == (
        "plan: stage 1 of 3, secured ADMM on the given schedule (0 co-observations): admm ..."
    )
    assert lines[1].startswith("plan: stage 1 proved in ") and (
        "that it has no plan, so the next stage runs: no plan exists (2 reasons): team 1: "
        "window start@0 -> goal@30 is attackable in every plan" in lines[1]
    )
    assert lines[2] == (
        "plan: stage 2 of 3, schedule synthesis (co-observations added where windows are "
        "vulnerable): admm ..."
    )
    assert lines[3].startswith("plan: stage 2 found no plan in ") and (
        "so the next stage runs: schedule synthesis found no secure plan (the time budget of "
        "2 s" in lines[3]
    )
    assert lines[4].startswith("plan: stage 3 of 3, flow planner")
    assert lines[5].startswith("plan: stage 3 of 3 (flow planner (extra robots co-observe the ")
    assert lines[5].endswith(
        "(secured ADMM on the given schedule: proved infeasible; schedule synthesis "
        "(co-observations added where windows are vulnerable): no plan found)"
    )
    assert "audit: 0 vulnerable windows of 44" in text
    plan = load_plan(out)
    assert audit(plan).secure and plan.metadata["planner"] == "flow"
    door = plan.metadata["front_door"]
    assert door["stage"] == 3 and door["planner"] == "flow"
    assert [s["outcome"] for s in door["stages"]] == [
        "proved infeasible",
        "no plan found",
        "found the plan",
    ]


def test_a_plan_found_by_the_first_stage_stops_there(tmp_path, write, capsys):
    sc = write("tiny.yaml", TINY.format(T=10, t=5))
    out = tmp_path / "p.json"
    assert main(["plan", str(sc), "--planner", "auto", "-o", str(out)]) == 0  # auto: IPOPT
    text = capsys.readouterr().out
    assert "plan: stage 1 of 3 (secured ADMM on the given schedule) found the plan in " in text
    assert "plan: stage 2" not in text and "plan: stage 3" not in text
    assert load_plan(out).metadata["front_door"]["stage"] == 1


def test_exit_codes_bad_option_2_at_once_proved_2_none_found_3(tmp_path, write, capsys):
    sc = write("tiny.yaml", TINY.format(T=10, t=5))
    out = tmp_path / "p.json"
    # a bad option ends the run in the first stage: no later stage would read it differently
    assert main(["plan", str(sc), "--time-budget", "0", "-o", str(out)]) == 2
    cap = capsys.readouterr()
    assert "stage 2" not in cap.out and "--time-budget must be positive" in cap.err
    # every stage proves that no plan exists: 2, one error line naming each stage's outcome
    bad = write("bad.yaml", TINY.format(T=4, t=2))  # 3 m in 4 steps of 0.5 m
    assert main(["plan", str(bad), "-o", str(out)]) == 2
    cap = capsys.readouterr()
    (line,) = cap.err.strip().splitlines()
    assert line.startswith(
        "error: no stage found a plan (secured ADMM on the given schedule: proved infeasible, "
        "schedule synthesis (co-observations added where windows are vulnerable): proved "
        "infeasible, flow planner (extra robots co-observe the teams, Ch. 5): "
        "proved infeasible); admm: no plan exists"
    )
    assert "3.000 m from its start" in line
    # no stage finds one in its budget: 3, the first stage's last iterate kept
    assert (
        main(["plan", str(sc), "--time-budget", "0.001", "--solver", "admm", "-o", str(out)]) == 3
    )
    cap = capsys.readouterr()
    assert "no plan found" in cap.err and "time budget of 0.001 s ran out" in cap.err
    assert (tmp_path / "p.failed.json").exists() and not out.exists()


def test_a_stage_not_available_is_skipped_and_the_hook_runs_one_that_is():
    from argparse import Namespace

    from tests.planners.test_flow_planner import lanes_scenario

    src = lanes_scenario([2.0, 4.5], [2.7, 3.8, 3.0, 5.0], horizon=30)
    said: list[str] = []
    args = Namespace(coobs=None, rrt_iterations=60)
    stages = [Stage("nothing here", None, why_skipped="not built"), Stage("extra robots", "flow")]
    out = front_door(src, args, lambda p: None, said.append, stages)
    assert out.plan is not None and out.plan.metadata["front_door"]["stage"] == 2
    assert said[0] == "plan: stage 1 of 2, nothing here (0 co-observations): skipped, not built"
    assert said[-1].startswith("plan: stage 2 of 2 (extra robots) found the plan in ")
    # a stage's own settings go on top of the command line's
    bad = [Stage("flow with a bad weight", "flow", {"method": "nope"})]
    with pytest.raises(Exception, match=r"nope|method"):
        front_door(src, args, lambda p: None, said.append, bad)


def test_the_yard_with_its_schedule_is_refused_by_the_secured_admm_within_seconds(tmp_path, capsys):
    start = time.perf_counter()
    assert main(["plan", str(YARD), "--planner", "admm", "-o", str(tmp_path / "p.json")]) == 2
    assert time.perf_counter() - start < 5.0
    (line,) = capsys.readouterr().err.strip().splitlines()
    assert line.startswith(
        "error: no plan exists: co-observation 0 (teams 1 and 2 at t = 8) cannot be secured"
    )
    assert "--planner flow" in line


@pytest.mark.slow
def test_the_yard_gets_a_secure_plan_from_the_front_door(tmp_path, capsys):
    """The Must show of issue 33 item 3 (slow: about 12 s of CPU, most of it the unsecured
    ADMM plan synthesis starts from; its secured solves take about 2 s)."""
    out = tmp_path / "p.json"
    assert main(["plan", str(YARD), "-o", str(out)]) == 0
    text = capsys.readouterr().out
    assert "plan: stage 1 proved in " in text and "cannot be secured" in text
    assert "plan: stage 2 of 3 (schedule synthesis" in text and "found the plan" in text
    assert "plan: stage 3" not in text
    plan = load_plan(out)
    assert audit(plan).secure and plan.metadata["front_door"]["stage"] == 2
    assert not plan.flows and len(plan.robot_ids) == 2  # no extra robots
    assert [1, 2, 8] in plan.metadata["synthesis"]["schedule"]  # the given one is kept
