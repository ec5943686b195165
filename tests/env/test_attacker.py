import numpy as np
from gymnasium.utils.env_checker import check_env
from stable_baselines3 import PPO
from stable_baselines3.common.env_checker import check_env as sb3_check_env

from secenv.env.attacker import AttackerEnv, AttackerVecEnv


def test_gymnasium_and_sb3_checkers_accept_the_attacker_view():
    check_env(AttackerEnv())
    sb3_check_env(AttackerEnv(attacker_view=3))


def test_vector_env_autoresets_and_reports_episodes():
    v = AttackerVecEnv(4, seed=1)
    obs = v.reset()
    assert obs.shape == (4, v.observation_space.shape[0])
    rng = np.random.default_rng(0)
    finished = 0
    for _ in range(2 * 20 + 1):
        obs, _, done, infos = v.step(rng.uniform(-1, 1, (4, 3)))
        for d, info in zip(done, infos, strict=True):
            if d:
                finished += 1
                assert info["episode"]["l"] == 20
                assert "terminal_observation" in info and "undetected_intrusion" in info
    assert finished == 8
    assert v.observation_space.contains(obs[0])


def test_ppo_runs_on_the_vector_env():
    model = PPO("MlpPolicy", AttackerVecEnv(4), n_steps=16, batch_size=32, n_epochs=1, verbose=0)
    model.learn(64)
    action, _ = model.predict(AttackerEnv().reset(seed=0)[0])
    assert action.shape == (3,)


def _seeds(seed: int, k: int) -> list[int]:
    return [int(s.generate_state(1)[0]) for s in np.random.SeedSequence(seed).spawn(k)]


def test_robots_policy_drives_the_robots_of_the_attacker_view():
    """``robots=``: the policy sees the current robot observations (across autoresets), its
    actions drive the robots as in the batched env, and all-NaN rows are the defender."""
    from secenv.env.batched import BatchedEnv

    B = 3
    seen = []

    def east(obs):
        assert np.array_equal(obs, v._env.observations()[0])  # the current observations
        seen.append(obs.shape)
        return np.tile([1.0, 0.2], (*obs.shape[:2], 1))

    v = AttackerVecEnv(B, seed=1, robots=east)
    ref = BatchedEnv(batch_size=B)
    v.reset()
    ref.reset(_seeds(1, B))
    rng = np.random.default_rng(0)
    for _ in range(20):  # one whole episode: the views agree step by step
        a = rng.uniform(-1, 1, (B, 3))
        v.step(a)
        out = ref.step(np.tile([1.0, 0.2], (B, ref.n, 1)), a)
        if not out.done.all():  # at the end the vector env has reset its entries
            assert np.allclose(v._env.state.pos, ref.state.pos)
    v.step(rng.uniform(-1, 1, (B, 3)))  # after the autoreset, fresh observations again
    assert len(seen) == 21 and set(seen) == {(B, ref.n, ref.robot_obs_dim)}

    nan = AttackerVecEnv(B, seed=2, robots=lambda o: np.full((*o.shape[:2], 2), np.nan))
    plain = AttackerVecEnv(B, seed=2)
    nan.reset(), plain.reset()
    for _ in range(10):
        a = rng.uniform(-1, 1, (B, 3))
        o1, r1, _, _ = nan.step(a)
        o2, r2, _, _ = plain.step(a)
        assert np.array_equal(o1, o2) and np.array_equal(r1, r2)

    single = AttackerEnv(robots=lambda o: np.tile([1.0, 0.2], (*o.shape[:2], 1)))
    one = BatchedEnv(batch_size=1)
    single.reset(seed=0)
    one.reset([0])
    for _ in range(5):
        single.step(np.array([0.5, -0.5, 1.0]))
        one.step(np.tile([1.0, 0.2], (1, one.n, 1)), np.array([[0.5, -0.5, 1.0]]))
        assert np.allclose(single._env.state.pos, one.state.pos)


def test_robots_policy_errors_are_clear():
    import pytest

    with pytest.raises(ValueError, match="robots must be a policy"):
        AttackerVecEnv(2, robots="learned")

    class Trained:
        name, plan_digest = "robots of another plan", "0" * 64

        def __call__(self, obs):
            return np.zeros((*obs.shape[:2], 2))

    with pytest.raises(ValueError, match="were trained on plan 000000000000, not on this plan"):
        AttackerVecEnv(2, robots=Trained())
    early = AttackerVecEnv(2, robots=lambda o: np.zeros((*o.shape[:2], 2)))
    with pytest.raises(RuntimeError, match=r"call reset\(\) before step"):
        early.step(np.zeros((2, 3)))
    v = AttackerVecEnv(2, robots=lambda o: np.zeros((2, 1)))
    v.reset()
    with pytest.raises(ValueError, match="robot actions must have shape"):
        v.step(np.zeros((2, 3)))
