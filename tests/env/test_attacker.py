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
