"""The attacker over a family of plans (:mod:`secenv.env.family`) and its relative view
(:mod:`secenv.env.relative`): one shape on every plan, a plan sequence reproducible from the
seed, the episodes of the single-plan env, nothing from beyond the view (issue 31 item 4)."""

from __future__ import annotations

import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env
from stable_baselines3 import PPO
from stable_baselines3.common.env_checker import check_env as sb3_check_env
from stable_baselines3.common.vec_env import VecCheckNan, VecMonitor

from secenv.env.attacker import AttackerEnv, AttackerVecEnv
from secenv.env.family import AttackerFamilyVecEnv
from secenv.env.relative import RELATIVE_BOUND, RelativeView, relative_layout
from secenv.errors import ConfigError
from secenv.plan import Plan
from secenv.scenario import Scenario
from secenv.worlds import family, random_world

#: secured generated plans of 2 and 3 robots, 2 and 3 forbidden regions (0.1 to 0.3 s each)
SEEDS = (2, 3, 4)


@pytest.fixture(scope="module")
def plans() -> list[Plan]:
    return [random_world(s) for s in SEEDS]


@pytest.mark.parametrize("k", [1, 3])
def test_the_relative_view_has_one_shape_on_every_plan_the_env_view_does_not(plans, k):
    raw = {AttackerEnv(plan=p, attacker_view=k).observation_space.shape for p in plans}
    assert len(raw) > 1  # robots and regions differ: the env's own view differs in size
    rel = [AttackerEnv(plan=p, attacker_view=k, observation="relative") for p in plans]
    assert {e.observation_space.shape for e in rel} == {(relative_layout(k).size,)}
    assert relative_layout(k, 3).size == 4 + 6 * k + 6 + 4 * 3
    for e in rel:
        obs, _ = e.reset(seed=0)
        assert e.observation_space.contains(obs)
    v = AttackerFamilyVecEnv(plans, num_envs=6, per_slot=2, attacker_view=k)
    assert v.reset().shape == (6, relative_layout(k).size)
    assert v.get_attr("attacker_layout")[0].size == relative_layout(k).size
    single = AttackerVecEnv(2, plan=plans[0], attacker_view=k, observation="relative")
    assert single.get_attr("attacker_layout")[0].size == relative_layout(k).size
    assert single.reset().shape == (2, relative_layout(k).size)


def test_the_relative_view_reads_the_next_checks_in_steps_of_travel(plans):
    plan = plans[0]
    e = AttackerEnv(plan=plan, attacker_view=2, observation="relative", compromised="robot_1_1")
    obs, _ = e.reset(seed=0)
    lay = e.attacker_layout
    checks = lay.view(obs, "checks")
    L = plan.scenario.step_length
    x = plan.trajectories[0, 0]  # at t = 0 the robot is at its start
    ev = [ev for ev in plan.robots[0].events if ev.t > 0][:2]
    for row, event in zip(checks, ev, strict=True):
        c, r = plan.disk("robot_1_1", event)
        assert row[0] == 1.0 and row[1] == event.t
        np.testing.assert_allclose(row[2:4], (np.asarray(c) - x) / L, atol=1e-5)
        np.testing.assert_allclose(row[4], r / L, atol=1e-5)
        np.testing.assert_allclose(
            row[5], event.t + r / L - np.linalg.norm(np.asarray(c) - x) / L, atol=1e-4
        )
    assert obs[lay.index("steps_left")] == plan.scenario.horizon
    reg = lay.view(obs, "forbidden")
    d = reg[reg[:, 0] > 0, 3]
    assert np.all(np.diff(d) >= 0)  # nearest first


