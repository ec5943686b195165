"""plan_admm end to end: feasibility checked independently, security by the audit."""

import json
import re

import numpy as np
import pytest

from baselines.planners.admm import ADMMError, ADMMSettings, plan_admm, straight_lines
from baselines.planners.admm.check import violations
from secenv.plan import load_plan
from secenv.scenario import Scenario, load_scenario
from secenv.security import audit
from tests.conftest import ROOT
from tests.planners.conftest import SMALL

PLANS = ROOT / "configs" / "plans"


def test_plans_satisfy_every_constraint_to_1e_6(small_plans):
    sc, unsecured, secured = small_plans
    for plan in (unsecured, secured):
        assert plan.check() == []
        v = violations(sc, plan.trajectories, secured=True)
        assert max(x for k, x in v.items() if k != "reachability") <= 1e-6, v
        json.dumps(plan.to_dict())  # metadata is plain JSON
        m = plan.metadata
        assert m["info_min"] <= m["info_max"] and m["iterations"] > 0
        assert set(m["max_violation"]) >= {"velocity", "region", "coobservation"}
        log = np.array(m["log"])  # iteration log: iter, objective, primal, dual, rho, feasible
        feasible = m["log_columns"].index("feasible")
        assert log.shape == (m["iterations"], len(m["log_columns"])) and log[-1, feasible] == 1.0


def test_secured_plan_has_no_vulnerable_window_and_unsecured_has(small_plans):
    _, unsecured, secured = small_plans
    assert audit(secured).secure
    assert len(audit(unsecured).vulnerable) > 0
    # security costs information, but not much here
    assert secured.metadata["objective"] <= unsecured.metadata["objective"] + 1e-3


def test_planner_improves_on_its_straight_line_initialization(small_plans):
    sc, unsecured, _ = small_plans
    from secenv.mapping import InformationField

    f = InformationField.from_scenario(sc)
    assert f.objective(unsecured.trajectories) > f.objective(straight_lines(sc)) + 0.1


def test_infeasible_problem_raises_with_the_last_iterate():
    # a wall across the workspace: no proof before iterating (the reachable-set bounds ignore
    # obstacles), so the solver runs and fails at its iteration limit (goals out of reach are
    # refused up front: tests/planners/test_admm_feasibility.py)
    wall = {"name": "wall", "vertices": [[0, 1.9], [5, 1.9], [5, 2.1], [0, 2.1]]}
    d = dict(
        SMALL,
        schedule=[],
        forbidden=[],
        obstacles=[wall],
        teams=[{"start": [1.0, 0.5], "goal": [1.0, 3.5]}],
    )
    sc = Scenario.from_dict(d)
    with pytest.raises(ADMMError, match="failed: no convergence in 15 iterations") as info:
        plan_admm(sc, secured=False, settings=ADMMSettings(max_iter=15))
    msg = str(info.value)
    # the iterate is stretched against the wall: speed and wall both violated, each named
    assert re.search(r"most violated constraint family: (velocity|region \(wall\)) \(", msg)
    assert re.search(r"\(most violated: (velocity|region)\); to try: (velocity|region): ", msg)
    assert msg.startswith("stage constraints and a single-shot restart both failed: ")
    assert info.value.result is not None and np.isfinite(info.value.result.X).all()
    assert info.value.result.stop == "max_iter"


def test_bad_requests_are_rejected_clearly():
    sc = Scenario.from_dict(SMALL)
    with pytest.raises(ValueError, match="invalid"):
        plan_admm(sc, schedule=[{"teams": [1, 1], "t": 3}])
    with pytest.raises(ValueError, match="outside"):
        plan_admm(sc, schedule=[{"teams": [1, 2], "t": 99}])
    with pytest.raises(ValueError, match="shape"):
        plan_admm(sc, init=np.zeros((2, 3, 2)))
    with pytest.raises(ADMMError, match="NaN"):
        plan_admm(sc, init=np.full((2, 17, 2), np.nan))


def test_shipped_admm_plans_audit_as_claimed():
    sc = load_scenario("thesis_4_5_1")
    secured = load_plan(PLANS / "thesis_4_5_1_admm.json", scenario=sc)
    unsecured = load_plan(PLANS / "thesis_4_5_1_admm_unsecured.json", scenario=sc)
    assert secured.metadata["planner"] == "admm" and audit(secured).secure
    assert unsecured.metadata["planner"] == "admm-unsecured"
    assert not audit(unsecured).secure
    for plan in (secured, unsecured):
        v = violations(sc, plan.trajectories, secured=False)
        assert max(v.values()) <= 1e-6, v


def _replan(name, secured, init=None, rho=1.0):
    sc = load_scenario(name)
    plan = plan_admm(sc, init=init, secured=secured, settings=ADMMSettings(rho=rho))
    v = violations(sc, plan.trajectories, secured=secured)
    assert max(v.values()) <= 1e-6, (name, v)
    return plan


def test_thesis_3_4_plans_from_the_shipped_scenarios():
    """Fig. 3-1 from straight lines, then Fig. 3-2 from it (infeasible start: crosses regions)."""
    free = _replan("thesis_3_4_free", secured=False)
    sc = load_scenario("thesis_3_4_forbidden")
    assert violations(sc, free.trajectories, secured=False)["region"] > 0.1
    forb = _replan("thesis_3_4_forbidden", secured=False, init=free)
    assert not audit(forb).secure  # no schedule: start-to-goal windows reach the regions
    for plan in (free, forb):  # coverage: no field point left without information
        assert plan.metadata["info_min"] > 5.0


@pytest.mark.slow
@pytest.mark.parametrize(
    ("name", "secured", "rho"),
    [("thesis_4_5", False, 1.0), ("thesis_4_5_1", True, 0.01), ("thesis_4_5_1", False, 0.01)],
)
def test_thesis_4_plans_from_the_shipped_scenarios(name, secured, rho):
    plan = _replan(name, secured, rho=rho)
    if secured:
        assert audit(plan).secure
    elif name == "thesis_4_5_1":
        assert not audit(plan).secure


def test_shipped_secured_thesis_6_6_plan_audits_secure():
    """The scenario's schedule has no secure plan; the shipped one adds two co-observations."""
    sc = load_scenario("thesis_6_6")
    plan = load_plan(PLANS / "thesis_6_6_admm.json", scenario=sc)
    report = audit(plan)
    assert report.secure and len(report.windows) == 21
    m = plan.metadata
    assert m["planner"] == "admm" and m["converged"] and m["stop"] == "converged"
    schedule = [{"teams": list(c.teams), "t": c.t} for c in sc.schedule]
    extra = [{"teams": [2, 3], "t": 5}, {"teams": [1, 3], "t": 13}]
    assert m["schedule"] == schedule + extra
    assert "--coobs 2,3,5 --coobs 1,3,13" in m["command"] and m["init"].startswith("plan admm-")
    v = violations(sc, plan.trajectories, m["schedule"], secured=True)
    assert max(v.values()) <= 1e-6, v
