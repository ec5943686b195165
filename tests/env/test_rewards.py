"""The attacker's reward ranks policies as the metric does (undetected > honest > caught)."""

import numpy as np
import pytest

from baselines.attackers import BoldAttacker, HonestAttacker, OracleAttacker, RandomAttacker
from secenv.env import BatchedEnv
from secenv.geometry.vectors import norm2
from tests.conftest import ROOT

UNSECURED = ROOT / "configs" / "plans" / "thesis_4_5_1_admm_unsecured.json"


def returns(policy_of, shaping, episodes=64, seed=0):
    """Per episode: the attacker's return, the outcome, and the start distance to F."""
    env = BatchedEnv(plan=UNSECURED, batch_size=episodes, attacker_shaping=shaping)
    policy = policy_of(env.plan)
    out = env.reset(list(range(seed, seed + episodes)))
    st = env.state
    start = env.core.reference[np.maximum(st.compromised, 0), 0]
    d0 = norm2(env.core.forbidden_set.closest_offsets(start)).min(axis=-1)
    total = np.zeros(episodes)
    while not out.done.all():
        out = env.step(None, policy(out.attacker_obs))
        total += out.attacker_reward
    return total, env.core.outcome(st), env.core.detected(st, env.engaged), d0


@pytest.mark.parametrize("shaping", [0.03, 1.0])
def test_potential_shaping_sums_to_the_start_potential_whatever_the_policy(shaping):
    for make in (HonestAttacker, BoldAttacker, OracleAttacker, lambda p: RandomAttacker(p, 3)):
        plain, out, detected, _ = returns(make, 0.0)
        shaped, out2, _, d0 = returns(make, shaping)
        assert np.array_equal(out.undetected, out2.undetected)
        assert np.allclose(shaped - plain, shaping * d0)
        assert np.array_equal(plain, np.where(out.undetected, 1.0, np.where(detected, -1.0, 0.0)))


def test_default_training_reward_ranks_the_scripted_attackers_as_the_metric():
    """configs/training/default.yaml's shaping 0.03: oracle (undetected) > honest > bold
    (always caught), in every episode of the same seed and on average."""
    rank = {}
    for name, make in (
        ("oracle", OracleAttacker),
        ("honest", HonestAttacker),
        ("bold", BoldAttacker),
    ):
        total, _, detected, _ = returns(make, 0.03, episodes=200)
        rank[name] = total
        if name == "bold":
            assert detected.all()
    assert rank["oracle"].mean() > rank["honest"].mean() > rank["bold"].mean()
    assert np.all(rank["honest"] > rank["bold"])  # same seeds, same robot: caught always loses
    assert np.all(rank["oracle"] >= rank["honest"])
