import pickle
import tracemalloc

import numpy as np
import pytest
from pettingzoo.test import api_test, parallel_api_test, render_test
from pettingzoo.utils.conversions import parallel_to_aec

import secenv
from secenv.env import ATTACKER, BatchedEnv
from secenv.plan import Plan, load_plan
from secenv.scenario import Scenario, load_scenario
from secenv.security import audit
from tests.conftest import ROOT

NAIVE = ROOT / "configs" / "plans" / "thesis_4_5_1_naive.yaml"


def poisson_plan():
    base = load_scenario("thesis_6_6").to_dict()
    sc = Scenario.from_dict({**base, "tasks": {"kind": "poisson", "rate": 0.4, "lifetime": 4}})
    return Plan.from_simple(sc, load_plan(NAIVE).trajectories)


def random_actions(env, rng):
    return {
        a: rng.uniform(-1.2, 1.2, env.action_space(a).shape).astype(np.float32) for a in env.agents
    }


def test_pettingzoo_api_and_aec_conversion():
    parallel_api_test(secenv.parallel_env(), num_cycles=60)
    api_test(parallel_to_aec(secenv.parallel_env(plan=poisson_plan())), num_cycles=60)
    api_test(secenv.env(attacker_view=2), num_cycles=30)


def test_pettingzoo_seed_tests():
    """PettingZoo's own determinism checks: the same seed gives the same episodes, parallel and
    AEC, on a plan with Poisson tasks (random per episode) too."""
    from pettingzoo.test import parallel_seed_test, seed_test

    parallel_seed_test(lambda: secenv.parallel_env())
    parallel_seed_test(lambda: secenv.parallel_env(plan=poisson_plan()))
    seed_test(lambda: secenv.env(), num_cycles=30)


def test_render_rgb_array_and_close_twice():
    render_test(lambda render_mode=None: secenv.env(render_mode=render_mode))
    env = secenv.parallel_env(render_mode="rgb_array")
    env.reset(seed=0)
    env.step({ATTACKER: np.array([1.0, 0.0, 1.0])})
    frame = env.render()
    assert frame.dtype == np.uint8 and frame.ndim == 3 and frame.shape[2] == 3
    env.close()
    env.close()
    assert secenv.parallel_env().render() is None  # no render mode: nothing drawn


def test_episode_lasts_the_horizon():
    env = secenv.parallel_env()
    env.reset(seed=1)
    T = env.plan.scenario.horizon
    for k in range(T):
        assert env.agents == env.possible_agents
        _, _, term, trunc, _ = env.step({})
        assert all(term.values()) == (k == T - 1) and not any(trunc.values())
    assert env.agents == []
    with pytest.raises(RuntimeError, match="episode is over"):
        env.step({})


def run_episode(env, seed, action_seed):
    rng = np.random.default_rng(action_seed)
    obs, infos = env.reset(seed=seed)
    trace = [(obs, infos)]
    while env.agents:
        trace.append(env.step(random_actions(env, rng)))
    return trace


def same(a, b):
    if isinstance(a, dict):
        return a.keys() == b.keys() and all(same(a[k], b[k]) for k in a)
    if isinstance(a, list | tuple):
        return len(a) == len(b) and all(same(x, y) for x, y in zip(a, b, strict=True))
    if isinstance(a, np.ndarray):
        return np.array_equal(a, b)
    return a == b


def test_whole_episodes_are_reproducible():
    plan = poisson_plan()
    a = run_episode(secenv.parallel_env(plan=plan), 11, 5)
    b = run_episode(secenv.parallel_env(plan=plan), 11, 5)
    c = run_episode(secenv.parallel_env(plan=plan), 12, 5)
    assert same(a, b)
    assert not same(a, c)


def test_single_env_equals_the_vector_env_step_by_step():
    plan = poisson_plan()
    seeds = [3, 4, 5]
    vec = BatchedEnv(plan=plan, batch_size=3)
    out_v = vec.reset(seeds)
    singles = [secenv.parallel_env(plan=plan) for _ in seeds]
    obs_s = [s.reset(seed=sd)[0] for s, sd in zip(singles, seeds, strict=True)]
    for i, o in enumerate(obs_s):
        assert np.array_equal(o[ATTACKER], out_v.attacker_obs[i])
    rng = np.random.default_rng(0)
    ids = vec.robot_ids
    while not out_v.done.all():
        ra = rng.uniform(-1, 1, (3, len(ids), 2))
        aa = rng.uniform(-1, 1, (3, 3))
        out_v = vec.step(ra, aa)
        for i, env in enumerate(singles):
            obs, rew, *_ = env.step({**{r: ra[i, k] for k, r in enumerate(ids)}, ATTACKER: aa[i]})
            assert np.array_equal(obs[ATTACKER], out_v.attacker_obs[i])
            for k, r in enumerate(ids):
                assert np.array_equal(obs[r], out_v.robot_obs[i, k])
                assert rew[r] == out_v.robot_reward[i, k]
            assert rew[ATTACKER] == out_v.attacker_reward[i]


