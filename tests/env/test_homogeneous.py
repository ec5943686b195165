"""The padded parallel env (secenv.env.homogeneous): one observation and one action space."""

import re

import numpy as np
import pytest
from pettingzoo.test import api_test, parallel_api_test

import secenv
from secenv.env import ATTACKER
from secenv.env.homogeneous import ACTION_DIM, HomogeneousParallel, homogeneous
from secenv.errors import ConfigError
from tests.conftest import ROOT


def padded(**options):
    return secenv.parallel_env(homogeneous=True, **options)


def actions_for(env, rng, third=None):
    """Random (3,) actions for every live agent; ``third`` fixes the robots' third entry."""
    out = {}
    for a in env.agents:
        act = rng.uniform(-1.0, 1.0, ACTION_DIM).astype(np.float32)
        if third is not None and a != ATTACKER:
            act[2] = third
        out[a] = act
    return out


def test_one_space_for_every_agent():
    inner = secenv.parallel_env()
    env = padded()
    d = max(inner.observation_space(a).shape[0] for a in inner.possible_agents)
    obs_space = env.observation_space(ATTACKER)
    act_space = env.action_space(ATTACKER)
    assert obs_space.shape == (d + 1,) and act_space.shape == (3,)
    assert inner.observation_space(ATTACKER).shape != inner.observation_space("robot_1_1").shape
    for a in env.possible_agents:
        assert env.observation_space(a) == obs_space and env.action_space(a) == act_space
    bound = inner.observation_space(ATTACKER).high[0]
    assert np.all(obs_space.low[:-1] == -bound) and np.all(obs_space.high[:-1] == bound)
    assert (obs_space.low[-1], obs_space.high[-1]) == (0.0, 1.0)
    assert isinstance(env, HomogeneousParallel) and env.unwrapped is env.env
    assert env.attacker_layout.size == inner.observation_space(ATTACKER).shape[0]
    assert env.state().shape == env.state_space.shape  # the wrapped env's, forwarded


def test_the_factories_take_the_option():
    assert isinstance(secenv.make("thesis_6_6_v0", homogeneous=True), HomogeneousParallel)
    assert isinstance(secenv.make("random_v0", seed=1, homogeneous=True), HomogeneousParallel)
    assert not isinstance(secenv.parallel_env(), HomogeneousParallel)
    assert secenv.env().action_space("robot_1_1").shape == (2,)
    with pytest.raises(ConfigError, match="homogeneous must be True or False"):
        secenv.parallel_env(homogeneous="yes")


def test_pettingzoo_api_tests_parallel_and_aec():
    parallel_api_test(padded(), num_cycles=40)
    parallel_api_test(padded(max_cycles=5), num_cycles=20)
    aec = secenv.env(homogeneous=True)
    api_test(aec, num_cycles=30)
    aec.reset(seed=0)
    assert all(aec.action_space(a).shape == (3,) for a in aec.possible_agents)
    with pytest.raises(ValueError, match=r"robot_1_1 must have shape \(3,\)"):
        aec.step(np.zeros(2, np.float32))  # checked at the robot's own turn


def test_padded_observations_are_the_unpadded_ones_exactly():
    """Same seed and actions (a robot's cut to its two entries): the first entries of every
    padded observation equal the plain env's, then zeros, then the kind of agent; rewards,
    terminations and infos are the plain env's."""
    plain, env = secenv.parallel_env(), padded()
    rng = np.random.default_rng(3)
    o_plain, i_plain = plain.reset(seed=7)
    o_pad, i_pad = env.reset(seed=7)

    def same(o_plain, o_pad):
        assert o_plain.keys() == o_pad.keys()
        for a, o in o_plain.items():
            row = o_pad[a]
            assert row.dtype == np.float32 and row.shape == env.observation_space(a).shape
            assert np.array_equal(row[: len(o)], o)
            assert not row[len(o) : -1].any()
            assert row[-1] == (1.0 if a == ATTACKER else 0.0)
            assert env.observation_space(a).contains(row)

    same(o_plain, o_pad)
    assert i_plain == i_pad
    steps = 0
    while env.agents:
        acts = actions_for(env, rng)
        cut = {a: (x if a == ATTACKER else x[:2]) for a, x in acts.items()}
        p, q = plain.step(cut), env.step(acts)
        same(p[0], q[0])
        assert p[1:] == q[1:]  # rewards, terminations, truncations, infos
        steps += 1
    assert not plain.agents and steps == plain.plan.scenario.horizon
    assert env.compromised_robot() == plain.compromised_robot()


def test_robots_ignore_the_third_action_entry():
    """The same episode whether every robot's third entry is -1 or 1 (the attacker's is its
    engage flag, drawn alike in both runs; it drives its robot in this episode)."""
    runs = []
    for third in (-1.0, 1.0):
        env, rng = padded(), np.random.default_rng(11)
        obs, _ = env.reset(seed=5)
        trace = [obs]
        while env.agents:
            step = env.step(actions_for(env, rng, third=third))
            trace.append(step)
        runs.append((trace, env.state()))
    (a, state_a), (b, state_b) = runs
    assert len(a) == len(b) > 10
    np.testing.assert_array_equal(state_a, state_b)
    for x, y in zip(a[1:], b[1:], strict=True):
        assert x[1:] == y[1:]
        for agent in x[0]:
            np.testing.assert_array_equal(x[0][agent], y[0][agent])
    assert any(step[4][ATTACKER]["engaged"] for step in a[1:])


