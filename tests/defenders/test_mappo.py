"""MAPPO robots (TorchRL): training runs, the policy drives the batched rollout exactly as the
PettingZoo robots' view does, and saved robots load to the same actions."""

import numpy as np
import pytest

pytest.importorskip("torchrl")

from baselines.defenders.mappo import MappoConfig, load_mappo, train_mappo
from secenv.env.batched import resolve
from secenv.errors import ConfigError

PLAN = "thesis_6_6_admm"


@pytest.fixture(scope="module")
def trained():
    cfg = MappoConfig(iterations=2, frames=40, minibatch=20, epochs=1, seed=3)
    return train_mappo(PLAN, cfg)


def test_training_reports_each_iteration(trained):
    robots, history = trained
    assert [h["iteration"] for h in history] == [0, 1]
    assert all(np.isfinite(h["reward"]) and h["loss_critic"] >= 0 for h in history)
    assert robots.name == "MAPPO seed 3"


def test_rollout_with_robots_matches_the_pettingzoo_view(trained):
    """``run_batch(robots=...)`` against the robots' own PettingZoo view, stepped by hand with
    the same policy: the same tasks served, alarms and intrusions, episode by episode."""
    import secenv
    from secenv.evaluate.rollout import run_batch

    robots, _ = trained
    plan = resolve(None, PLAN)
    seeds = [11, 12, 13]
    runs = run_batch(plan, lambda o: np.zeros((len(o), 3)), seeds, robots=robots)
    env = secenv.robots_env(plan=plan, attacker="honest")
    for k, seed in enumerate(seeds):
        obs, _ = env.reset(seed=seed)
        served = alarmed = 0
        while env.agents:
            agents = list(obs)
            act = robots(np.stack([obs[a] for a in agents])[None])[0]
            obs, _, _, _, infos = env.step(dict(zip(agents, act, strict=True)))
            served += sum(i["tasks_served"] for i in infos.values())
            alarmed += env.attacker_info()["alarms"]
        assert served == runs.served[k]
        assert (alarmed > 0) == (runs.first_alarm[k] >= 0)


def test_trained_robots_refuse_other_plans_and_shapes(trained):
    from secenv.evaluate.rollout import run_batch

    robots, _ = trained
    other = resolve(None, "thesis_6_6_admm_unsecured")  # the same robots and observation size
    with pytest.raises(ValueError, match="were trained on plan"):
        run_batch(other, lambda o: np.zeros((len(o), 3)), [0], robots=robots)
    with pytest.raises(ValueError, match=r"trained for 5 robots with \d+-dimensional"):
        robots(np.zeros((2, 3, 8), dtype=np.float32))


def test_saved_robots_load_to_the_same_actions(trained, tmp_path):
    robots, _ = trained
    plan = resolve(None, PLAN)
    path = robots.save(tmp_path / "robots.pt")
    again = load_mappo(path, plan)
    obs = np.random.default_rng(0).normal(size=(4, *robots.shape))
    assert np.array_equal(robots(obs.astype(np.float32)), again(obs.astype(np.float32)))
    assert again.name == robots.name and again.digest() == robots.digest()
    with pytest.raises(ValueError, match="was trained on plan"):
        load_mappo(path, resolve(None, "thesis_4_5_1_admm"))
    with pytest.raises(ValueError, match=r"not ending in \.json"):
        robots.save(tmp_path / "robots.json")


def test_config_errors_name_the_setting():
    with pytest.raises(ConfigError, match="minibatch"):
        MappoConfig(frames=10, minibatch=20)
    with pytest.raises(ConfigError, match="iterations"):
        MappoConfig(iterations=0)


def test_training_is_reproducible_from_its_seed():
    """Past the first episode too: the env's unseeded resets follow its seeded first one."""
    cfg = MappoConfig(iterations=1, frames=60, minibatch=60, epochs=1, seed=5)
    (a, ha), (b, hb) = train_mappo(PLAN, cfg), train_mappo(PLAN, cfg)
    assert ha == hb and a.digest() == b.digest()
