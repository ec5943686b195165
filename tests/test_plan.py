import json
import os

import numpy as np
import pytest

from secenv.plan import Plan, PlanError, RobotPlan, VerificationEvent, load_plan
from secenv.scenario import load_scenario
from tests.conftest import ROOT

NAIVE = ROOT / "configs" / "plans" / "thesis_4_5_1_naive.yaml"


@pytest.fixture
def plan():
    return load_plan(NAIVE)


def test_simple_plan_builds_events(plan):
    assert plan.robot_ids == ["robot_1_1", "robot_2_1", "robot_3_1"]
    assert plan.trajectories.shape == (3, 21, 2)
    kinds = [(e.t, e.kind, e.verifier) for e in plan.robot("robot_3_1").events]
    assert kinds == [
        (0, "start", "base"),
        (8, "camera", "checkpoint"),
        (18, "coobs", "robot_2_1"),
        (20, "goal", "base"),
    ]
    assert [e.t for e in plan.robot("robot_1_1").events] == [0, 8, 14, 20]
    assert plan.check() == []


def test_round_trip_is_exact(plan, tmp_path):
    out = plan.save(tmp_path / "p.json")
    data = json.loads(out.read_text())
    assert data["format"] == "secenv.plan/1"
    assert data["scenario"]["name"] == "thesis_4_5_1"  # self-contained
    back = load_plan(out)
    assert back.digest() == plan.digest()
    assert np.array_equal(back.trajectories, plan.trajectories)
    assert back.robots == plan.robots
    # and it was made for this scenario, so an explicit check passes
    load_plan(out, scenario=load_scenario("thesis_4_5_1"))


def test_plan_for_a_different_scenario_is_rejected(plan, tmp_path):
    out = plan.save(tmp_path / "p.json")
    with pytest.raises(PlanError, match=r"made for scenario 'thesis_4_5_1'.*not for 'thesis_6_6'"):
        load_plan(out, scenario=load_scenario("thesis_6_6"))


def test_truncated_file(plan, tmp_path):
    out = plan.save(tmp_path / "p.json")
    text = out.read_text()
    out.write_text(text[: len(text) // 2])
    with pytest.raises(PlanError, match=r"not valid JSON .*truncated"):
        load_plan(out)


def test_nan_rejected_on_read_and_write(plan, tmp_path):
    out = plan.save(tmp_path / "p.json")
    data = json.loads(out.read_text())
    data["trajectories"][0][3][1] = float("nan")
    out.write_text(json.dumps(data))  # python writes a bare NaN token
    with pytest.raises(PlanError, match="non-finite number NaN"):
        load_plan(out)
    plan.metadata["objective"] = float("nan")
    with pytest.raises(PlanError, match="NaN or inf"):
        plan.save(tmp_path / "q.json")
    assert not (tmp_path / "q.json").exists()
    bad = Plan(plan.scenario, plan.trajectories.copy(), plan.robots)
    bad.trajectories[1, 5, 0] = np.nan
    with pytest.raises(PlanError, match="NaN"):
        bad.save(tmp_path / "r.json")


def test_crash_during_save_keeps_previous_file(plan, tmp_path, monkeypatch):
    out = plan.save(tmp_path / "p.json")
    before = out.read_bytes()
    moved = Plan(plan.scenario, plan.trajectories.copy(), plan.robots)
    moved.metadata["note"] = "second version"

    def crash(fd):
        raise OSError("disk on fire")

    monkeypatch.setattr(os, "fsync", crash)
    with pytest.raises(OSError, match="disk on fire"):
        moved.save(out)
    monkeypatch.undo()
    assert out.read_bytes() == before
    assert [p.name for p in tmp_path.iterdir()] == ["p.json"]  # no temp file left behind


def test_violations_are_all_reported(plan):
    traj = plan.trajectories.copy()
    traj[0, 10] += [0.9, 0.0]  # speed violation into and out of step 10
    traj[1, 14] += [0.0, 0.4]  # co-observation at t=14 now too far... and speed
    robots = list(plan.robots)
    r3 = robots[2]
    robots[2] = RobotPlan(r3.id, r3.team, (*r3.events[:-1], VerificationEvent(25, "goal")))
    bad = Plan(plan.scenario, traj, tuple(robots))
    errs = bad.check()
    text = "\n".join(errs)
    assert "team 1: moves" in text and "more than v_max*dt" in text
    assert "robot robot_3_1: the last event must be 'goal' at t=20" in text
    assert "event 3 (goal t=25): time outside [0, 20]" in text
    with pytest.raises(PlanError, match="inconsistent"):
        bad.validate()


def test_event_distance_and_obstacle_violations(plan):
    traj = plan.trajectories.copy()
    traj[0, 8] = [1.2, 3.6]  # robot 1 no longer within d_max of robot 2 at t=8
    traj[1, 11] = [4.0, 3.6]  # team 2 now drives through the obstacle (zone1)
    errs = "\n".join(Plan(plan.scenario, traj, plan.robots).check())
    assert "robot robot_1_1 event 1 (coobs t=8): planned position is" in errs
    assert "crosses obstacle 'zone1'" in errs


def test_bad_shapes_and_keys(tmp_path, write):
    p = write("short.yaml", "scenario: thesis_4_5_1\ntrajectories: [[[0, 0], [1, 1]]]\n")
    with pytest.raises(PlanError, match=r"trajectories\[0\]: expected 21 points"):
        load_plan(p)
    p = write("extra.yaml", "scenario: thesis_4_5_1\ntrajectories: []\nspeed: 3\n")
    with pytest.raises(PlanError, match="unknown keys"):
        load_plan(p)
    p = write(
        "kf.yaml", "scenario: thesis_4_5_1\ntrajectories:\n  - keyframes: [[0, 1, 1], [5, 2, 2]]\n"
    )
    with pytest.raises(PlanError, match="increase from 0 to the horizon 20"):
        load_plan(p)
    p = write("fmt.json", json.dumps({"format": "secenv.plan/9", "scenario": "thesis_4_5_1"}))
    with pytest.raises(PlanError, match="unsupported plan format"):
        load_plan(p)
    p = write("noscen.yaml", "trajectories: []\n")
    with pytest.raises(PlanError, match="missing 'scenario'"):
        load_plan(p)


def test_non_strict_load_keeps_violations(plan, tmp_path):
    data = plan.to_dict()
    data["trajectories"][0][10][0] += 2.0
    p = tmp_path / "v.json"
    p.write_text(json.dumps(data))
    with pytest.raises(PlanError, match="more than v_max"):
        load_plan(p)
    loose = load_plan(p, strict=False)
    assert any("more than v_max" in v for v in loose.metadata["violations"])


def test_saved_files_get_the_usual_mode(tmp_path):
    import os

    old = os.umask(0o022)
    try:
        path = load_plan(NAIVE).save(tmp_path / "p.json")
    finally:
        os.umask(old)
    assert path.stat().st_mode & 0o777 == 0o644
