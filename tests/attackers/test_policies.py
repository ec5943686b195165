"""Scripted attackers through the public env API against the audit."""

import numpy as np
import pytest

from baselines.attackers import BoldAttacker, HonestAttacker, OracleAttacker, RandomAttacker
from secenv.env import BatchedEnv
from secenv.plan import Plan, load_plan
from secenv.scenario import Scenario
from secenv.security import audit
from tests.conftest import ROOT
from tests.test_security import window_plan

PLANS = ROOT / "configs" / "plans"


def episodes(plan, policy, batch, compromised="scenario", seed=0):
    """Run ``batch`` episodes in one BatchedEnv; per entry: reward, undetected, alarmed."""
    env = BatchedEnv(plan=plan, batch_size=batch, compromised=compromised)
    out = env.reset(list(range(seed, seed + batch)))
    reward = np.zeros(batch)
    while True:
        out = env.step(None, policy(out.attacker_obs))
        reward += out.attacker_reward
        if out.done.all():
            break
    undetected = env.core.undetected_intrusion(env.state)
    return reward, undetected, env.state.last_alarm >= 0, env.state.compromised


@pytest.mark.parametrize("name", ["thesis_4_5_1_admm_unsecured.json", "thesis_4_5_1_naive.yaml"])
def test_oracle_wins_exactly_with_the_robots_the_audit_finds_vulnerable(name):
    plan = load_plan(PLANS / name)
    oracle = OracleAttacker(plan)
    vulnerable = {
        plan.robot_ids.index(w.robot) for w in audit(plan).vulnerable if w.attack.realizable
    }
    assert set(oracle.target_windows()) == vulnerable and vulnerable
    for i, rid in enumerate(plan.robot_ids):
        reward, undetected, alarmed, _ = episodes(plan, oracle, 4, compromised=rid)
        if i in vulnerable:
            assert np.all(reward == 1.0) and undetected.all() and not alarmed.any()
        else:  # cautious: stays honest
            assert np.all(reward == 0.0) and not undetected.any() and not alarmed.any()


def test_no_attacker_gets_an_undetected_intrusion_on_the_secured_plan():
    plan = load_plan(PLANS / "thesis_4_5_1_admm.json")
    assert not OracleAttacker(plan).target_windows()
    for policy in (OracleAttacker(plan), BoldAttacker(plan), RandomAttacker(plan, seed=1)):
        reward, undetected, alarmed, comp = episodes(plan, policy, 1000)
        assert not undetected.any()
        assert len(set(comp.tolist())) == len(plan.robots)  # every robot got compromised
        if isinstance(policy, OracleAttacker):
            assert not alarmed.any() and np.all(reward == 0.0)  # cautious: no attack at all
    reward, undetected, alarmed, _ = episodes(plan, BoldAttacker(plan), 50)
    assert alarmed.all() and np.all(reward == -1.0)  # bold raids are caught
    _, undetected, alarmed, _ = episodes(plan, HonestAttacker(plan), 50)
    assert not alarmed.any() and not undetected.any()  # no false alarms


def feasible_window_plan(square, c1, c2, steps):
    """:func:`window_plan` with the verifier waiting at ``c2`` all along (a plan robots can run)."""
    base = window_plan(square, c1, 0.5, c2, 0.5, steps)
    d = base.scenario.to_dict()
    d["teams"][1] = {"start": list(c2), "goal": list(c2), "robots": 1}
    traj = base.trajectories.copy()
    traj[1] = c2
    plan = Plan(Scenario.from_dict(d), traj, base.robots)
    return plan if plan.check() == [] else None


def test_oracle_agrees_with_the_audit_on_random_free_space_windows():
    rng = np.random.default_rng(11)
    tried = wins = 0
    for _ in range(50):
        c1, c2 = rng.uniform(-2.5, 2.5, 2), rng.uniform(-2.5, 2.5, 2)
        centre = rng.uniform(-3, 3, 2)
        square = centre + 0.6 * np.array([[-1, -1], [1, -1], [1, 1], [-1, 1]])
        try:
            plan = feasible_window_plan(square, c1, c2, int(rng.integers(4, 14)))
        except ValueError:
            continue
        if plan is None:
            continue
        mine = [w for w in audit(plan).windows if w.robot == "robot_1_1"]
        if any(w.status == "marginal" for w in mine):
            continue  # an attack exists only with a turn between two steps
        tried += 1
        expect = any(w.vulnerable and w.attack.realizable for w in mine)
        reward, undetected, _, _ = episodes(plan, OracleAttacker(plan), 1, compromised="robot_1_1")
        assert bool(undetected[0]) == expect, [(w.status, w.margin) for w in mine]
        assert reward[0] == (1.0 if expect else 0.0)
        wins += int(undetected[0])
    assert tried >= 25 and 0 < wins < tried, (tried, wins)