def test_large_vector_env_equals_single_envs():
    """B = 20 (60 robots): the vector env filters with the vectorized kernels, each single env
    with the plain-Python ones; whole episodes agree (to float32 rounding of the kernels)."""
    plan = poisson_plan()
    seeds = list(range(20, 40))
    vec = BatchedEnv(plan=plan, batch_size=len(seeds))
    vec.reset(seeds)
    singles = [secenv.parallel_env(plan=plan) for _ in seeds]
    for s, sd in zip(singles, seeds, strict=True):
        s.reset(seed=sd)
    rng = np.random.default_rng(1)
    ids = vec.robot_ids
    intervened = 0
    for _ in range(vec.T):
        ra = rng.uniform(-1, 1, (len(seeds), len(ids), 2))
        aa = rng.uniform(-1, 1, (len(seeds), 3))
        out_v = vec.step(ra, aa)
        intervened += int(out_v.cbf_intervened.sum())
        for i, env in enumerate(singles):
            obs, rew, *_ = env.step({**{r: ra[i, k] for k, r in enumerate(ids)}, ATTACKER: aa[i]})
            np.testing.assert_allclose(obs[ATTACKER], out_v.attacker_obs[i], atol=1e-5)
            for k, r in enumerate(ids):
                np.testing.assert_allclose(obs[r], out_v.robot_obs[i, k], atol=1e-5)
                assert rew[r] == out_v.robot_reward[i, k]
            assert rew[ATTACKER] == out_v.attacker_reward[i]
    assert intervened > 100  # the filter acted: the comparison covers it


def test_per_env_reset_matches_a_fresh_reset():
    plan = poisson_plan()
    vec = BatchedEnv(plan=plan, batch_size=2)
    vec.reset([1, 2])
    for _ in range(5):
        vec.step(None, None)
    before = vec.observations()
    robot_obs, attacker_obs = vec.reset_entries(np.array([False, True]), [9])
    fresh = BatchedEnv(plan=plan, batch_size=1)
    ref = fresh.reset([9])
    assert np.array_equal(robot_obs[1], ref.robot_obs[0])
    assert np.array_equal(attacker_obs[1], ref.attacker_obs[0])
    assert np.array_equal(robot_obs[0], before[0][0])  # the other entry: as it was
    assert np.array_equal(attacker_obs[0], before[1][0])
    assert all(
        np.array_equal(a, b)
        for a, b in zip(vec.observations(), (robot_obs, attacker_obs), strict=True)
    )
    assert vec.state.t.tolist() == [5, 0]
    vec.reset_entries(np.zeros(2, dtype=bool), [])  # nothing to reset: a no-op
    for _ in range(fresh.T):  # out of lockstep now: the entry still plays the fresh episode
        out, one = vec.step(None, None), fresh.step(None, None)
        assert np.array_equal(out.robot_obs[1], one.robot_obs[0])
        assert np.array_equal(out.attacker_obs[1], one.attacker_obs[0])
        assert [(a.robot, a.event) for a in out.alarms if a.batch == 1] == [
            (a.robot, a.event) for a in one.alarms
        ]


def test_pickle_round_trip_mid_episode():
    env = secenv.parallel_env(plan=poisson_plan())
    env.reset(seed=2)
    rng = np.random.default_rng(0)
    for _ in range(5):
        env.step(random_actions(env, rng))
    twin = pickle.loads(pickle.dumps(env))
    acts = [random_actions(env, rng) for _ in range(5)]
    for a in acts:
        assert same(env.step(a), twin.step(a))


