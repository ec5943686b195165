"""The strike model as a matrix attacker (:mod:`baselines.attackers.strike_policy`)."""

import numpy as np

from baselines.attackers.strike_policy import StrikePolicy
from secenv.env.batched import BatchedEnv
from secenv.env.strike import StrikeAction
from secenv.evaluate.rollout import rollout

NAIVE = "thesis_4_5_1_naive"
BOTH = ("lean", "return")


class StrikeFrom:
    """A stand-in model: strikes (+1) from step ``step`` on, reading the relative view."""

    def __init__(self, step: int, T: int) -> None:
        self.step, self.T = step, T

    def predict(self, x, deterministic=True):
        t = np.rint(x[:, 0] * self.T)
        return np.where(t >= self.step, 1.0, -1.0)[:, None], None


def test_the_plan_view_read_as_the_next_event_view_is_the_envs():
    seeds = list(range(6))
    full, k1 = (
        BatchedEnv(plan=NAIVE, batch_size=6),
        BatchedEnv(plan=NAIVE, batch_size=6, attacker_view=1),
    )
    a, b = full.reset(seeds), k1.reset(seeds)
    policy = StrikePolicy(StrikeFrom(99, full.T), full.plan, view=1)
    while not a.done.all():
        assert np.array_equal(policy.k_view(a.attacker_obs), b.attacker_obs)
        a, b = full.step(None, None), k1.step(None, None)


def test_the_matrix_strike_is_the_envs_strike_from_the_observations():
    seeds = list(range(10))
    env = BatchedEnv(plan=NAIVE, batch_size=10, compromised="robot_3_1")
    policy = StrikePolicy(StrikeFrom(2, env.T), env.plan, view=1, always=BOTH)
    ref_env = BatchedEnv(plan=NAIVE, batch_size=10, compromised="robot_3_1")
    ref = StrikeAction(ref_env, always=BOTH)
    policy.seed_episodes(seeds)
    out, _ = env.reset(seeds), ref_env.reset(seeds)
    ref.reset()
    while not out.done.all():
        cmd = policy(out.attacker_obs)
        want = ref(np.full((10, 1), 1.0 if int(ref_env.state.t[0]) >= 2 else -1.0))
        assert np.allclose(cmd, want, atol=1e-5) and np.array_equal(policy.strike.phase, ref.phase)
        out = env.step(None, cmd)
        ref_env.step(None, want)
    assert env.core.outcome(env.state).undetected.all()
    assert ref_env.core.outcome(ref_env.state).undetected.all()
    # through the evaluation's own loop, every robot: the oracle's robot only
    every = BatchedEnv(plan=NAIVE, batch_size=30)
    strikes = StrikePolicy(StrikeFrom(2, env.T), env.plan, 1, BOTH)
    runs = rollout(every, strikes, range(30), mission=False)
    comp = every.state.compromised
    k = every.robot_ids.index("robot_3_1")
    assert (comp == k).any() and (comp != k).any()
    assert runs.undetected[comp == k].all() and not runs.undetected[comp != k].any()
