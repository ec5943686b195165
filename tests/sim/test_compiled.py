"""The compiled plan: one set of tables per plan, shared, read-only, equal to the plan read
directly."""

import numpy as np
import pytest

from secenv.env import BatchedEnv
from secenv.plan import load_plan
from secenv.sim.compiled import compile_plan
from tests.conftest import ROOT

PLANS = sorted((ROOT / "configs" / "plans").glob("*.*"))


@pytest.mark.parametrize("path", PLANS, ids=lambda p: p.name)
def test_tables_equal_the_plan_read_directly(path):
    plan = load_plan(path)
    c = compile_plan(plan)
    T = plan.scenario.horizon
    for i, r in enumerate(plan.robots):
        np.testing.assert_array_equal(c.reference[i], plan.positions(r.id))
        for t in range(T + 1):
            later = [e.t for e in r.events if e.t > t]
            assert c.next_event[i, t] == (min(later) if later else -1)
    for t in range(T + 1):
        due = c.events.due(t)
        want = sorted(
            (i, j) for i, r in enumerate(plan.robots) for j, e in enumerate(r.events) if e.t == t
        )
        got = (
            [] if due is None else sorted(zip(due.robot.tolist(), due.event.tolist(), strict=True))
        )
        assert got == want
        assert (due is None) == (not want)  # a step without events has no table
    np.testing.assert_array_equal(c.reference_next[T], c.reference[:, T])
    for i, r in enumerate(plan.robots):
        for j, e in enumerate(r.events):
            centre, radius = plan.disk(r.id, e)
            np.testing.assert_array_equal(c.event_centres[i, j], centre)
            assert c.events.radius[i, j] == radius
        for t in range(T + 1):
            later = [e for e in r.events if e.t > t]
            if not later:
                assert c.next_event[i, t] == -1 and c.next_check_radius[i, t] == 0
                continue
            t_m = min(e.t for e in later)
            centre, radius = min(
                (plan.disk(r.id, e) for e in later if e.t == t_m), key=lambda d: d[1]
            )
            np.testing.assert_array_equal(c.next_check_centre[i, t], centre)
            assert c.next_check_radius[i, t] == radius


def test_one_copy_per_plan_shared_and_read_only():
    path = ROOT / "configs" / "plans" / "thesis_4_5_1_admm.json"
    plan = load_plan(path)
    a, b = BatchedEnv(plan=plan, batch_size=2), BatchedEnv(plan=plan, batch_size=8, cbf=False)
    assert a.compiled is b.compiled is compile_plan(load_plan(path))  # by content
    assert a.core.reference is b.core.reference is a.cbf_filter.compiled.reference
    assert b.cbf_filter is None  # no filter without cbf
    assert a.core.deviation_table.positions is a.compiled.reference
    with pytest.raises(ValueError, match="read-only"):
        a.compiled.reference[0, 0] = 0.0
    with pytest.raises(ValueError, match="read-only"):
        a.compiled.deadline_budget_by_t[0] = 0.0


def test_the_same_plan_object_is_found_without_hashing_it(monkeypatch):
    from secenv.plan import Plan

    plan = load_plan(ROOT / "configs" / "plans" / "thesis_6_6_admm.json")
    first = compile_plan(plan)

    def no_digest(self):
        raise AssertionError("digest computed again")

    monkeypatch.setattr(Plan, "digest", no_digest)
    assert compile_plan(plan) is first
    BatchedEnv(plan=plan, batch_size=2)  # core, filter and certifier: no digest either
