import numpy as np
import pytest
from scipy.stats import binomtest

from baselines.attackers import BoldAttacker, HonestAttacker, OracleAttacker
from secenv.evaluate import evaluate, wilson, write_report
from secenv.plan import load_plan
from tests.conftest import ROOT

PLANS = ROOT / "configs" / "plans"


@pytest.mark.parametrize(("k", "n"), [(0, 10), (3, 10), (10, 10), (354, 1000)])
def test_wilson_interval_matches_scipy(k, n):
    ci = binomtest(k, n).proportion_ci(method="wilson")
    np.testing.assert_allclose(wilson(k, n), (ci.low, ci.high), atol=1e-12)


def test_matrix_on_the_shipped_plans(tmp_path):
    plans = {
        "secured": load_plan(PLANS / "thesis_4_5_1_admm.json"),
        "unsecured": load_plan(PLANS / "thesis_4_5_1_admm_unsecured.json"),
    }
    attackers = {"oracle": OracleAttacker, "bold": BoldAttacker, "honest": HonestAttacker}
    cells = {(c.plan, c.attacker): c for c in evaluate(plans, attackers, episodes=300, seed=5)}
    for c in cells.values():
        assert c.false_alarm == 0.0  # no alarm without an attack, anywhere
    for a in attackers:
        assert cells["secured", a].undetected == 0.0
    assert cells["unsecured", "oracle"].undetected > 0.2  # robot 3's window, ~1/3 of episodes
    assert cells["unsecured", "oracle"].detected == 0.0
    assert cells["secured", "bold"].detected == 1.0 and cells["secured", "bold"].attempt == 1.0
    honest = cells["secured", "honest"]
    assert honest.attempt == 0.0
    # an honest team gathers exactly the plan's information
    assert honest.info_softmin == pytest.approx(plans["secured"].metadata["objective"], abs=1e-6)
    files = write_report(list(cells.values()), tmp_path)
    assert all(p.exists() for p in files)
    assert "| secured | oracle | 300 |" in files[0].read_text()