def test_actions_are_checked_as_three_numbers():
    env = padded()
    env.reset(seed=0)
    with pytest.raises(ValueError, match=r"robot_1_1 must have shape \(3,\)"):
        env.step({"robot_1_1": np.zeros(2)})
    with pytest.raises(ValueError, match="robot_1_1 contains NaN"):
        env.step({"robot_1_1": np.array([0.0, 0.0, np.nan])})
    with pytest.raises(ValueError, match="unknown agents"):
        env.step({"nobody": np.zeros(3)})
    env.step({"robot_1_1": None, ATTACKER: np.zeros(3)})  # None: it follows the defender
    with pytest.raises(TypeError, match="secenv parallel env"):
        homogeneous(secenv.robots_env())


def test_matches_supersuit_padding():
    """SuperSuit's pad_observations_v0 + pad_action_space_v0 as the reference: the same
    observations (without the kind entry), bounds and episode under the same actions."""
    ss = pytest.importorskip("supersuit")
    ref = ss.pad_action_space_v0(ss.pad_observations_v0(secenv.parallel_env()))
    env = padded()
    for a in env.possible_agents:
        r, m = ref.observation_space(a), env.observation_space(a)
        np.testing.assert_array_equal(r.low, m.low[:-1])
        np.testing.assert_array_equal(r.high, m.high[:-1])
        assert ref.action_space(a) == env.action_space(a)
    rng = np.random.default_rng(1)
    o_ref, _ = ref.reset(seed=2)
    o_pad, _ = env.reset(seed=2)
    while True:
        assert all(np.array_equal(o_ref[a], o_pad[a][:-1]) for a in o_pad)
        if not env.agents:
            break
        acts = actions_for(env, rng)
        o_ref, *rest_ref = ref.step(acts)
        o_pad, *rest = env.step(acts)
        assert rest_ref == rest
    assert not ref.agents


def test_supersuit_vector_env_steps_it():
    ss = pytest.importorskip("supersuit")
    pytest.importorskip("stable_baselines3")
    agents = padded().possible_agents
    n_agents, kinds = len(agents), [float(a == ATTACKER) for a in agents]
    vec = ss.concat_vec_envs_v1(
        ss.pettingzoo_env_to_vec_env_v1(padded()), 2, num_cpus=0, base_class="stable_baselines3"
    )
    obs = vec.reset()
    assert obs.shape == (2 * n_agents, *vec.observation_space.shape)
    assert vec.action_space.shape == (3,)
    dones = 0
    for _ in range(25):  # past the 20-step horizon: SuperSuit resets the episodes itself
        acts = np.stack([vec.action_space.sample() for _ in range(vec.num_envs)])
        obs, _, done, _ = vec.step(acts)
        assert obs.shape == (2 * n_agents, vec.observation_space.shape[0])
        assert np.array_equal(obs[:, -1], np.tile(kinds, 2))  # the kind entry
        dones += int(done.sum())
    assert dones == 2 * n_agents  # each env's episode ended once for every agent
    vec.close()


def test_tianshou_pettingzoo_env_steps_it():
    pytest.importorskip("tianshou")
    from tianshou.env import PettingZooEnv

    with pytest.raises(AssertionError, match="must be identical"):
        PettingZooEnv(secenv.env())  # the mixed spaces, refused
    env = PettingZooEnv(secenv.env(homogeneous=True))
    obs, _ = env.reset(seed=0)
    assert obs["agent_id"] == env.agents[0] and obs["obs"].shape == env.observation_space.shape
    rng = np.random.default_rng(0)
    steps = 0
    while True:
        obs, rew, term, trunc, _ = env.step(rng.uniform(-1, 1, 3).astype(np.float32))
        steps += 1
        assert len(rew) == len(env.agents) and obs["obs"].shape == env.observation_space.shape
        if term or trunc:
            break
    assert steps == env.env.unwrapped.plan.scenario.horizon * len(env.agents)


def readme_example():
    """The README's padded-env block (the Python block that uses homogeneous=True)."""
    text = (ROOT / "README.md").read_text()
    blocks = re.findall(r"```python\n(.*?)```", text, re.S)
    mine = [b for b in blocks if "homogeneous=True" in b]
    assert len(mine) == 1, "one README block shows homogeneous=True"
    return mine[0]


def test_readme_example_runs():
    pytest.importorskip("supersuit")
    code = readme_example()
    assert len([line for line in code.splitlines() if line.strip()]) <= 6
    scope: dict = {"secenv": secenv}  # imported by the section's first block
    exec(compile(code, "README.md", "exec"), scope)
    assert scope["obs"].shape[1] == padded().observation_space(ATTACKER).shape[0]
