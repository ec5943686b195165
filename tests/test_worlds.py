"""Generated worlds: valid, secure (or vulnerable) as promised, the same for the same seed."""

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from secenv.security import audit
from secenv.worlds import departure_probe_world, random_world, vulnerable_world


@pytest.mark.parametrize("seed", range(4))
def test_random_worlds_are_secure_valid_and_seeded(seed):
    plan = random_world(seed, tasks="poisson" if seed % 2 else "scripted")
    assert not plan.check() and audit(plan).secure
    assert any(t.robots >= 2 for t in plan.scenario.teams)
    assert random_world(seed, tasks="poisson" if seed % 2 else "scripted").digest() == plan.digest()
    assert random_world(seed + 100).digest() != plan.digest()


def test_probe_and_vulnerable_worlds():
    probe = departure_probe_world(3)
    assert audit(probe).secure and probe.metadata["generator"]["t_depart"] >= 4
    vul = vulnerable_world(3)
    assert any(w.status == "vulnerable" for w in audit(vul).windows)
    assert vul.scenario.tasks is None
    with pytest.raises(ValueError, match="tasks"):
        random_world(0, tasks="burst")


@settings(max_examples=5, deadline=None)
@given(
    st.integers(0, 10**6),
    st.one_of(st.none(), st.integers(1, 3)),
    st.one_of(st.none(), st.integers(1, 3)),
    st.booleans(),
)
def test_generated_worlds_validate_repeat_and_audit_like_brute_force(seed, teams, per, vul):
    """Any seed and size: the world validates (speed, bounds, obstacles, regions: the plan's
    own check and no planned path in a forbidden region), the same seed gives the same world,
    and the audit's labels agree with a brute-force grid search of attacks: every robot the
    search can attack has a vulnerable window (the audit misses nothing), and on vulnerable
    worlds the search finds the attack the audit reports."""
    from secenv.scenario import Scenario
    from secenv.security import plan_intrusions
    from tests.brute_force import grid_attack

    plan = vulnerable_world(seed) if vul else random_world(seed, teams=teams, robots_per_team=per)
    again = vulnerable_world(seed) if vul else random_world(seed, teams=teams, robots_per_team=per)
    assert again.digest() == plan.digest()
    assert not plan.check() and not plan_intrusions(plan)
    Scenario.from_dict(plan.scenario.to_dict(), source="roundtrip")  # the scenario validates
    if not vul and teams is not None:
        assert len(plan.scenario.teams) == teams
    if not vul and per is not None:
        assert all(t.robots == per for t in plan.scenario.teams)
    report = audit(plan)
    labelled = {w.robot for w in report.vulnerable}
    found = {r for r in plan.robot_ids if grid_attack(plan, r) is not None}
    assert found <= labelled  # brute force finds nothing the audit calls safe
    assert bool(labelled) == vul  # random worlds are secure, vulnerable ones are not
    if vul:
        assert found, "the brute-force search found none of the audit's attacks"
