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


def _greedy_robots(env):
    """A white-box robots policy: every robot at full speed at the nearest forbidden region's
    centroid (what a policy trained to intrude, or a broken one, would do)."""
    centres = np.array([np.mean(r.vertices, axis=0) for r in env.scenario.forbidden])

    def policy(obs):
        pos = env.state.pos  # (B, N, 2)
        d = centres[None, None] - pos[:, :, None]  # (B, N, R, 2)
        near = d[
            np.arange(pos.shape[0])[:, None],
            np.arange(pos.shape[1]),
            np.argmin(np.linalg.norm(d, axis=-1), axis=-1),
        ]
        return near / np.maximum(np.linalg.norm(near, axis=-1, keepdims=True), 1e-9)

    return policy


@pytest.mark.parametrize("plan", ["thesis_6_6_admm", "thesis_4_5_1_admm", "random:4"])
def test_the_cbf_filter_keeps_any_robots_policy_out_of_forbidden_regions(plan):
    """Security whatever the trainer's policy does: robots driven straight at the forbidden
    regions by their own (honest) policy never enter one on secured plans. An alarm comes only
    where the filter's documented fallback ran (an obstacle between a robot and a deadline it
    could no longer meet around it: the robot or its verifier), a false alarm, never an
    intrusion. Mutation: with the filter off the same policy enters a region."""

    from secenv.env.batched import BatchedEnv
    from secenv.worlds import random_world

    p = random_world(int(plan[7:])) if plan.startswith("random:") else plan
    for cbf in (True, False):
        env = BatchedEnv(plan=p, batch_size=16, compromised=None, cbf=cbf)
        out = env.reset(list(range(16)))
        greedy = _greedy_robots(env)
        fell_back = np.zeros((16, env.n), dtype=bool)
        unexplained = []
        while not out.done.all():
            out = env.step(greedy(out.robot_obs), None)
            fell_back |= out.cbf_infeasible  # this step's command led to this step's checks
            for a in out.alarms:
                who = [env.robot_ids.index(r) for r in (a.robot, a.verifier) if r in env.robot_ids]
                if not fell_back[a.batch, who].any():
                    unexplained.append(a)
        entered = bool((env.state.first_intrusion >= 0).any())
        if cbf:
            assert not entered and not unexplained
        else:
            assert entered  # the safeguard is what keeps them out
