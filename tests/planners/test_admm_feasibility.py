"""Early, named infeasibility and the wall-clock budget of the ADMM planner."""

import time

import numpy as np
import pytest

from baselines.planners.admm import (
    ADMMError,
    ADMMSettings,
    BudgetError,
    InfeasibleError,
    plan_admm,
)
from baselines.planners.admm.feasibility import check_feasible, infeasibilities
from secenv.plan import load_plan
from secenv.scenario import Scenario, Team, load_scenario
from secenv.security import audit
from tests.conftest import ROOT
from tests.planners.test_admm_planner import SMALL

PLANS = ROOT / "configs" / "plans"


def small(**changes):
    return Scenario.from_dict(dict(SMALL, **changes))


def refused(sc, secured=False, schedule=None):
    """plan_admm must refuse before iterating: fast, no iterate attached, reasons listed."""
    start = time.perf_counter()
    with pytest.raises(InfeasibleError) as info:
        plan_admm(sc, schedule=schedule, secured=secured)
    assert time.perf_counter() - start < 2.0
    assert info.value.result is None and info.value.reasons
    assert str(info.value).startswith("no plan exists")
    return info.value


def test_goal_farther_than_the_horizon_allows_gives_both_numbers():
    err = refused(small(horizon=5, schedule=[]))  # 4 m in 5 steps of 0.5 m
    (reason,) = [r for r in err.reasons if r.startswith("team 1")]
    assert "4.000 m from its start" in reason
    assert "2.475 m it can travel in 5 steps" in reason  # 0.5 m per step less 1%
    assert "v_max dt T = 2.500 m" in reason


def test_waypoint_out_of_reach_from_the_start_or_of_the_goal_or_both():
    early = {"team": 1, "position": [4.5, 3.5], "window": [0, 2], "radius": 0.0}
    err = refused(small(schedule=[], waypoints=[early]))
    assert "waypoints[0] (team 1, t in [0, 2])" in err.reasons[0]
    assert "from the team's start" in err.reasons[0] and "by t = 2" in err.reasons[0]
    late = {"team": 1, "position": [0.5, 3.5], "window": [15, 16], "radius": 0.1}
    err = refused(small(schedule=[], waypoints=[late]))
    assert "from the team's goal" in err.reasons[0] and "after t = 15" in err.reasons[0]
    side = {"team": 1, "position": [2.5, 3.9], "window": [0, 12], "radius": 0.0}
    err = refused(small(horizon=12, schedule=[], waypoints=[side]))
    assert (
        "reaches its disk at t = 6.31 at the earliest but must leave it by t = 5.69"
        in (err.reasons[0])
    )


def test_waypoint_inside_a_region_and_camera_out_of_reach():
    inside = {"team": 2, "position": [2.5, 3.4], "window": [0, 16], "radius": 0.1}
    err = refused(small(schedule=[], waypoints=[inside]))
    assert "lies inside forbidden region 'F' (0.300 m deep)" in err.reasons[0]
    cam = {"name": "cam", "position": [4.5, 3.5], "range": 0.3, "times": [2], "teams": [1]}
    err = refused(small(schedule=[], cameras=[cam]))
    assert "camera 'cam' at t = 2 (team 1, t = 2)" in err.reasons[0]


def test_start_or_goal_inside_a_region():
    sc = small(schedule=[])
    # scenario validation rejects this; a model_copy bypasses it, the planner still refuses
    bad = sc.model_copy(update={"teams": [Team(start=[2.5, 3.4], goal=[4.5, 1.5]), sc.teams[1]]})
    reasons = infeasibilities(bad, secured=False)
    assert reasons == ["team 1: its start (2.50, 3.40) lies inside forbidden region 'F'"]


def test_coobservation_of_teams_that_cannot_meet_in_time():
    teams = [{"start": [0.5, 1.5], "goal": [4.5, 1.5]}, {"start": [4.5, 2.5], "goal": [0.5, 2.5]}]
    err = refused(small(teams=teams, schedule=[{"teams": [1, 2], "t": 2}]))
    (reason,) = err.reasons
    assert "co-observation 0 (teams 1 and 2 at t = 2)" in reason
    assert "within 0.392 m" in reason and "d_max = 0.4 m" in reason
    assert "within 0.99 m of its start (0.50, 1.50)" in reason
    assert "at least 2.143 m apart" in reason  # 4.123 m between the starts - 2 x 0.99 m
    assert infeasibilities(small(teams=teams, schedule=[{"teams": [1, 2], "t": 8}])) == []


def test_window_attackable_in_every_plan_is_refused_only_when_secured():
    sc = small(schedule=[])  # one start-to-goal window of 8 m per team; F 1.6 m off the line
    err = refused(sc, secured=True)
    assert len(err.reasons) == 2
    assert "team 1: window start@0 -> goal@16 is attackable in every plan" in err.reasons[0]
    assert "within the 8.000 m that 16 steps at v_max allow" in err.reasons[0]
    assert infeasibilities(sc, secured=False) == []
    check_feasible(small(), secured=True)  # SMALL's schedule has a secured plan: no claim


def test_shipped_scenarios_without_a_secure_plan_for_their_schedule_are_named():
    assert infeasibilities(load_scenario("thesis_4_5_1")) == []  # a secured plan is shipped
    (reason,) = infeasibilities(load_scenario("thesis_6_6"))
    assert reason.startswith("team 3: window start@0 -> coobs@18 is attackable in every plan")
    assert "1.500 m" in reason and "6.500 m: 8.000 m, within the 9.000 m" in reason
    # the audit agrees on the shipped unsecured plan of that schedule
    un = audit(load_plan(PLANS / "thesis_6_6_admm_unsecured.json"))
    assert [(w.robot, w.first.t, w.second.t) for w in un.vulnerable] == [("robot_3_1", 0, 18)]


def test_time_budget_stops_with_a_named_error_and_the_last_iterate():
    sc = load_scenario("thesis_4_5_1")  # about 40 s to converge: far beyond the budget
    start = time.perf_counter()
    with pytest.raises(BudgetError) as info:
        plan_admm(sc, settings=ADMMSettings(rho=0.01, time_budget=0.3))
    elapsed = time.perf_counter() - start
    assert elapsed < 3.0, elapsed
    msg = str(info.value)
    assert msg.startswith("time budget of 0.3 s ran out after")
    assert "primal residual" in msg and "dual residual" in msg
    assert "most violated constraint family:" in msg and "(most violated:" in msg
    res = info.value.result
    assert isinstance(info.value, ADMMError) and res.stop == "time_budget"
    assert res.solve_time < elapsed and np.isfinite(res.X).all() and res.log
    with pytest.raises(ValueError, match="time_budget must be positive"):
        plan_admm(sc, settings=ADMMSettings(time_budget=0.0))


def test_time_budget_at_a_feasible_iterate_returns_it_unconverged():
    sc = small()
    init = plan_admm(sc, secured=False)
    # from a feasible plan, a penalty too large to move it, a budget spent in the first step
    # (checked after every inner step: one iteration whatever the machine's load) and a
    # tolerance no iterate meets: the feasible iterate comes back unconverged
    settings = ADMMSettings(rho=1e6, mu=1e12, tol_primal=-1.0, time_budget=1e-3)
    plan = plan_admm(sc, init=init, secured=False, settings=settings)
    m = plan.metadata
    assert m["converged"] is False and m["stop"] == "time_budget" and m["iterations"] == 1
    assert max(m["max_violation"].values()) <= 1e-6
    assert m["init"].startswith("plan admm-unsecured ")
