"""Shared planner fixtures: one small two-team problem, planned once per test session."""

import pytest

from baselines.planners.admm import plan_admm
from baselines.planners.admm.problems import SMALL_SECURED
from secenv.scenario import Scenario

SMALL = SMALL_SECURED


@pytest.fixture(scope="session")
def small_plans():
    """``(scenario, unsecured plan, secured plan)`` of :data:`SMALL` from the defaults."""
    sc = Scenario.from_dict(SMALL)
    return sc, plan_admm(sc, secured=False), plan_admm(sc, secured=True)
