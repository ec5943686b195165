"""Versioned environment ids: every id runs without extra files, the generated family honours
its size options and its seed, and the attacker view is a proper Gymnasium registration."""

import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import secenv
from secenv.plan import shipped_plans
from secenv.scenario import SCENARIO_DIR


def test_every_id_runs_and_the_list_is_what_is_shipped():
    ids = secenv.env_ids()
    assert {f"secenv/{p}-v0" for p in shipped_plans()} <= set(ids)
    assert {"secenv/thesis_4_5_1-v0", "secenv/thesis_6_6-v0", "secenv/random-v0"} <= set(ids)
    # every shipped scenario has an id now: the Sec. 3.4 and 4.5 worlds got plans (issue 21)
    names = [p.stem for p in SCENARIO_DIR.glob("*.yaml")]
    assert len(names) == 6 and {f"secenv/{n}-v0" for n in names} <= set(ids)
    assert "secenv/thesis_3_4_free-v0" in ids and "secenv/thesis_4_5-v0" in ids
    for env_id in ids:
        env = secenv.make(env_id)
        obs, _ = env.reset(seed=2)
        for _ in range(3):
            obs, *_ = env.step({a: env.action_space(a).sample() for a in env.agents})
        assert set(obs) == set(env.agents)
    # a scenario id runs its secured shipped plan
    assert secenv.make("secenv/thesis_6_6-v0").unwrapped.plan.digest() == (
        secenv.load_plan("thesis_6_6_admm").digest()
    )


def test_random_family_sizes_and_seeds():
    a = secenv.make("secenv/random-v0", seed=5, teams=3, robots_per_team=2)
    plan = a.unwrapped.plan
    assert [sum(r.team == k for r in plan.robots) for k in (1, 2, 3)] == [2, 2, 2]
    assert len(a.possible_agents) == 7  # six robots and the attacker
    same = secenv.make("secenv/random-v0", seed=5, teams=3, robots_per_team=2).unwrapped.plan
    other = secenv.make("secenv/random-v0", seed=6, teams=3, robots_per_team=2).unwrapped.plan
    assert same.digest() == plan.digest() != other.digest()
    assert secenv.audit(plan).secure
    b = secenv.make("secenv/random-v0", seed=5, teams=1, robots_per_team=4, max_cycles=3)
    b.reset(seed=0)
    for _ in range(3):
        *_, trunc, _ = b.step({x: b.action_space(x).sample() for x in b.agents})
    assert all(trunc.values())  # an env option passes through


def test_random_family_knobs_and_vulnerable_worlds():
    knobs = {"size": 12.0, "horizon": 14, "forbidden": 2, "cameras": False, "meet": 0.0}
    env = secenv.make("secenv/random-v0", seed=2, teams=2, **knobs)
    sc = env.unwrapped.plan.scenario
    assert sc.horizon == 14 and sc.bounds[1][0] == 12.0 and not sc.cameras and not sc.schedule
    assert env.unwrapped.plan.metadata["generator"]["knobs"] == {
        "size": 12.0,
        "horizon": 14,
        "forbidden": 2,
        "cameras": False,
        "meet": 0.0,
    }
    vul = secenv.make("secenv/random-v0", seed=3, vulnerable=True).unwrapped.plan
    assert not secenv.audit(vul).secure
    assert vul.digest() == secenv.worlds.vulnerable_world(3).digest()
    with pytest.raises(ValueError, match="vulnerable must be True or False"):
        secenv.make("secenv/random-v0", vulnerable="yes")


@pytest.mark.parametrize(
    ("env_id", "options", "match"),
    [
        ("secenv/nope-v0", {}, "unknown environment id 'secenv/nope-v0'"),
        ("secenv/random-v0", {"teams": 0}, "teams must be an integer from 1 to 8"),
        ("secenv/random-v0", {"robots_per_team": 2.5}, "robots_per_team must be an integer"),
        ("secenv/random-v0", {"seed": -1}, "seed must be a non-negative integer"),
        ("secenv/thesis_4_5_1-v0", {"teams": 2}, "teams"),  # a world option on a fixed world
    ],
)
def test_bad_ids_and_options_are_named(env_id, options, match):
    with pytest.raises((ValueError, TypeError), match=match):
        secenv.make(env_id, **options)


def test_attacker_view_is_registered_with_gymnasium():
    env = gym.make("secenv/attacker-v0")
    assert env.spec is not None and env.spec.id == "secenv/attacker-v0"
    obs, _ = env.reset(seed=0)
    assert env.observation_space.contains(obs)
    gen = gym.make("secenv/attacker-v0", world="secenv/random-v0", seed=4, teams=2)
    obs, _ = gen.reset(seed=1)
    obs, reward, *_ = gen.step(np.zeros(3, dtype=np.float32))
    assert np.isfinite(reward)
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # no warning at all, the missing spec's included
        check_env(gen.unwrapped)