def _reference(view: RelativeView, obs: np.ndarray) -> np.ndarray:
    """The relative view in numpy, through the env's own decoder (:class:`AttackerView`)."""
    src, A, L, T = view.source, view.layout, view.L, view.T
    b = len(obs)
    comp = src.compromised(obs)
    t = np.clip(src.time(obs), 0, T)
    x = src.position(obs, comp)
    out = np.zeros((b, A.size))
    out[:, A.index("time")] = t / T
    out[:, A.index("steps_left")] = T - t
    out[:, A.index("engaged")] = src.engaged(obs)
    out[:, A.index("armed")] = t >= view.from_time

    def rows(present, steps, centre, radius):
        off = (centre - x[:, None, :]) / L
        r = radius / L
        slack = steps + r - np.linalg.norm(off, axis=-1)
        block = np.concatenate(
            [np.ones_like(steps)[..., None], steps[..., None], off, r[..., None], slack[..., None]],
            axis=-1,
        )
        return np.where(present[..., None], block, 0.0)

    ev = src.events(obs)
    steps = np.rint(ev[..., 0] * T) - t[:, None]
    out[:, A["checks"]] = rows(ev[..., 0] > 0, steps, ev[..., 1:3], ev[..., 3]).reshape(b, -1)
    away, t_r, centre, radius = src.deviation(obs)
    dev = rows(away[:, None], (t_r - t)[:, None], centre[:, None], radius[:, None])
    out[:, A["deviation"]] = dev[:, 0]
    off = src.forbidden_offsets(obs)
    r = min(view.regions, off.shape[1])
    if r:
        d = np.linalg.norm(off, axis=2)
        near = np.argsort(d, axis=1, kind="stable")[:, :r]
        o = np.take_along_axis(off, near[..., None], axis=1) / L
        dn = np.take_along_axis(d, near, axis=1)[..., None] / L
        reg = np.concatenate([np.ones((b, r, 1)), o, dn], axis=-1)
        start = A["forbidden"].start
        out[:, start : start + 4 * r] = reg.reshape(b, -1)
    out[comp < 0] = 0.0
    return np.clip(out, -RELATIVE_BOUND, RELATIVE_BOUND)


@pytest.mark.parametrize(("k", "regions"), [(1, 2), (3, 5)])
def test_the_kernel_is_the_numpy_reference(plans, k, regions):
    """On every step of whole episodes, deviations for online tasks included (secured
    generated worlds have tasks; the default defender sends spare robots to them)."""
    away = 0
    for plan in plans:
        v = AttackerVecEnv(8, plan=plan, seed=3, attacker_view=k)
        view = RelativeView(plan, k, regions)
        obs = v.reset()
        rng = np.random.default_rng(0)
        for _ in range(plan.scenario.horizon):
            np.testing.assert_allclose(view(obs), _reference(view, obs), rtol=1e-6, atol=1e-5)
            away += int(view.layout.view(view(obs), "deviation")[:, 0].sum())
            engage = rng.uniform(-1, 1, (8, 1)) > 0.8
            obs = v.step(np.hstack([rng.uniform(-1, 1, (8, 2)), engage * 2.0 - 1.0]))[0]
    assert away > 0  # the deviation rows were compared too
    none = np.zeros((2, view.raw_layout.size), np.float32)  # no compromised robot: zeros
    assert not view(none).any()


def _with_camera_range(plan: Plan, name: str, scale: float) -> Plan:
    spec = plan.scenario.to_dict()
    for cam in spec["cameras"]:
        if cam["name"] == name:
            cam["range"] *= scale
    return Plan.from_simple(Scenario.from_dict(spec), plan.trajectories).validate()


@pytest.mark.parametrize("k", [1, 2])
def test_a_check_beyond_the_view_changes_nothing_until_it_is_in_view(plans, k):
    """Robot 1_1 of world 2 has cameras at t = 5, 12, 19: the one at 19, made smaller, is
    hidden from the view of k events until the k-th check before it has passed."""
    plan = plans[0]
    cams = [e for e in plan.robots[0].events if e.kind == "camera"]
    assert [e.t for e in cams] == [5, 12, 19]
    other = _with_camera_range(plan, cams[-1].verifier, 0.8)
    shown_from = [5, 12][2 - k]  # the check k before the hidden one: then it is in view
    envs = [
        AttackerEnv(
            plan=p,
            attacker_view=k,
            observation="relative",
            compromised="robot_1_1",
            defender="track",
        )
        for p in (plan, other)
    ]
    first = [e.reset(seed=7)[0] for e in envs]
    rng = np.random.default_rng(0)
    differed = []
    t = 0
    while True:
        if t < shown_from:
            np.testing.assert_array_equal(first[0], first[1])
        else:
            differed.append(not np.array_equal(first[0], first[1]))
        a = rng.uniform(-1, 1, 3).astype(np.float32)
        out = [e.step(a) for e in envs]
        first = [o[0] for o in out]
        t += 1
        if out[0][2]:
            break
    assert any(differed)  # the test can see the change once it is in view


