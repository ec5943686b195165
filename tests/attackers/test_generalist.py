"""The generalist attacker (baselines.attackers.generalist): features against direct
computation, the multi-plan vector env, a tiny training run loaded on unseen plans, and the
classification of where undetected intrusions begin."""

from __future__ import annotations

import json
from dataclasses import replace

import numpy as np
import pytest

from baselines.attackers.generalist import (
    SCALE,
    GeneralistConfig,
    MultiPlanVecEnv,
    _policy,
    _run_policy,
    config_from_args,
    difference_interval,
    family_plans,
    load_generalist,
    loses_to,
    parser,
    plan_tools,
    start_at_prior,
    train_generalist,
)
from secenv.env import BatchedEnv
from secenv.worlds import random_world


def test_features_match_a_direct_computation():
    plan = random_world(4)
    tl = plan_tools(plan, checks=3, regions=2)
    env = BatchedEnv(plan=plan, batch_size=8)
    out = env.reset(list(range(8)))
    L, T = plan.scenario.step_length, plan.scenario.horizon
    away_seen = 0
    while not out.done.all():
        f = tl.features(out.attacker_obs)
        assert f.shape == (8, tl.features.dim) and np.isfinite(f).all()
        st = env.state
        for b in range(8):
            i = int(st.compromised[b])
            rid, t, x = plan.robot_ids[i], int(st.t[b]), st.pos[b, i]
            assert f[b, 0] == pytest.approx(t / T)
            assert f[b, 1] == pytest.approx(L * (T - t) / SCALE)
            nxt = sorted((e for e in plan.robot(rid).events if e.t > t), key=lambda e: e.t)
            if nxt:  # the first check block: present, budget, offset, radius, slack
                c, r = plan.disk(rid, nxt[0])
                want = [1.0, L * (nxt[0].t - t), *(c - x), r, L * (nxt[0].t - t) + r]
                want[-1] -= float(np.linalg.norm(c - x))
                np.testing.assert_allclose(f[b, 4:10] * [1, *[SCALE] * 5], want, atol=1e-4)
            else:
                assert not f[b, 4:10].any()
            t_r = int(st.regroup_at[b, i])
            k = 4 + 6 * 3 + 4
            if t_r >= 0:
                away_seen += 1
                assert f[b, k] == 1.0
                assert f[b, k + 1] * SCALE == pytest.approx(L * (t_r - t), abs=1e-4)
            else:
                assert not f[b, k : k + 6].any()
        out = env.step(None, None)
    assert away_seen > 0


def test_multi_plan_env_switches_plans_between_episodes():
    plans = [random_world(s) for s in (1, 2, 3)]
    tools = [plan_tools(p) for p in plans]
    env = MultiPlanVecEnv(tools, slots=2, per_slot=3, seed=0)
    obs = env.reset()
    assert obs.shape == (6, tools[0].features.dim)
    used, episodes = set(), 0
    for _ in range(120):
        assert len(set(env._plan_of.tolist())) == 2  # never one plan in two slots
        used |= set(env._plan_of.tolist())
        obs, rew, done, infos = env.step(np.zeros((6, 3)))
        assert obs.shape == (6, tools[0].features.dim) and rew.shape == (6,)
        for j in np.flatnonzero(done):
            assert "terminal_observation" in infos[j] and "undetected_intrusion" in infos[j]
            episodes += 1
    assert used == {0, 1, 2} and episodes >= 12
    with pytest.raises(ValueError, match="at least 4 plans"):
        MultiPlanVecEnv(tools, slots=4, per_slot=1)


