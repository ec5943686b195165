import json

import pytest

from secenv.cli import main
from secenv.plan import load_plan
from tests.conftest import ROOT

NAIVE = str(ROOT / "configs" / "plans" / "thesis_4_5_1_naive.yaml")


def test_audit_reports_vulnerable_window_and_fails(capsys, tmp_path):
    out = tmp_path / "r.json"
    assert main(["audit", NAIVE, "--json", str(out)]) == 1
    text = capsys.readouterr().out
    assert "VULNERABLE" in text and "NOT SECURE" in text
    report = json.loads(out.read_text())
    assert report["secure"] is False and any(w["status"] == "vulnerable" for w in report["windows"])
    assert main(["audit", "thesis_4_5_1_naive"]) == 1  # shipped plan by name


def test_audit_of_a_secure_plan_exits_zero(tmp_path, capsys):
    # the Sec. 3.4 world without forbidden regions: nothing to attack
    plan = {
        "scenario": "thesis_3_4_free",
        "trajectories": [
            {"keyframes": [[0, 1, 0.5], [100, 1, 9.5]]},
            {"keyframes": [[0, 5, 0.5], [100, 5, 9.5]]},
            {"keyframes": [[0, 9, 0.5], [100, 9, 9.5]]},
        ],
    }
    p = tmp_path / "free.json"
    p.write_text(json.dumps(plan))
    assert main(["audit", str(p)]) == 0
    assert "plan is SECURE" in capsys.readouterr().out


def test_audit_certifies_deviations(tmp_path, capsys):
    plan = str(ROOT / "configs/plans/thesis_6_6_admm.json")
    out = tmp_path / "r.json"
    ok = ["--deviation", "robot_1_2,4,12,robot_1_1"]
    assert main(["audit", plan, *ok, "--json", str(out)]) == 0
    assert "CERTIFIED" in capsys.readouterr().out
    assert json.loads(out.read_text())["deviations"]["certified"] is True
    # robot_1_1 co-observes team 2 at t = 8: it may not be away then
    assert main(["audit", plan, "--deviation", "robot_1_1,4,12,robot_1_2"]) == 1
    assert "must verify robot_2_1" in capsys.readouterr().out
    assert main(["audit", plan, "--deviation", "robot_1_2,4"]) == 2
    assert "ROBOT,T_DEPART,T_REGROUP,VERIFIER" in capsys.readouterr().err