def test_bad_actions_are_rejected_before_anything_moves():
    env = secenv.parallel_env()
    env.reset(seed=0)
    before = env.state().copy()
    for bad in (np.array([np.nan, 0.0]), np.array([0.0, np.inf])):
        with pytest.raises(ValueError, match="NaN or inf"):
            env.step({"robot_1_1": bad})
    with pytest.raises(ValueError, match=r"must have shape \(3,\)"):
        env.step({ATTACKER: np.zeros(2)})
    with pytest.raises(ValueError, match="unknown agents"):
        env.step({"robot_9_9": np.zeros(2)})
    # every agent acting (the one-pass check): sizes that only add up, NaN rows, a 2-D action
    full = {a: np.zeros(env.action_space(a).shape, np.float32) for a in env.agents}
    r1, r2 = env.possible_agents[:2]
    cases = [
        ({r1: np.zeros(3), r2: np.zeros(1)}, rf"action of {r1} must have shape \(2,\)"),
        ({r2: np.array([np.nan, np.nan])}, f"action of {r2} contains NaN"),
        ({ATTACKER: np.array([0.0, np.inf, 1.0])}, "action of attacker contains NaN or inf"),
        ({r1: np.zeros((2, 2))}, rf"action of {r1} must have shape \(2,\)"),
        ({ATTACKER: np.zeros((1, 3))}, r"action of attacker must have shape \(3,\)"),
        ({ATTACKER: np.zeros((3, 1))}, r"action of attacker must have shape \(3,\)"),
        ({ATTACKER: np.zeros(3, dtype=complex)}, "action of attacker must be real numbers"),
    ]
    for change, message in cases:
        with pytest.raises(ValueError, match=message):
            env.step(full | change)
    assert np.array_equal(env.state(), before)
    # out-of-range commands are clipped (documented): 5 is the same as 1
    e1, e2 = secenv.parallel_env(cbf=False), secenv.parallel_env(cbf=False)
    e1.reset(seed=0)
    e2.reset(seed=0)
    o1 = e1.step({"robot_1_1": np.array([5.0, 0.0])})[0]
    o2 = e2.step({"robot_1_1": np.array([1.0, 0.0])})[0]
    assert np.array_equal(o1["robot_1_1"], o2["robot_1_1"])


def test_resets_do_not_grow_memory():
    env = secenv.parallel_env()
    for s in range(50):
        env.reset(seed=s)
    tracemalloc.start()
    first = tracemalloc.take_snapshot()
    for s in range(1000):
        env.reset(seed=s)
    grown = sum(d.size_diff for d in tracemalloc.take_snapshot().compare_to(first, "filename"))
    tracemalloc.stop()
    assert grown < 200_000, grown


def test_attacker_following_the_audit_wins_through_the_api():
    plan = load_plan(NAIVE)
    w = next(w for w in audit(plan).vulnerable if w.attack.realizable)
    env = secenv.parallel_env(plan=plan, compromised=w.robot, infos="readable")
    _, infos = env.reset(seed=0)
    assert infos[ATTACKER]["compromised"] == w.robot == env.compromised_robot()
    ts, ps = w.attack.steps()
    L = plan.scenario.step_length
    i = plan.robot_ids.index(w.robot)
    total, alarms = 0.0, []
    while env.agents:
        t = infos[ATTACKER]["t"]
        pos = env.state()[1 + 2 * i : 3 + 2 * i]
        if ts[0] <= t < ts[-1]:
            act = np.r_[(ps[t + 1 - ts[0]] - pos) / L, 1.0]
        else:
            act = np.array([0.0, 0.0, -1.0])
        _, rew, _, _, infos = env.step({ATTACKER: act})
        total += rew[ATTACKER]
        alarms += infos[ATTACKER]["alarms"]
    assert alarms == [] and total == 1.0


def test_clumsy_attacker_is_detected_and_honest_plan_gives_no_reward():
    env = secenv.parallel_env(compromised="robot_3_1")
    env.reset(seed=0)
    total, alarms, counted = 0.0, [], 0
    while env.agents:
        _, rew, _, _, infos = env.step({ATTACKER: np.array([1.0, 1.0, 1.0])})
        total += rew[ATTACKER]
        alarms += env.alarms()
        counted += infos[ATTACKER]["alarms"]  # numeric infos: the count
    assert alarms and total == -1.0 and counted == len(alarms)
    env = secenv.parallel_env(compromised=None)
    env.reset(seed=0)
    while env.agents:
        _, rew, _, _, infos = env.step({ATTACKER: np.array([1.0, 1.0, 1.0])})
        assert rew[ATTACKER] == 0.0 and infos[ATTACKER]["alarms"] == 0 and env.alarms() == []