def test_tiny_training_run_loads_on_unseen_plans(tmp_path):
    cfg = GeneralistConfig(
        timesteps=256,
        slots=2,
        per_slot=2,
        n_steps=32,
        batch_size=64,
        n_epochs=1,
        net_arch=(16,),
        family="tasks",
        train_vulnerable=0,
        train_secured=3,
        validation_plans=1,
        validation_episodes=4,
        checkpoint_every=128,
    )
    model = train_generalist(cfg, tmp_path / "run", cache=tmp_path / "plans", progress=False)
    meta = json.loads((tmp_path / "run" / "generalist.json").read_text())
    assert model.exists() and len(meta["train_plans"]) == 3
    assert [h["timesteps"] for h in meta["history"]] == [0, 128, 256]
    assert sorted(p.name for p in (tmp_path / "run" / "checkpoints").iterdir()) == [
        "ppo_0_steps.zip",
        "ppo_128_steps.zip",
        "ppo_256_steps.zip",
    ]
    # the step-0 checkpoint is the prior itself: its validation rates are the prior's
    first = meta["history"][0]
    assert first["validation_lost_to_prior"] == 0
    assert first["validation_undetected"] == pytest.approx(np.mean(meta["prior_validation"]))
    assert meta["selected"]["validation_lost_to_prior"] == 0
    held = family_plans(replace(cfg, held_out_vulnerable=0, held_out_secured=2), "held_out", None)
    assert not {p.digest() for p in held} & set(meta["train_plans"])
    factory = load_generalist(model)
    for plan in held:
        env = BatchedEnv(plan=plan, batch_size=5)
        out = env.reset(list(range(5)))
        policy = factory(plan)
        while not out.done.all():
            a = policy(out.attacker_obs)
            assert a.shape == (5, 3) and np.isfinite(a).all()
            out = env.step(None, a)
        assert not env.core.undetected_intrusion(env.state).any()  # secured, certificate on
    with pytest.raises(ValueError, match=r"no generalist\.json"):
        load_generalist(tmp_path / "plans" / "x.zip")
    # the CLI takes it for any plan (no digest to match)
    from secenv.cli import main

    out = tmp_path / "eval"
    args = ["--episodes", "4", "--out", str(out), "--backend", "serial"]
    plans = ["thesis_4_5_1_naive", "thesis_4_5_1_admm"]
    assert main(["evaluate", *plans, "--attackers", f"generalist:{tmp_path / 'run'}", *args]) == 0
    assert (out / "matrix.csv").read_text().count("generalist") == 2
    assert main(["evaluate", plans[0], "--attackers", f"generalist:{tmp_path}", *args]) == 2


@pytest.mark.parametrize("prior_init", [True, False])
def test_an_untrained_network_started_at_the_prior_acts_as_its_prior(prior_init):
    """With ``prior_init`` (:func:`start_at_prior`) the network's deterministic action is 0
    on every input, so its actions through the map are the prior's, bit for bit; SB3's own
    initialization (small, not zero output weights) gives other actions."""
    from baselines.attackers.ppo import new_model

    tools = [plan_tools(random_world(1))]
    cfg = GeneralistConfig(seed=1, n_steps=16, batch_size=32)
    model = new_model(MultiPlanVecEnv(tools, slots=1, per_slot=2), cfg)
    if prior_init:
        start_at_prior(model, -1.0)
        assert float(model.policy.log_std.detach().max()) == -1.0
    same = []
    for tl in tools:
        env = BatchedEnv(plan=tl.plan, batch_size=6)
        out = env.reset(list(range(6)))
        net, prior = _policy(model, tl), _policy(None, tl)
        while not out.done.all():
            a, b = net(out.attacker_obs), prior(out.attacker_obs)
            same.append(np.array_equal(a, b))
            out = env.step(None, a)
    assert all(same) if prior_init else not all(same)


def test_loses_to_the_prior_only_beyond_the_interval():
    d, lo, hi = difference_interval(0.62, 1.0, 1000)
    assert d == pytest.approx(-0.38) and lo < d < hi < 0
    assert loses_to(0.62, 1.0, 1000) and not loses_to(1.0, 0.62, 1000)
    # 30 of 32 against 32 of 32: within the interval; both at 100%: a point at 0
    assert not loses_to(30 / 32, 1.0, 32)
    assert difference_interval(1.0, 1.0, 50)[1:] == (0.0, 0.0)
    assert loses_to(np.array([0.0, 0.5]), np.array([1.0, 0.5]), 100).tolist() == [True, False]


def test_undetected_intrusions_of_the_deviation_attacker_are_while_away():
    tl = plan_tools(random_world(4))
    und, _, where = _run_policy(tl, "deviation", 60, 0, deviation_certificate=False)
    assert und > 0 and set(where) == {"away"} and where["away"] == round(und * 60)
    und, _, where = _run_policy(tl, "deviation", 60, 0)
    assert und == 0 and where == {}


def test_the_command_line_run_is_the_config_defaults():
    """``python -m baselines.attackers.generalist`` trains :class:`GeneralistConfig`'s
    defaults (the measured 8 x 8 cores and episodes), with the options given."""
    cfg = config_from_args(parser().parse_args([]))
    assert cfg == GeneralistConfig() and (cfg.slots, cfg.per_slot) == (8, 8)
    given = ["--family", "tasks", "--no-certificate", "--timesteps", "4096", "--seed", "3"]
    cfg = config_from_args(parser().parse_args([*given, "--held-out", "5", "6"]))
    assert cfg == replace(
        GeneralistConfig(),
        family="tasks",
        deviation_certificate=False,
        timesteps=4096,
        seed=3,
        held_out_vulnerable=5,
        held_out_secured=6,
    )