def test_show_scenario_and_plan(tmp_path):
    assert main(["show", "thesis_4_5_1", "-o", str(tmp_path / "s.png")]) == 0
    assert main(["show", NAIVE, "-o", str(tmp_path / "p.png")]) == 0
    for name in ("s.png", "p.png"):
        assert (tmp_path / name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_demo_writes_its_outputs(tmp_path, capsys):
    args = ["--episodes", "40", "--ppo-steps", "1024", "--strike-decisions", "0"]
    assert main(["demo", "--out", str(tmp_path), *args]) == 0
    names = {p.name for p in tmp_path.iterdir()}
    for plan in ("thesis_4_5_1_admm", "thesis_4_5_1_admm_unsecured", "thesis_4_5_1_naive"):
        assert {f"{plan}.audit.txt", f"{plan}.audit.json", f"{plan}.png"} <= names
    assert "VULNERABLE" not in (tmp_path / "thesis_4_5_1_admm.audit.txt").read_text()
    assert "VULNERABLE" in (tmp_path / "thesis_4_5_1_admm_unsecured.audit.txt").read_text()
    assert "0 of 10 windows vulnerable" in (tmp_path / "summary.txt").read_text()
    assert {"matrix.md", "matrix.csv", "matrix.png"} <= names
    matrix = (tmp_path / "matrix.md").read_text()
    assert "| thesis_4_5_1_admm | oracle | 40 | 0.0%" in matrix
    assert "| thesis_4_5_1_admm | ppo | 40 | 0.0%" in matrix  # nothing gets through
    assert "| thesis_4_5_1_admm | ppo-plain | 40 | 0.0%" in matrix  # the plain learner's row
    assert "| thesis_4_5_1_admm_unsecured | ppo-plain | 40 |" in matrix


@pytest.mark.slow
def test_demo_has_a_plain_ppo_strike_row(tmp_path):
    """make demo's plain PPO row with the strike action (4,096 decisions per plan, SB3
    defaults): the naive plan's attack found, nothing through the secured plan."""
    args = ["--episodes", "300", "--ppo-steps", "0", "--strike-decisions", "4096"]
    assert main(["demo", "--out", str(tmp_path), *args]) == 0
    rows = {
        line.split("|")[1].strip(): line.split("|")
        for line in (tmp_path / "matrix.md").read_text().splitlines()
        if "| ppo-strike |" in line
    }
    assert set(rows) == {"thesis_4_5_1_admm", "thesis_4_5_1_admm_unsecured", "thesis_4_5_1_naive"}
    assert rows["thesis_4_5_1_admm"][4].strip() == "0.0%"
    assert float(rows["thesis_4_5_1_naive"][4].strip().rstrip("%")) > 20.0


TINY = """
name: tiny
bounds: [[0, 0], [4, 3]]
horizon: {T}
v_max: 0.5
d_max: 0.4
forbidden:
  - {{name: F, vertices: [[1.8, 2.4], [2.2, 2.4], [2.2, 2.9], [1.8, 2.9]]}}
teams:
  - {{start: [0.5, 1.0], goal: [3.5, 1.0]}}
  - {{start: [0.5, 2.0], goal: [3.5, 2.0]}}
schedule:
  - {{teams: [1, 2], t: {t}}}
"""


def test_plan_command_writes_a_secured_plan_and_reports_failure(tmp_path, write, capsys):
    sc = write("tiny.yaml", TINY.format(T=10, t=5))
    out = tmp_path / "p.json"
    args = ["--planner", "admm", "--solver", "admm"]  # the ADMM's stages (auto: IPOPT here)
    assert main(["plan", str(sc), *args, "-o", str(out)]) == 0
    text = capsys.readouterr().out
    assert "0 vulnerable windows" in text and "stage 1 of 3" in text
    assert "  stage velocity (bounds, velocity): " in text and "  stage reachability (" in text
    assert main(["audit", str(out)]) == 0
    assert load_plan(out).metadata["strategy"] == "continuation"
    single = tmp_path / "single.json"
    assert main(["plan", str(sc), *args, "--strategy", "single", "-o", str(single)]) == 0
    assert "  stage single (" in capsys.readouterr().out
    with pytest.raises(SystemExit) as info:  # argparse refuses an unknown strategy
        main(["plan", str(sc), "--strategy", "greedy", "-o", str(single)])
    assert info.value.code == 2 and "invalid choice: 'greedy'" in capsys.readouterr().err
    bad = write("bad.yaml", TINY.format(T=4, t=2))  # 3 m in 4 steps of 0.5 m: infeasible
    # proved before iterating since issue 14: an input error (2), nothing written
    assert main(["plan", str(bad), "--max-iter", "12", "-o", str(tmp_path / "b.json")]) == 2
    assert "goal (3.50, 1.00) is 3.000 m from its start" in capsys.readouterr().err
    assert not (tmp_path / "b.failed.json").exists() and not (tmp_path / "b.json").exists()


def test_errors_exit_2_with_a_message(tmp_path, capsys):
    assert main(["audit", "no_such_thing"]) == 2
    assert "error:" in capsys.readouterr().err
    assert main(["audit", "thesis_4_5_1"]) == 2  # a scenario is not a plan
    bad = tmp_path / "bad.json"
    bad.write_text('{"format": "secenv.plan/1", "scen')
    assert main(["audit", str(bad)]) == 2
    assert "truncated" in capsys.readouterr().err


def test_scenarios_lists_shipped(capsys):
    assert main(["scenarios"]) == 0
    out = capsys.readouterr().out
    assert "thesis_4_5_1" in out and "thesis_4_5_1_naive" in out


def test_plan_command_flow_secures_a_plan(tmp_path, capsys):
    from tests.planners.test_flow_planner import lanes_scenario

    src = lanes_scenario([2.0, 4.5], [2.7, 3.8, 3.0, 5.0], horizon=30).save(tmp_path / "in.json")
    assert main(["audit", str(src)]) == 1  # the input is attackable
    out = tmp_path / "flow.json"
    args = ["plan", str(src), "--planner", "flow", "--rrt-iterations", "60", "-o", str(out)]
    assert main(args) == 0
    text = capsys.readouterr().out
    assert "0 vulnerable windows" in text and "cross-trajectory robots" in text
    assert main(["audit", str(out)]) == 0
    grazing = lanes_scenario([2.0, 4.5], [2.3, 3.8, 3.0, 5.0]).save(tmp_path / "graze.json")
    assert main(["plan", str(grazing), "--planner", "flow", "-o", str(tmp_path / "g.json")]) == 3
    assert "too close" in capsys.readouterr().err
    assert not (tmp_path / "g.json").exists()


def test_plan_command_apmapf_admm_synthesizes_the_schedule(tmp_path, capsys):
    """``--planner apmapf+admm`` on a generated world with no schedule: the grid plan's
    meetings become the co-observations, and the written plan audits secure."""
    from secenv.security import audit
    from tests.planners.conftest import grid_world_file

    grid_world_file(tmp_path / "w.yaml")
    out = tmp_path / "p.json"
    args = ["plan", str(tmp_path / "w.yaml"), "--planner", "apmapf+admm", "-o", str(out)]
    assert main(args) == 0
    text = capsys.readouterr().out
    assert "apmapf: 12 x 12 grid of 0.5 m cells" in text and "co-observations" in text
    plan = load_plan(out)
    assert plan.metadata["planner"] == "apmapf+admm" and audit(plan).secure
    assert not plan.scenario.schedule and plan.metadata["apmapf"]["schedule"]


def test_plan_command_exit_codes_infeasible_2_budget_3(tmp_path, write, capsys):
    bad = write("bad.yaml", TINY.format(T=4, t=2))  # 3 m in 4 steps of 0.5 m: proved up front
    assert (
        main(["plan", str(bad), "--planner", "admm-unsecured", "-o", str(tmp_path / "b.json")]) == 2
    )
    err = capsys.readouterr().err
    assert "no plan exists" in err and "3.000 m from its start" in err and "1.980 m" in err
    assert not (tmp_path / "b.json").exists() and not (tmp_path / "b.failed.json").exists()
    sc = write("tiny.yaml", TINY.format(T=10, t=5))
    out = tmp_path / "p.json"
    budget = ["--planner", "admm", "--time-budget", "0.001", "--solver", "admm"]
    assert main(["plan", str(sc), *budget, "-o", str(out)]) == 3
    err = capsys.readouterr().err
    assert "time budget of 0.001 s ran out after 1 iteration (" in err and "most violated" in err
    assert (tmp_path / "p.failed.json").exists() and not out.exists()
    assert main(["plan", str(sc), "--time-budget", "0", "-o", str(out)]) == 2
    assert main(["plan", str(sc), "--coobs", "1,1,3", "-o", str(out)]) == 2
    assert main(["plan", str(sc), "--coobs", "1,2", "-o", str(out)]) == 2
    assert "expected TEAM_A,TEAM_B,STEP" in capsys.readouterr().err


def test_plan_command_refuses_thesis_6_6_whose_shipped_secured_plan_audits_clean(tmp_path, capsys):
    out = tmp_path / "s.json"
    # the secured ADMM alone (with no --planner the flow planner would run next)
    assert main(["plan", "thesis_6_6", "--planner", "admm", "-o", str(out)]) == 2  # at once
    assert "team 3: window start@0 -> coobs@18 is attackable" in capsys.readouterr().err
    assert main(["audit", "thesis_6_6_admm"]) == 0  # the shipped secured plan
    assert "21 windows, 0 vulnerable: plan is SECURE" in capsys.readouterr().out


def test_evaluate_takes_trained_models_checked_against_the_plan(tmp_path, capsys):
    from baselines.attackers.ppo import train
    from tests.conftest import tiny_training

    naive = str(ROOT / "configs/plans/thesis_4_5_1_naive.yaml")
    cfg = tiny_training(plan=naive, timesteps=512)
    train(cfg, tmp_path / "run", progress=False)
    out = tmp_path / "eval"
    args = ["--episodes", "8", "--out", str(out), "--backend", "serial"]
    assert main(["evaluate", naive, "--attackers", f"oracle,ppo:{tmp_path / 'run'}", *args]) == 0
    assert "ppo" in (out / "matrix.csv").read_text()
    secured = str(ROOT / "configs/plans/thesis_4_5_1_admm.json")
    assert main(["evaluate", secured, "--attackers", f"ppo:{tmp_path / 'run'}", *args]) == 2
    assert "no PPO model given was trained on" in capsys.readouterr().err
    assert main(["evaluate", naive, "--attackers", "ppo:/no/such/run", *args]) == 2


def test_a_reader_that_leaves_is_no_internal_error(tmp_path, monkeypatch, capsys):
    """``secenv list | head -1``: the pipe breaks while the command prints; exit 0, quietly."""
    import sys

    from secenv.cli.listing import Listing

    def broken(self, args):
        raise BrokenPipeError(32, "Broken pipe")

    monkeypatch.setattr(Listing, "run", broken)
    with open(tmp_path / "out", "w") as out:
        monkeypatch.setattr(sys, "stdout", out)
        assert main(["list"]) == 0
    assert "internal error" not in capsys.readouterr().err


#: the shipped data as ``secenv scenarios`` prints it
PRINTED_PLAN = "configs/plans/thesis_4_5_1_naive.yaml"


def test_scenarios_prints_paths_every_command_takes_from_any_directory(
    tmp_path, monkeypatch, capsys
):
    """Issue 34: the paths ``secenv scenarios`` prints, and the shipped names, work from a
    directory without ``configs/`` (as from a wheel); a shipped plan path was read as a
    scenario ("trajectories: Extra inputs are not permitted")."""
    monkeypatch.chdir(tmp_path)
    assert main(["scenarios"]) == 0
    printed = [ln.removeprefix("plan: ") for ln in capsys.readouterr().out.splitlines()]
    assert PRINTED_PLAN in printed and "configs/plans/thesis_4_5_1_admm.json" in printed
    assert not (tmp_path / "configs").exists()
    for target in (PRINTED_PLAN, "thesis_4_5_1_naive", "thesis_4_5_1_naive.yaml"):
        assert main(["audit", target]) == 1, target
        assert "NOT SECURE" in capsys.readouterr().out
    assert main(["audit", "configs/plans/thesis_4_5_1_admm.json"]) == 0
    assert main(["audit", "configs/scenarios/thesis_4_5_1.yaml"]) == 2
    assert "is a scenario, not a plan" in capsys.readouterr().err
    shown = ("configs/scenarios/thesis_4_5_1.yaml", "thesis_4_5_1", PRINTED_PLAN)
    for k, target in enumerate(shown):
        assert main(["show", target, "-o", f"{k}.png"]) == 0, target
        assert (tmp_path / f"{k}.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert main(["plan", PRINTED_PLAN, "--planner", "flow", "-o", "flow.json"]) == 0
    assert load_plan(tmp_path / "flow.json").metadata["planner"] == "flow"
    assert main(["plan", "configs/scenarios/nope.yaml", "-o", "x.json"]) == 2
    assert "no file, shipped plan or shipped scenario named 'configs/scenarios/nope.yaml'" in (
        capsys.readouterr().err
    )
    plans = [PRINTED_PLAN, "configs/plans/thesis_4_5_1_admm.json"]
    opts = ["--attackers", "random", "--episodes", "2", "--backend", "serial", "--no-examples"]
    assert main(["evaluate", *plans, *opts, "--out", "ev"]) == 0
    rows = (tmp_path / "ev" / "matrix.csv").read_text()
    assert "thesis_4_5_1_naive" in rows and "thesis_4_5_1_admm" in rows
    assert main(["evaluate", "thesis_4_5_1", *opts, "--out", "ev2"]) == 2
    assert "is a scenario, not a plan" in capsys.readouterr().err


def test_a_file_of_ones_own_wins_over_a_shipped_one_of_the_same_name(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    free = {  # secure: the Sec. 3.4 world without forbidden regions
        "scenario": "thesis_3_4_free",
        "trajectories": [
            {"keyframes": [[0, 1, 0.5], [100, 1, 9.5]]},
            {"keyframes": [[0, 5, 0.5], [100, 5, 9.5]]},
            {"keyframes": [[0, 9, 0.5], [100, 9, 9.5]]},
        ],
    }
    mine = tmp_path / PRINTED_PLAN
    mine.parent.mkdir(parents=True)
    mine.write_text(json.dumps(free))  # (JSON is YAML)
    (tmp_path / "thesis_4_5_1_naive.yaml").write_text(json.dumps(free))
    assert main(["audit", PRINTED_PLAN]) == 0  # the shipped one is not secure: exit 1
    assert main(["audit", "thesis_4_5_1_naive.yaml"]) == 0
    assert main(["audit", "thesis_4_5_1_naive"]) == 1  # a bare name: the shipped plan
    assert main(["audit", "configs"]) == 2  # a folder is no plan


def test_the_installed_command_runs_a_printed_path_outside_the_checkout(tmp_path):
    import subprocess
    import sys

    run = subprocess.run(
        [sys.executable, "-m", "secenv.cli", "audit", PRINTED_PLAN],
        cwd=tmp_path,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert run.returncode == 1, run.stderr
    assert "10 windows, 1 vulnerable: plan is NOT SECURE" in run.stdout


def test_list_envs_prints_every_id_with_its_kind(capsys):
    import secenv

    assert main(["list", "envs"]) == 0
    out = capsys.readouterr().out
    rows = {ln.split()[0]: ln.split()[1] for ln in out.splitlines() if ln.startswith("  ")}
    assert rows == dict.fromkeys(secenv.env_ids(), "pettingzoo") | {
        "secenv/attacker-v0": "gymnasium"
    }
    assert "PettingZoo parallel env, secenv.make(ID)" in out
    assert "Gymnasium env, gymnasium.make(ID)" in out
    assert main(["list"]) == 0  # everything, the envs included
    assert "random_v0" in capsys.readouterr().out
