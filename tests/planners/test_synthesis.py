"""Schedule synthesis (``--schedule auto``, issue 33 item 1): the yard with its schedule removed
gets a secure plan with no extra robots, checked by the audit and, independently, by the
brute-force grid attack search of :mod:`tests.brute_force`; the refusals are exit codes of the
contract with one line."""

import numpy as np
import pytest

from baselines.planners.synthesis import (
    SynthesisError,
    SynthesisSettings,
    scenario_without,
    synthesize_schedule,
)
from secenv.cli import main
from secenv.plan import Plan
from secenv.scenario import load_scenario
from secenv.security import audit
from tests.brute_force import grid_attack
from tests.conftest import ROOT
from tests.test_cli import TINY

YARD = ROOT / "examples" / "yard.yaml"


def test_the_yard_without_a_schedule_gets_a_secure_plan_no_brute_force_attack_finds_a_way():
    yard = load_scenario(YARD)
    lines: list[str] = []
    plan = synthesize_schedule(
        scenario_without(yard),
        [],
        SynthesisSettings(time_budget=60.0),
        progress=lambda p: lines.append(p.message),
    )
    syn = plan.metadata["synthesis"]
    assert syn["start"] == [] and syn["coobservations"] == len(syn["schedule"]) >= 2
    assert plan.metadata["schedule"] == [{"teams": [a, b], "t": t} for a, b, t in syn["schedule"]]
    assert lines[-1].startswith(f"synthesis: {syn['coobservations']} co-observations")
    # no extra robots: the scenario's two robots, no flows
    assert plan.robot_ids == ["robot_1_1", "robot_2_1"] and not plan.flows
    assert audit(plan).secure and not plan.check()
    # the independent chain check: a grid search of the monitor's rules finds no undetected
    # intrusion ...
    for rid in plan.robot_ids:
        assert grid_attack(plan, rid, h=0.1) is None, rid
    # ... while the same trajectories without the synthesized co-observations are attacked
    bare = Plan.from_simple(plan.scenario, np.array(plan.trajectories), [])
    assert any(grid_attack(bare, rid, h=0.1) is not None for rid in bare.robot_ids)


def test_a_scenario_of_one_team_cannot_get_co_observations_and_says_so(write):
    one = write(
        "one.yaml",
        TINY.format(T=10, t=5)
        .split("schedule:")[0]
        .replace("  - {start: [0.5, 2.0], goal: [3.5, 2.0]}\n", ""),
    )
    with pytest.raises(SynthesisError, match="has one team, and a co-observation needs two"):
        synthesize_schedule(load_scenario(one), [], SynthesisSettings(time_budget=20.0))


def test_schedule_refusals_are_exit_codes_of_the_contract_with_one_line(tmp_path, write, capsys):
    sc = write("tiny.yaml", TINY.format(T=10, t=5))
    out = str(tmp_path / "p.json")
    # the unsecured planner does not synthesize: bad option, exit 2
    assert (
        main(["plan", str(sc), "--planner", "admm-unsecured", "--schedule", "auto", "-o", out]) == 2
    )
    (line,) = capsys.readouterr().err.strip().splitlines()
    assert "--schedule auto synthesizes a schedule for a secure plan" in line
    # a given co-observation the teams cannot meet stays given: proved, exit 2
    far = write("far.yaml", TINY.format(T=10, t=1).replace("[0.5, 2.0]", "[0.5, 2.9]"))
    assert main(["plan", str(far), "--planner", "admm", "--schedule", "auto", "-o", out]) == 2
    (line,) = capsys.readouterr().err.strip().splitlines()
    assert "co-observation 0 (teams 1 and 2 at t = 1)" in line
    # none found in the budget: exit 3, one line, the last trajectories kept
    assert (
        main(
            [
                "plan",
                str(YARD),
                "--planner",
                "admm",
                "--schedule",
                "fresh",
                "--time-budget",
                "0.5",
                "-o",
                out,
            ]
        )
        == 3
    )
    (line, kept) = capsys.readouterr().err.strip().splitlines()
    assert line.startswith("error: schedule synthesis found no secure plan (the time budget")
    assert "p.failed.json" in kept
