"""The one admissibility rule of a deviation (:meth:`secenv.runtime.DeviationRules.problems`)
and its tables, built once per plan in the compiled plan and read by every client."""

import itertools

import pytest

from secenv.env import BatchedEnv
from secenv.plan import load_plan
from secenv.runtime import Deviation, DeviationTable, certify, deviation_rules
from secenv.sim.compiled import compile_plan
from tests.conftest import ROOT

PLANS = ["thesis_6_6_admm_unsecured", "thesis_5_7_flow"]


@pytest.fixture(scope="module", params=PLANS)
def plan(request):
    return load_plan(ROOT / f"configs/plans/{request.param}.json")


def test_the_tables_are_built_once_in_the_compiled_plan(plan):
    env = BatchedEnv(plan=plan, defender="track")
    core, rules = env.core, compile_plan(plan).deviation
    assert core.compiled.deviation is rules
    assert core.verifies is rules.owes
    table = core.deviation_table
    assert table.rules is rules and table.owes is rules.owes and table.together is rules.together
    assert rules.reference is core.compiled.reference is table.positions
    assert not rules.owes.flags.writeable and not rules.together.flags.writeable


def test_the_rule_is_the_monitors_read_from_the_plan_directly(plan):
    """Admissible iff the verifier is another robot of the team, 0 <= t_d < t_r <= T, and the
    robot observes nobody's planned event strictly in between (an independent reading of the
    events)."""
    rules = deviation_rules(plan)
    ids, T = plan.robot_ids, plan.scenario.horizon
    observes = {
        rid: {e.t for r in plan.robots for e in r.events if e.verifier == rid} for rid in ids
    }
    team = {r.id: r.team for r in plan.robots}
    for i, v in itertools.product(range(len(ids)), repeat=2):
        for t_d, t_r in itertools.product(range(-1, T + 1), range(0, T + 2)):
            expect = (
                i != v
                and team[ids[i]] == team[ids[v]]
                and 0 <= t_d < t_r <= T
                and not any(t_d < t < t_r for t in observes[ids[i]])
            )
            assert (not rules.problems(i, v, t_d, t_r)) == expect, (ids[i], ids[v], t_d, t_r)


def test_the_fast_table_and_the_certifier_grant_only_admissible_deviations(plan):
    table, rules = DeviationTable(plan), deviation_rules(plan)
    ids, T = plan.robot_ids, plan.scenario.horizon
    for i, v in itertools.product(range(len(ids)), repeat=2):
        for t_d in range(0, T, 3):
            for t_r in table.regroups(i, v, t_d, tries=2):
                assert not rules.problems(i, v, t_d, t_r)
                assert table.certified(i, v, t_d, t_r)
    bad = certify(plan, [Deviation(ids[0], 3, 3, ids[0])])
    assert bad.problems == [
        f"{Deviation(ids[0], 3, 3, ids[0])}: {p}" for p in rules.problems(0, 0, 3, 3)
    ]
