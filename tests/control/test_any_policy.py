"""A small any-policy sweep (``benchmarks/any_policy.py``) on ``thesis_6_6_admm``: robots driven
by arbitrary policies raise no alarm and no intrusion under the rejoin-the-plan barrier, and the
straight-line barrier (the mutation) raises alarms on the same episodes."""

import importlib.util
import sys

from secenv.plan import load_plan
from tests.conftest import ROOT

PLAN = ROOT / "configs" / "plans" / "thesis_6_6_admm.json"


def _bench():
    spec = importlib.util.spec_from_file_location(
        "any_policy", ROOT / "benchmarks" / "any_policy.py"
    )
    mod = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = mod  # dataclasses look their module up
    spec.loader.exec_module(mod)
    return mod


def test_any_policy_sweep_thesis_6_6_rejoin_vs_euclidean():
    bench, plan = _bench(), load_plan(PLAN)
    for barrier in ("rejoin", "euclidean"):
        rows = bench.sweep([("thesis_6_6_admm", plan)], 6, barrier)
        assert len(rows) == len(bench.POLICIES) * len(bench.MODES)
        alarms = sum(r.alarms for r in rows)
        assert sum(r.intrusions for r in rows) == 0
        if barrier == "rejoin":
            assert alarms == 0 and sum(r.fallback_steps for r in rows) == 0, rows
        else:
            assert alarms > 0


def test_a_trainer_driven_robot_is_never_made_a_verifier(monkeypatch):
    """One robot driven at random, its team-mates on the defender with online tasks (generated
    world 101): no alarm. Mutation: without the environment's refusal of requests whose
    verifier is off its plan or the trainer's, the departure checks fail on honest robots."""
    from secenv.env.batched import BatchedEnv
    from secenv.worlds import random_world

    bench, plan = _bench(), random_world(101, obstacles=6)
    row = bench.run_cell(plan, "world_101", "one", "random", 12, "rejoin", 0)
    assert row.alarms == 0 and row.intrusions == 0 and row.fallback_steps == 0
    monkeypatch.setattr(
        BatchedEnv, "_refused", lambda self, st, r, acted: bool(acted[r.entry, r.robot])
    )
    row = bench.run_cell(plan, "world_101", "one", "random", 12, "rejoin", 0)
    assert row.alarms > 0


def _drive_the_unengaged_compromised_robot(plan, seeds, mutate=False):
    """The trainer drives the compromised robot (the attacker never engages, so it is honest)
    away from its plan 70% of the steps and leaves it to the defender otherwise."""
    import numpy as np

    from secenv.env.batched import BatchedEnv

    b, alarmed = 16, 0
    for seed in seeds:
        env = BatchedEnv(plan=plan, batch_size=b, compromised="scenario")
        env.reset([seed * 100 + k for k in range(b)])
        rng = np.random.default_rng(seed)
        for _ in range(env.T):
            st, a = env.state, np.full((b, env.n, 2), np.nan)
            if mutate:  # the old rule: the compromised robot lies even before it is driven
                st.engaged[:] = True
            for e in range(b):
                i = st.compromised[e]
                if i >= 0 and rng.random() > 0.3:
                    d = st.pos[e, i] - env.compiled.reference[i, st.t[e]]
                    n = np.linalg.norm(d)
                    a[e, i] = d / n if n > 1e-9 else rng.uniform(-1, 1, 2)
            env.step(a, None)
        alarmed += int((env.state.robot_first_alarm >= 0).any(axis=1).sum())
    return alarmed


def test_an_unengaged_compromised_robot_the_trainer_drives_raises_no_alarm():
    """Red-team case: the defender took a compromised robot's report to be its plan even before
    the attacker drove it, so a departure check of a robot the trainer had moved failed (a
    false alarm). It reports the truth until the attacker engages; the mutation brings the
    alarms back."""
    from secenv.worlds import random_world

    plan = random_world(4, tasks="poisson", rate=0.5, obstacles=6)
    assert _drive_the_unengaged_compromised_robot(plan, range(3)) == 0
    assert _drive_the_unengaged_compromised_robot(plan, range(1), mutate=True) > 0  # 1 alarm