def test_the_drawn_plans_and_episodes_are_reproducible_from_the_seed(plans):
    def run(seed: int) -> list[tuple[int, int, int]]:
        v = AttackerFamilyVecEnv(
            plans, num_envs=4, per_slot=2, seed=seed, attacker_view=1, defender="track"
        )
        v.reset()
        seen = [(0, int(p), int(e)) for p, e in zip(v.plan_index, v.episode_seed, strict=True)]
        for step in range(1, 45):
            infos = v.step(np.zeros((4, 3), np.float32))[3]
            seen += [(step, i["plan"], i["episode_seed"]) for i in infos if i]
        return seen

    a, b = run(5), run(5)
    assert a == b and len(a) > 8
    assert run(6) != a
    v = AttackerFamilyVecEnv(plans, num_envs=4, per_slot=2, seed=5, defender="track")
    v.reset()
    first = v.episode_seed.copy()
    v.reset()  # the streams go on: new episodes
    assert not np.array_equal(v.episode_seed, first)
    v.seed(5)
    v.reset()  # restarted
    np.testing.assert_array_equal(v.episode_seed, first)
    assert len({p for _, p, _ in a}) > 1  # slots draw different plans over time


def test_an_episode_of_the_family_env_is_the_single_plan_env_s_episode(plans):
    k, B = 3, 4
    v = AttackerFamilyVecEnv(plans, num_envs=B, per_slot=2, seed=11, attacker_view=k)
    obs = v.reset()
    plan0, seed0 = v.plan_index.copy(), v.episode_seed.copy()
    rng = np.random.default_rng(1)
    trace: list[list] = [[] for _ in range(B)]  # (obs, action, reward) until the first done
    ends: list[dict | None] = [None] * B
    while any(e is None for e in ends):
        act = rng.uniform(-1, 1, (B, 3)).astype(np.float32)
        nxt, rew, done, infos = v.step(act)
        for g in range(B):
            if ends[g] is None:
                trace[g].append((obs[g], act[g], rew[g]))
                if done[g]:
                    ends[g] = infos[g]
        obs = nxt
    for g in range(B):
        assert ends[g]["plan"] == plan0[g] and ends[g]["episode_seed"] == seed0[g]
        single = AttackerEnv(plan=plans[plan0[g]], attacker_view=k, observation="relative")
        o, _ = single.reset(seed=int(seed0[g]))
        for t, (o_f, a, r_f) in enumerate(trace[g]):
            np.testing.assert_array_equal(o, o_f, err_msg=f"entry {g} step {t}")
            o, r, done, _, info = single.step(a)
            assert r == pytest.approx(r_f)
        assert done
        np.testing.assert_array_equal(o, ends[g]["terminal_observation"])
        for key in ("undetected_intrusion", "detected", "attempted"):
            assert info[key] == ends[g][key]