def test_information_reward_is_the_mean_measurement_at_the_new_position():
    from secenv.mapping import InformationField

    env = BatchedEnv(compromised=None, info_reward=2.0)
    plain = BatchedEnv(compromised=None)
    env.reset([0])
    plain.reset([0])
    field = InformationField.from_scenario(env.scenario)
    for _ in range(5):
        out = env.step(None, None)
        base = plain.step(None, None)
        expect = 2.0 * field.measure(env.state.pos).mean(axis=-1)
        np.testing.assert_allclose(out.robot_reward - base.robot_reward, expect, atol=1e-12)
        assert np.all(expect > 0)
    with pytest.raises(ValueError, match="info_reward"):
        BatchedEnv(info_reward=-1.0)


def test_filter_intervention_term_charges_the_robots_the_filter_corrected():
    """``reward_terms=["filter-interventions"]``: -0.1 to exactly the robots whose command the
    CBF filter changed this step (robots pushed hard towards a region and off their budget)."""
    env = BatchedEnv(compromised=None, reward_terms=["filter-interventions"])
    plain = BatchedEnv(compromised=None)
    env.reset([0])
    plain.reset([0])
    push = np.tile(np.array([1.0, 0.0]), (1, env.n, 1))  # everyone east at full speed
    hits = 0
    for _ in range(8):
        out, base = env.step(push, None), plain.step(push, None)
        np.testing.assert_allclose(
            out.robot_reward - base.robot_reward, -0.1 * out.cbf_intervened, atol=1e-12
        )
        hits += int(out.cbf_intervened.sum())
    assert hits > 0  # the filter did correct some robot, so the term was charged


def test_human_render_mode_draws_every_step_and_returns_none(monkeypatch):
    """``human`` draws on reset and each step (here on the headless Agg canvas)."""
    import matplotlib.pyplot as plt

    pauses = []
    monkeypatch.setattr(plt, "pause", lambda s: pauses.append(s))
    env = secenv.parallel_env(render_mode="human")
    env.reset(seed=0)
    for _ in range(3):
        env.step({ATTACKER: np.array([0.0, 1.0, 1.0])})
    assert env.render() is None and len(pauses) == 5  # reset, 3 steps, explicit render
    env.close()
    env.close()


def test_secenv_env_is_both_the_aec_env_and_the_package():
    """``secenv.env()`` is the AEC env (PettingZoo's convention) and ``secenv.env.BatchedEnv``
    the vector env: the package is callable, no function hides it."""
    import secenv
    from secenv.env import BatchedEnv

    assert secenv.env.BatchedEnv is BatchedEnv
    aec = secenv.env()
    aec.reset(seed=0)
    assert aec.agent_selection in aec.possible_agents


def test_max_cycles_truncates_and_passes_pettingzoos_test():
    import pytest
    from pettingzoo.test import max_cycles_test

    import secenv

    max_cycles_test(secenv)
    env = secenv.parallel_env(max_cycles=3)
    env.reset(seed=0)
    for _ in range(3):
        _, _, term, trunc, _ = env.step({a: env.action_space(a).sample() for a in env.agents})
    assert not any(term.values()) and all(trunc.values()) and env.agents == []
    env.reset(seed=1)  # a new episode counts again
    assert env.agents == env.possible_agents
    long = secenv.parallel_env(max_cycles=10_000)  # beyond the horizon: ends by termination
    long.reset(seed=0)
    while long.agents:
        _, _, term, trunc, _ = long.step({a: long.action_space(a).sample() for a in long.agents})
    assert all(term.values()) and not any(trunc.values())
    for bad in (0, 2.5, True):
        with pytest.raises(ValueError, match="max_cycles must be an integer"):
            secenv.parallel_env(max_cycles=bad)


def test_rgb_frames_blit_what_a_full_redraw_draws(monkeypatch):
    """The off-screen renderer draws only the moving artists over a saved background; its
    frames equal a full redraw of the same state (the human mode's path), step after step."""
    import matplotlib.pyplot as plt

    from secenv.viz.render import Renderer

    monkeypatch.setattr(plt, "pause", lambda s: None)
    env = secenv.parallel_env(render_mode="rgb_array")
    env.reset(seed=0)
    full = Renderer(env.unwrapped._env, human=True)
    frames = []
    for _ in range(6):
        env.step({ATTACKER: np.array([1.0, 0.3, 1.0])})
        fast, slow = env.render(), full.draw(env.unwrapped._last)
        assert fast.shape == slow.shape
        assert np.mean(np.abs(fast.astype(int) - slow.astype(int))) < 0.5  # antialiasing only
        frames.append(fast)
    assert np.mean(np.abs(frames[0].astype(int) - frames[-1].astype(int))) > 0.05  # it moves
    full.close()
    env.close()


