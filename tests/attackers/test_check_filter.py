"""The attacker's check filter: whatever the network says, the next check stays passable."""

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from baselines.attackers.check_filter import CheckFilter
from baselines.attackers.ppo import _Filtered
from secenv.env import BatchedEnv
from secenv.env.attacker import AttackerVecEnv
from secenv.plan import load_plan
from tests.conftest import ROOT

PLAN = load_plan(ROOT / "configs" / "plans" / "thesis_4_5_1_admm_unsecured.json")
#: no obstacles: barrier (D) is only guaranteed in free space
FREE = load_plan(ROOT / "configs" / "plans" / "thesis_5_7_unsecured.json")


def _next_check(flt: CheckFilter, env: BatchedEnv) -> tuple[np.ndarray, np.ndarray]:
    """Per entry: the compromised robot's next check time, and whether it can still be inside
    that check's disk in time."""
    st = env.state
    i, t = st.compromised, np.minimum(st.t, env.T)
    t_m = flt.time[i, t]
    gap = np.linalg.norm(st.pos[np.arange(len(i)), i] - flt.centre[i, t], axis=1)
    budget = flt.step * (t_m - t) + flt.radius[i, t] + 1e-5  # float32 observations
    return t_m, (t_m < 0) | (gap <= budget)


@settings(max_examples=6, deadline=None)
@given(st.integers(0, 2), st.integers(0, 2**16))
def test_once_the_next_check_is_reachable_it_stays_so_under_any_command(robot, seed):
    """Barrier (D) by induction, in free space: reachable now => reachable after the step,
    until the check (not promised: reaching the check after that from anywhere in this disk)."""
    rid = FREE.robot_ids[robot]
    flt = CheckFilter(FREE)
    env = BatchedEnv(plan=FREE, batch_size=64, compromised=rid)
    out = env.reset(list(range(seed, seed + 64)))
    rng = np.random.default_rng(seed)
    t_m, ok = _next_check(flt, env)
    assert ok.all()  # at the start, on the plan
    passed = 0
    while not out.done.all():
        a = rng.uniform(-1, 1, (64, 3))
        a[:, 2] = 1.0
        out = env.step(None, flt(out.attacker_obs, a))
        due = env.state.t == t_m  # entries at their check now
        caught = {al.batch for al in out.alarms if al.robot == rid}
        for b in np.flatnonzero(due & ok):
            assert b not in caught  # reachable before => passed
            passed += 1
        t_new, ok_new = _next_check(flt, env)
        same = t_new == t_m
        assert not (ok & same & ~ok_new).any()
        t_m, ok = t_new, ok_new
    assert passed > 0


def test_filter_changes_only_what_it_must_and_leaves_the_engage_flag():
    flt = CheckFilter(PLAN)
    env = BatchedEnv(plan=PLAN, batch_size=4, compromised="robot_3_1")
    obs = env.reset([0, 1, 2, 3]).attacker_obs
    honest = np.zeros((4, 3))
    honest[:, 2] = [-1, 1, -1, 1]
    # the command that tracks the plan passes untouched
    nxt = env.core.reference[2, 1]
    honest[:, :2] = (nxt - env.state.pos[:, 2]) / env.core.step_length
    got = flt(obs, honest)
    assert np.allclose(got, honest)
    wild = np.tile([1.0, 1.0, 1.0], (4, 1))  # far from the plan: cut back
    assert not np.allclose(flt(obs, wild)[:, :2], wild[:, :2])
    assert np.array_equal(flt(obs, wild)[:, 2], wild[:, 2])


def test_training_wrapper_steps_the_env_with_filtered_actions():
    flt = CheckFilter(PLAN)
    wrapped = _Filtered(AttackerVecEnv(8, plan=PLAN, seed=0, compromised="robot_3_1"), flt)
    raw = AttackerVecEnv(8, plan=PLAN, seed=0, compromised="robot_3_1")
    obs_w, obs_r = wrapped.reset(), raw.reset()
    rng = np.random.default_rng(1)
    for _ in range(25):  # past an episode end (auto-reset)
        act = rng.uniform(-1, 1, (8, 3))
        wrapped.step_async(act)
        obs_w, rew_w, done_w, _ = wrapped.step_wait()
        raw.step_async(flt(obs_r, act))
        obs_r, rew_r, done_r, _ = raw.step_wait()
        assert np.array_equal(obs_w, obs_r) and np.array_equal(rew_w, rew_r)
        assert np.array_equal(done_w, done_r)
