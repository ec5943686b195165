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
    assert {f"{p}_v0" for p in shipped_plans()} <= set(ids)
    assert {"thesis_4_5_1_v0", "thesis_6_6_v0", "random_v0"} <= set(ids)
    # every shipped scenario has an id now: the Sec. 3.4 and 4.5 worlds got plans (issue 21)
    names = [p.stem for p in SCENARIO_DIR.glob("*.yaml")]
    assert len(names) == 6 and {f"{n}_v0" for n in names} <= set(ids)
    assert "thesis_3_4_free_v0" in ids and "thesis_4_5_v0" in ids
    for env_id in ids:
        env = secenv.make(env_id)
        obs, _ = env.reset(seed=2)
        for _ in range(3):
            obs, *_ = env.step({a: env.action_space(a).sample() for a in env.agents})
        assert set(obs) == set(env.agents)
    # a scenario id runs its secured shipped plan
    assert secenv.make("thesis_6_6_v0").unwrapped.plan.digest() == (
        secenv.load_plan("thesis_6_6_admm").digest()
    )


def test_random_family_sizes_and_seeds():
    a = secenv.make("random_v0", seed=5, teams=3, robots_per_team=2)
    plan = a.unwrapped.plan
    assert [sum(r.team == k for r in plan.robots) for k in (1, 2, 3)] == [2, 2, 2]
    assert len(a.possible_agents) == 7  # six robots and the attacker
    same = secenv.make("random_v0", seed=5, teams=3, robots_per_team=2).unwrapped.plan
    other = secenv.make("random_v0", seed=6, teams=3, robots_per_team=2).unwrapped.plan
    assert same.digest() == plan.digest() != other.digest()
    assert secenv.audit(plan).secure
    b = secenv.make("random_v0", seed=5, teams=1, robots_per_team=4, max_cycles=3)
    b.reset(seed=0)
    for _ in range(3):
        *_, trunc, _ = b.step({x: b.action_space(x).sample() for x in b.agents})
    assert all(trunc.values())  # an env option passes through


def test_random_family_knobs_and_vulnerable_worlds():
    knobs = {"size": 12.0, "horizon": 14, "forbidden": 2, "cameras": False, "meet": 0.0}
    env = secenv.make("random_v0", seed=2, teams=2, **knobs)
    sc = env.unwrapped.plan.scenario
    assert sc.horizon == 14 and sc.bounds[1][0] == 12.0 and not sc.cameras and not sc.schedule
    assert env.unwrapped.plan.metadata["generator"]["knobs"] == {
        "size": 12.0,
        "horizon": 14,
        "forbidden": 2,
        "cameras": False,
        "meet": 0.0,
    }
    vul = secenv.make("random_v0", seed=3, vulnerable=True).unwrapped.plan
    assert not secenv.audit(vul).secure
    assert vul.digest() == secenv.worlds.vulnerable_world(3).digest()
    with pytest.raises(ValueError, match="vulnerable must be True or False"):
        secenv.make("random_v0", vulnerable="yes")


