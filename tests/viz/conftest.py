"""Episodes the viewer tests draw, recorded once per session."""

import pytest

from secenv.plan import load_plan
from secenv.viz import record_episode
from tests.conftest import ROOT

PLANS = ROOT / "configs" / "plans"


@pytest.fixture(scope="session")
def deviating_episode():
    """Sec. 6.6's secured plan against the bold attacker, seed 1: deviations for online tasks
    (realized chains with departure and regroup checks), alarms, and an intrusion."""
    ep = record_episode(load_plan(PLANS / "thesis_6_6_admm.json"), "bold", seed=1)
    assert ep.deviations and ep.alarms and (ep.first_intrusion >= 0).any()
    return ep


@pytest.fixture(scope="session")
def undetected_episode():
    """Sec. 4.5.1's unsecured plan against the oracle, seed 0: an undetected intrusion through
    a vulnerable window."""
    ep = record_episode(load_plan(PLANS / "thesis_4_5_1_admm_unsecured.json"), "oracle", seed=0)
    assert ep.undetected
    return ep
