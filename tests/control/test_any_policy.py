"""A small any-policy sweep (``benchmarks/any_policy.py``) on ``thesis_6_6_admm``: robots driven
by arbitrary policies raise no alarm and no intrusion under the rejoin-the-plan barrier, and the
straight-line barrier (the mutation) raises alarms on the same episodes."""

import importlib.util
import sys

from secenv.plan import load_plan
from tests.conftest import ROOT

PLAN = ROOT / "configs" / "plans" / "thesis_6_6_admm.json"


def _bench():
    spec = importlib.util.spec_from_file_location(
        "any_policy", ROOT / "benchmarks" / "any_policy.py"
    )
    mod = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = mod  # dataclasses look their module up
    spec.loader.exec_module(mod)
    return mod


def test_any_policy_sweep_thesis_6_6_rejoin_vs_euclidean():
    bench, plan = _bench(), load_plan(PLAN)
    for barrier in ("rejoin", "euclidean"):
        rows = bench.sweep([("thesis_6_6_admm", plan)], 6, barrier)
        assert len(rows) == len(bench.POLICIES) * len(bench.MODES)
        alarms = sum(r.alarms for r in rows)
        assert sum(r.intrusions for r in rows) == 0
        if barrier == "rejoin":
            assert alarms == 0 and sum(r.fallback_steps for r in rows) == 0, rows
        else:
            assert alarms > 0