@pytest.mark.parametrize(
    ("env_id", "options", "match"),
    [
        ("nope_v0", {}, "unknown environment id 'nope_v0'"),
        ("random_v0", {"teams": 0}, "teams must be an integer from 1 to 8"),
        ("random_v0", {"robots_per_team": 2.5}, "robots_per_team must be an integer"),
        ("random_v0", {"seed": -1}, "seed must be a non-negative integer"),
        ("thesis_4_5_1_v0", {"teams": 2}, "teams"),  # a world option on a fixed world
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
    gen = gym.make("secenv/attacker-v0", world="random_v0", seed=4, teams=2)
    obs, _ = gen.reset(seed=1)
    obs, reward, *_ = gen.step(np.zeros(3, dtype=np.float32))
    assert np.isfinite(reward)
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # no warning at all, the missing spec's included
        check_env(gen.unwrapped)


#: Gymnasium's id form, ``namespace/name-vN`` (gymnasium.envs.registration.ENV_ID_RE)
GYM_FORM = r"[\w:.-]+/[\w:.-]+-v\d+"


def test_gymnasium_ids_are_registered_and_world_ids_cannot_pass_for_them():
    """Issue 34: the 17 world ids looked like Gymnasium ids but only the attacker view is a
    Gymnasium env; now every Gymnasium id is registered and the world ids have PettingZoo's
    form, which Gymnasium's registry does not hold."""
    import re

    worlds, gyms = secenv.env_ids(), secenv.env_ids("gymnasium")
    assert gyms == ["secenv/attacker-v0"] and set(secenv.env_ids(None)) == {*worlds, *gyms}
    assert len(worlds) == 17
    for env_id in gyms:
        assert env_id in gym.registry and re.fullmatch(GYM_FORM, env_id)
    for env_id in worlds:
        assert env_id not in gym.registry and not re.fullmatch(GYM_FORM, env_id), env_id
        assert re.fullmatch(r"\w+_v\d+", env_id)  # PettingZoo's pistonball_v6 form
    kinds = {e.id: e.kind for e in secenv.env.ids.env_specs()}
    assert kinds == dict.fromkeys(worlds, "pettingzoo") | {"secenv/attacker-v0": "gymnasium"}
    with pytest.raises(ValueError, match=r"is a Gymnasium env: gymnasium\.make"):
        secenv.make("secenv/attacker-v0")
    with pytest.raises(ValueError, match="kind must be one of"):
        secenv.env_ids("gym")


def test_old_world_ids_still_make_their_env_with_a_note():
    with pytest.warns(
        FutureWarning,
        match=r"'secenv/thesis_6_6-v0' is the old name of .*"
        r"'thesis_6_6_v0'",
    ):
        old = secenv.make("secenv/thesis_6_6-v0")
    assert old.plan.digest() == secenv.make("thesis_6_6_v0").plan.digest()
    with pytest.warns(FutureWarning, match="old name"):
        gen = gym.make("secenv/attacker-v0", world="secenv/random-v0", seed=4)
    assert gen.unwrapped.plan.digest() == secenv.worlds.random_world(4).digest()
    with pytest.raises(ValueError, match="unknown environment id 'secenv/nope-v0'"):
        secenv.make("secenv/nope-v0")


def test_gym_make_takes_a_plan_or_scenario_of_ones_own(tmp_path):
    """``gym.make("secenv/attacker-v0", plan=PATH)`` was a raw TypeError (multiple values)."""
    plan = secenv.load_plan("thesis_4_5_1_naive")
    path = plan.save(tmp_path / "my_plan.json")
    for given in (str(path), path, plan, "thesis_4_5_1_naive"):
        env = gym.make("secenv/attacker-v0", plan=given)
        assert env.unwrapped.plan.digest() == plan.digest(), given
        obs, _ = env.reset(seed=0)
        assert env.observation_space.contains(obs)
        *_, info = env.step(env.action_space.sample())
        assert "alarms" in info
    by_scenario = gym.make("secenv/attacker-v0", scenario="thesis_6_6")  # its shipped plan
    assert by_scenario.unwrapped.plan.digest() == secenv.load_plan("thesis_6_6_admm").digest()
    with pytest.raises(ValueError, match="give world= or plan=/scenario=, not both"):
        gym.make("secenv/attacker-v0", world="random_v0", plan=plan)
    with pytest.raises(ValueError, match="takes no plan=; a plan of one's own runs with"):
        secenv.make("thesis_6_6_v0", plan=plan)


def test_batch_size_is_a_clear_error_that_names_the_batched_views():
    match = r"batch_size: .*runs one episode.*BatchedEnv\(.*batch_size=B\)"
    with pytest.raises(ValueError, match=match):
        secenv.make("thesis_6_6_v0", batch_size=4)
    with pytest.raises(ValueError, match=match):
        secenv.parallel_env(batch_size=4)
    with pytest.raises(ValueError, match=match):
        secenv.robots_env(batch_size=4)
    # what the message names works
    plan = secenv.make("thesis_6_6_v0").plan
    assert secenv.env.BatchedEnv(plan=plan, batch_size=4).batch_size == 4
    with pytest.raises(ValueError, match=r"batch_size: AttackerEnv runs one episode.*AttackerVec"):
        gym.make("secenv/attacker-v0", batch_size=4)


def test_attacker_view_renders_rgb_frames_for_record_video(tmp_path):
    """``render_mode="rgb_array"`` was a TypeError. Frames are ``(H, W, 3)`` uint8 and change
    as the robots move; ``RecordVideo`` takes the env (an mp4 per episode where moviepy is
    installed, which secenv does not need: without it RecordVideo stops at its moviepy
    import, past its render-mode check)."""
    from gymnasium.error import DependencyNotInstalled
    from gymnasium.wrappers import RecordVideo

    env = gym.make("secenv/attacker-v0", render_mode="rgb_array")
    assert env.render_mode == "rgb_array" and env.metadata["render_fps"] > 0
    with pytest.raises(RuntimeError, match=r"reset\(\) before render"):
        env.unwrapped.render()  # (gym.make's OrderEnforcing says so too)
    env.reset(seed=0)
    first = env.render()
    assert first.ndim == 3 and first.shape[2] == 3 and first.dtype == np.uint8
    for _ in range(4):
        env.step(np.array([1.0, 0.0, 1.0], dtype=np.float32))
    later = env.render()
    assert later.shape == first.shape and not np.array_equal(later, first)
    plain = gym.make("secenv/attacker-v0")
    plain.reset(seed=0)
    assert plain.render() is None  # no render mode: no frame
    with pytest.raises(ValueError, match="render_mode must be None or one of"):
        gym.make("secenv/attacker-v0", render_mode="ansi")
    first_episode = {"episode_trigger": lambda k: k == 0}
    try:
        import moviepy  # noqa: F401
    except ImportError:
        with pytest.raises(DependencyNotInstalled, match="MoviePy is not installed"):
            RecordVideo(env, str(tmp_path / "videos"), **first_episode)
        pytest.skip("moviepy is not installed: RecordVideo accepted the env up to its import")
    video = RecordVideo(env, str(tmp_path / "videos"), **first_episode)
    video.reset(seed=1)
    done = False
    while not done:
        *_, terminated, truncated, _ = video.step(video.action_space.sample())
        done = terminated or truncated
    video.close()
    (mp4,) = (tmp_path / "videos").glob("*.mp4")
    assert mp4.stat().st_size > 1000


def test_the_parallel_env_has_the_layouts_the_readme_shows():
    env = secenv.parallel_env()
    obs, _ = env.reset(seed=0)
    fields = env.attacker_layout.as_dict(obs["attacker"])
    assert env.attacker_layout.size == obs["attacker"].size == sum(v.size for v in fields.values())
    robot = env.possible_agents[0]
    assert env.robot_layout.size == obs[robot].size
    assert env.state_layout.size == env.state().size
    assert env.attacker_layout.table()
    att = gym.make("secenv/attacker-v0")
    a_obs, _ = att.reset(seed=0)
    assert att.unwrapped.attacker_layout.size == a_obs.size
