"""The batched TorchRL env (``secenv.env.torchrl.SecEnvTorch``): TorchRL's own spec check, the
same episodes as the batched env it wraps, and partial resets."""

import numpy as np
import pytest

pytest.importorskip("torchrl")

import torch
from torchrl.envs.utils import check_env_specs

from secenv.env.batched import BatchedEnv
from secenv.env.torchrl import SecEnvTorch


def test_check_env_specs_and_autoreset_rollout():
    env = SecEnvTorch(batch_size=4, seed=0)
    check_env_specs(env)
    td = env.rollout(25, break_when_any_done=False)  # past the horizon (20): entries restart
    assert td.batch_size == (4, 25)
    assert td["next", "robots", "reward"].shape == (4, 25, env.core.n, 1)
    assert td["next", "done"].sum() == 4 and td["next", "done"][:, 19].all()
    assert td["next", "robots", "done"][:, 19].all() and not td["next", "truncated"].any()


def test_same_episodes_as_the_batched_env():
    B = 3
    env = SecEnvTorch(batch_size=B, seed=5)
    ref = BatchedEnv(batch_size=B)
    seeds = [int(s.generate_state(1)[0]) for s in np.random.SeedSequence(5).spawn(B)]
    td = env.reset()
    out = ref.reset(seeds)
    assert np.array_equal(td["robots", "observation"].numpy(), out.robot_obs)
    assert np.array_equal(td["state"].numpy(), ref.global_state())
    rng = np.random.default_rng(0)
    for _ in range(20):
        ra, aa = rng.uniform(-1.2, 1.2, (B, ref.n, 2)), rng.uniform(-1, 1, (B, 3))
        td["robots", "action"] = torch.as_tensor(ra, dtype=torch.float32)
        td["attacker", "action"] = torch.as_tensor(aa, dtype=torch.float32)[:, None]
        nxt = env.step(td)["next"]
        out = ref.step(ra.astype(np.float32), aa.astype(np.float32))
        assert np.array_equal(nxt["robots", "observation"].numpy(), out.robot_obs)
        assert np.allclose(nxt["robots", "reward"].numpy()[..., 0], out.robot_reward)
        assert np.allclose(nxt["attacker", "reward"].numpy()[:, 0, 0], out.attacker_reward)
        assert np.array_equal(nxt["done"].numpy()[:, 0], out.done)
        td = nxt


def test_partial_reset_restarts_only_the_masked_entries():
    env = SecEnvTorch(batch_size=3, seed=1)
    td = env.reset()
    for _ in range(4):
        td = env.step(env.rand_action(td))["next"]
    mask = torch.tensor([[True], [False], [True]])
    fresh = env.reset(td.clone().set("_reset", mask))  # as a collector sends it
    assert env.core.state.t.tolist() == [0, 4, 0]
    assert np.array_equal(
        fresh["robots", "observation"][1].numpy(), td["robots", "observation"][1].numpy()
    )
    assert not fresh["done"].any()


def test_partial_reset_of_finished_entries_keeps_the_others_done():
    env = SecEnvTorch(batch_size=3, seed=2)
    td = env.reset()
    for _ in range(20):  # to the horizon: every entry is done
        td = env.step(env.rand_action(td))["next"]
    assert td["done"].all()
    mask = torch.tensor([[True], [False], [False]])
    fresh = env.reset(td.clone().set("_reset", mask))
    assert fresh["done"][:, 0].tolist() == [False, True, True]
    assert env.core.state.t.tolist() == [0, 20, 20]
    flags = torch.ones(3, env.core.n, 1, dtype=torch.bool)
    group = env.reset(td.clone().set(("robots", "_reset"), flags))
    assert not group["done"].any()  # a group-level flag resets the entries too


def test_bad_actions_are_refused():
    env = SecEnvTorch(batch_size=2)
    td = env.rand_action(env.reset())
    td["robots", "action"] = torch.full_like(td["robots", "action"], float("inf"))
    with pytest.raises(ValueError, match="robot action contains NaN or inf"):
        env.step(td)

    td = env.rand_action(env.reset())
    td["attacker", "action"] = torch.zeros(2, 1, 3, 1)
    with pytest.raises(ValueError, match="attacker actions must have shape"):
        env.step(td)
