"""The robots' own view: homogeneous agents, the attacker played by a policy of the registry,
the trainer's actions replacing the defender's, and SuperSuit's vector conversion."""

import numpy as np
import pytest
from pettingzoo.test import parallel_api_test

import secenv
from secenv.env.parallel import ATTACKER


def test_robots_view_passes_the_parallel_api_test_with_one_group():
    env = secenv.robots_env(plan="thesis_6_6_admm", attacker="random")
    parallel_api_test(env, num_cycles=25)
    assert ATTACKER not in env.possible_agents and len(env.possible_agents) == 5
    first = env.possible_agents[0]
    assert all(
        env.observation_space(a) == env.observation_space(first) for a in env.possible_agents
    )
    assert all(env.action_space(a) == env.action_space(first) for a in env.possible_agents)
    assert env.state().shape == env.state_space.shape


def _episode(env, seed, actions):
    env.reset(seed=seed)
    intrusions = alarms = 0
    while env.agents:
        env.step(actions(env))
        intrusions += env.attacker_info()["intrusions"]
        alarms += env.attacker_info()["alarms"]
    return intrusions, alarms


def test_the_attacker_policy_drives_and_the_trainer_replaces_the_defender():
    # the oracle finds the unsecured plan's vulnerable window; with the defender driving the
    # robots (no actions), its intrusions come undetected, as in the full env
    env = secenv.robots_env(plan="thesis_4_5_1_admm_unsecured", attacker="oracle")
    runs = [_episode(env, s, lambda e: {}) for s in range(6)]
    assert any(i > 0 and a == 0 for i, a in runs)
    # the honest attacker never intrudes; the trainer's actions, not the defender's, move the
    # robots (held still, they are where the defender's robots are not)
    calm = secenv.robots_env(plan="thesis_4_5_1_admm_unsecured", attacker="honest")
    assert _episode(calm, 0, lambda e: {}) == (0, 0)
    calm.reset(seed=0)
    calm.step({})
    led = calm.state().copy()
    calm.reset(seed=0)
    calm.step({a: np.zeros(2, np.float32) for a in calm.agents})
    assert not np.allclose(calm.state(), led)
    # a policy callable works as well as a name; the attacker's own action is refused
    seen = []
    policy = secenv.robots_env(
        plan="thesis_6_6_admm", attacker=lambda o: seen.append(o.shape) or np.zeros((1, 3))
    )
    policy.reset(seed=0)
    policy.step({})
    assert seen and seen[0][0] == 1
    with pytest.raises(ValueError, match="played by the env's attacker policy"):
        policy.step({ATTACKER: np.zeros(3)})
    with pytest.raises(ValueError, match="registered name or a policy"):
        secenv.robots_env(plan="thesis_6_6_admm", attacker=3)


def test_supersuit_turns_the_robots_into_one_vector_env():
    ss = pytest.importorskip("supersuit")
    vec = ss.pettingzoo_env_to_vec_env_v1(secenv.robots_env(plan="thesis_6_6_admm"))
    assert vec.num_envs == 5
    obs, _ = vec.reset(seed=0)
    obs, rew, *_ = vec.step(np.zeros((5, 2), np.float32))
    assert obs.shape == (5, vec.observation_space.shape[0]) and rew.shape == (5,)
