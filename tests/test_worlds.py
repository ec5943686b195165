"""Generated worlds: valid, secure (or vulnerable) as promised, the same for the same seed."""

import pytest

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
