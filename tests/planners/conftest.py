"""Shared planner fixtures: one small two-team problem, planned once per test session."""

import pytest

from baselines.planners.admm import plan_admm
from secenv.scenario import Scenario

SMALL = {
    "name": "small",
    "bounds": [[0, 0], [5, 4]],
    "horizon": 16,
    "v_max": 0.5,
    "d_max": 0.4,
    "forbidden": [{"name": "F", "vertices": [[2.2, 3.1], [2.8, 3.1], [2.8, 3.7], [2.2, 3.7]]}],
    "teams": [{"start": [0.5, 1.5], "goal": [4.5, 1.5]}, {"start": [0.5, 2.5], "goal": [4.5, 2.5]}],
    "schedule": [{"teams": [1, 2], "t": 4}, {"teams": [1, 2], "t": 8}, {"teams": [1, 2], "t": 12}],
}


@pytest.fixture(scope="session")
def small_plans():
    """``(scenario, unsecured plan, secured plan)`` of :data:`SMALL` from the defaults."""
    sc = Scenario.from_dict(SMALL)
    return sc, plan_admm(sc, secured=False), plan_admm(sc, secured=True)