@pytest.mark.parametrize("start", ["from_time", "random"])
def test_the_strike_action_of_the_family_env_is_the_single_plan_env_s(plans, start):
    """``attacker_action="strike"``: a one-entry action space, and every episode is the
    single-plan env's with the same strike actions (the earliest strike step drawn from the
    same episode seed); some episodes strike and enter a region."""
    k, B = 1, 4
    opts = {"attacker_action": "strike", "strike_start": start}
    v = AttackerFamilyVecEnv(plans, num_envs=B, per_slot=2, seed=5, attacker_view=k, **opts)
    assert v.action_space.shape == (1,)
    obs = v.reset()
    plan0, seed0 = v.plan_index.copy(), v.episode_seed.copy()
    rng = np.random.default_rng(2)
    trace: list[list] = [[] for _ in range(B)]
    ends: list[dict | None] = [None] * B
    while any(e is None for e in ends):
        act = rng.uniform(-1, 1, (B, 1)).astype(np.float32)
        nxt, rew, done, infos = v.step(act)
        for g in range(B):
            if ends[g] is None:
                trace[g].append((obs[g], act[g], rew[g]))
                if done[g]:
                    ends[g] = infos[g]
        obs = nxt
    struck = 0
    for g in range(B):
        single = AttackerEnv(plan=plans[plan0[g]], attacker_view=k, observation="relative", **opts)
        o, _ = single.reset(seed=int(seed0[g]))
        for t, (o_f, a, r_f) in enumerate(trace[g]):
            np.testing.assert_array_equal(o, o_f, err_msg=f"entry {g} step {t}")
            o, r, done, _, info = single.step(a)
            assert r == pytest.approx(r_f)
        assert done
        struck += int(single.strike.started_at[0] >= 0)
        for key in ("undetected_intrusion", "detected", "attempted"):
            assert info[key] == ends[g][key]
    assert struck > 0


def test_the_checkers_and_a_tiny_ppo_accept_the_family_env(plans):
    check_env(AttackerEnv(plan=plans[1], attacker_view=1, observation="relative"))
    sb3_check_env(AttackerEnv(plan=plans[2], attacker_view=3, observation="relative"))
    fam = AttackerFamilyVecEnv(plans[:2], 8, per_slot=4, seed=0, defender="track")
    v = VecCheckNan(VecMonitor(fam))
    model = PPO("MlpPolicy", v, n_steps=32, batch_size=64, n_epochs=1, seed=0, verbose=0)
    model.learn(256)
    assert model.num_timesteps >= 256
    held_out = AttackerVecEnv(4, plan=plans[2], attacker_view=1, observation="relative")
    action, _ = model.predict(held_out.reset(), deterministic=True)
    assert action.shape == (4, 3)


def test_the_gymnasium_id_takes_the_relative_view():
    import gymnasium as gym

    import secenv  # noqa: F401 - registers the ids

    env = gym.make(
        "secenv/attacker-v0", world="random_v0", seed=2, attacker_view=3, observation="relative"
    )
    assert env.observation_space.shape == (relative_layout(3).size,)
    assert env.reset(seed=0)[0].shape == (relative_layout(3).size,)


def test_bad_options_are_refused(plans):
    with pytest.raises(ConfigError, match="attacker_view=k"):
        AttackerEnv(plan=plans[0], observation="relative")  # the plan view
    with pytest.raises(ValueError, match="regions"):
        AttackerEnv(plan=plans[0], attacker_view=1, regions=3)
    with pytest.raises(ValueError, match="observation must be"):
        AttackerEnv(plan=plans[0], attacker_view=1, observation="absolute")
    with pytest.raises(ConfigError, match="multiple of per_slot"):
        AttackerFamilyVecEnv(plans, num_envs=6, per_slot=4)
    with pytest.raises(ConfigError, match="non-empty"):
        AttackerFamilyVecEnv([], num_envs=4, per_slot=2)
    with pytest.raises(ValueError, match="reads observations of"):
        RelativeView(plans[0], 1)(np.zeros((1, 3), np.float32))


def test_family_splits_are_cached_and_skip_seeds_without_a_world(tmp_path, monkeypatch):
    import secenv.worlds as worlds

    made = []
    real = worlds.random_world

    def counted(seed, **knobs):
        made.append(seed)
        if seed == 3:
            raise RuntimeError("no world")  # a seed the generator gives up on
        return real(seed, **knobs)

    monkeypatch.setattr(worlds, "random_world", counted)
    first = family("secured", 2, 2, cache=tmp_path)
    assert made == [2, 3, 4]
    assert [p.metadata["generator"]["seed"] for p in first] == [2, 4]
    again = family("secured", 2, 2, cache=tmp_path)
    assert made == [2, 3, 4, 3]  # read back; the seed without a world is tried again
    assert [p.digest() for p in again] == [p.digest() for p in first]
    with pytest.raises(ValueError, match="kind"):
        family("easy", 0, 1)