@pytest.mark.parametrize("mode", ["numeric", "readable"])
def test_infos_have_fixed_keys_and_numeric_values(mode):
    """Same keys at reset and at every step; numeric infos hold only ints and bools (what a
    tensor library takes); readable ones the same keys with lists and names."""
    env = secenv.parallel_env(compromised="robot_3_1", infos=mode)
    _, infos = env.reset(seed=0)
    keys = {a: set(v) for a, v in infos.items()}
    assert set(keys) == set(env.possible_agents)
    seen_alarm = False
    while env.agents:
        _, _, _, _, infos = env.step({ATTACKER: np.array([1.0, 1.0, 1.0])})
        assert {a: set(v) for a, v in infos.items()} == keys
        seen_alarm |= bool(env.alarms())
        if mode == "numeric":
            for values in infos.values():
                assert all(type(v) in (int, bool) for v in values.values()), values
            assert infos[ATTACKER]["compromised"] == env.possible_agents.index("robot_3_1")
            assert infos[ATTACKER]["alarms"] == len(env.alarms())
        else:
            assert infos[ATTACKER]["compromised"] == "robot_3_1"
            assert infos[ATTACKER]["alarms"] == env.alarms()
    assert seen_alarm  # the clumsy attacker is caught: alarms were counted, not only zeros
    with pytest.raises(ValueError, match="infos must be one of"):
        secenv.parallel_env(infos="dict")


def test_a_robot_given_an_action_is_not_sent_on_a_deviation():
    """The default defender sends spare robots to online tasks; a robot the trainer controls
    stays the trainer's: its deviation requests are not granted and it moves as commanded."""
    from secenv.worlds import random_world

    for seed in range(40):  # a generated world where the defender deviates a robot
        plan = random_world(seed)
        env = BatchedEnv(plan=plan, batch_size=1, compromised=None)
        env.reset([0])
        for _ in range(env.T):
            env.step(None, None)
        if env.state.deviations[0]:
            break
    else:
        pytest.fail("no generated world with a deviation")
    r = plan.robot_ids.index(env.state.deviations[0][0].robot)
    ctl = BatchedEnv(plan=plan, batch_size=1, compromised=None)
    ctl.reset([0])
    for _ in range(ctl.T):
        ra = np.full((1, ctl.n, 2), np.nan)
        ra[0, r] = ctl.core.reference_commands(ctl.state)[0, r]  # the trainer tracks the plan
        ctl.step(ra, None)
    assert all(d.robot != plan.robot_ids[r] for d in ctl.state.deviations[0])
    mine = [d.request for d in ctl.defender.requested if d.request.robot == r]
    assert mine and not any(q.granted for q in mine)  # asked, and refused for the trainer
    everyone = BatchedEnv(plan=plan, batch_size=1, compromised=None)
    everyone.reset([0])
    for _ in range(everyone.T):  # every robot acts: the defender is not asked at all
        everyone.step(everyone.core.reference_commands(everyone.state), None)
    assert not everyone.state.deviations[0] and not everyone.defender.requested


def test_robot_info_says_when_the_attacker_drives_it():
    env = secenv.parallel_env(compromised="robot_3_1")
    env.reset(seed=0)
    _, _, _, _, infos = env.step({ATTACKER: np.array([1.0, 0.0, -1.0])})  # not engaged
    assert not any(infos[r]["driven"] for r in env.possible_agents[:-1])
    _, _, _, _, infos = env.step({ATTACKER: np.array([1.0, 0.0, 1.0])})
    assert infos["robot_3_1"]["driven"] and not infos["robot_1_1"]["driven"]


def test_unseeded_resets_follow_the_last_seeded_one():
    """Gymnasium's convention: after ``reset(seed=s)``, ``reset()`` continues a sequence fixed by
    ``s`` (so a trainer that seeds once, as TorchRL's wrapper does, is reproducible)."""

    def episodes(seed):
        env = secenv.parallel_env(plan="thesis_6_6_admm")
        env.reset(seed=seed)
        return [env.reset()[0]["attacker"] for _ in range(3)] + [env.state()]

    a, b, c = episodes(3), episodes(3), episodes(4)
    assert all(np.array_equal(x, y) for x, y in zip(a, b, strict=True))
    assert not all(np.array_equal(x, y) for x, y in zip(a, c, strict=True))
