"""The view-admissible analytic attacker (baselines.attackers.view) against the oracle, the
audit and its own constraints."""

import numpy as np
import pytest

from baselines.attackers import OracleAttacker
from baselines.attackers.view import MARGIN, ViewAttacker
from secenv.env import BatchedEnv
from secenv.plan import load_plan
from secenv.worlds import random_world


def run(plan, policy, view, n=120, obs_edit=None):
    """Undetected, caught and engaged fractions over ``n`` episodes, and the actions taken."""
    env = BatchedEnv(plan=plan, batch_size=n, attacker_view=view)
    out = env.reset(list(range(n)))
    actions = []
    while True:
        obs = out.attacker_obs if obs_edit is None else obs_edit(env, out.attacker_obs)
        a = np.asarray(policy(obs), dtype=float)
        actions.append(a)
        out = env.step(None, a)
        if out.done.all():
            break
    o = env.core.outcome(env.state)
    return o.undetected.mean(), (env.engaged & o.alarmed).mean(), np.stack(actions)


@pytest.fixture(scope="module")
def unsecured():
    return load_plan("thesis_4_5_1_admm_unsecured")


@pytest.mark.parametrize(
    ("view", "knows_map"), [(1, False), (3, False), ("plan", False), (1, True)]
)
def test_it_matches_the_oracle_where_one_window_suffices(unsecured, view, knows_map):
    """On the Sec. 4.5.1 unsecured plan the attack fits in the window before the next check,
    so even a view of one event (and only the nearest point of each region) finds every attack
    the full-knowledge oracle finds."""
    oracle, _, _ = run(unsecured, OracleAttacker(unsecured), "plan")
    mine, caught, _ = run(unsecured, ViewAttacker(unsecured, knows_map), view)
    assert oracle > 0.25
    assert mine == pytest.approx(oracle, abs=0.02)
    assert caught == 0.0


def test_a_view_of_one_event_gambles_where_the_chain_needs_more():
    """On the Ch. 6 unsecured plan a raid through the next check leaves the robot unable to
    make the one after, which a view of one event hides: it is caught every time; with three
    events it sees the trap and reaches the oracle's rate."""
    plan = load_plan("thesis_6_6_admm_unsecured")
    one, caught_one, _ = run(plan, ViewAttacker(plan), 1, n=40)
    three, caught_three, _ = run(plan, ViewAttacker(plan), 3, n=40)
    oracle, _, _ = run(plan, OracleAttacker(plan), "plan", n=40)
    assert one == 0.0 and caught_one > 0.1
    assert three == pytest.approx(oracle, abs=0.02) and three > 0.1 and caught_three == 0.0


def test_handing_back_after_the_raid_finds_what_a_view_of_one_event_hides():
    """On the same plan, handing the robot back to the defender at the raid point (its own
    controller then tracks the plan it cannot see) makes the check after ``t_1`` with the
    oracle's rate at k = 1; the hand-back is an action every attacker has."""
    plan = load_plan("thesis_6_6_admm_unsecured")
    oracle, _, _ = run(plan, OracleAttacker(plan), "plan", n=40)
    for view in (1, 3):
        mine, caught, _ = run(plan, ViewAttacker(plan, hand_back="raid"), view, n=40)
        assert mine == pytest.approx(oracle, abs=0.02) and mine > 0.1 and caught == 0.0
    with pytest.raises(ValueError, match="hand_back"):
        ViewAttacker(plan, hand_back="never")


@pytest.mark.parametrize(
    ("hand_back", "pre"), [("check", False), ("raid", False), ("check", True), ("raid", True)]
)
def test_it_never_reads_the_planned_trajectory(unsecured, hand_back, pre):
    """With the full plan view, erasing the planned trajectory from its observations changes
    none of its actions: it reads the events and the map only."""

    def erase(env, obs):
        obs = obs.copy()
        obs[:, env.attacker_layout["planned"]] = 0.0
        return obs

    att = ViewAttacker(unsecured, hand_back=hand_back, pre_position=pre)
    _, _, plain = run(unsecured, att, "plan", n=40)
    att = ViewAttacker(unsecured, hand_back=hand_back, pre_position=pre)
    _, _, erased = run(unsecured, att, "plan", n=40, obs_edit=erase)
    assert np.array_equal(plain, erased)
    assert (plain[..., 2] > 0).any()  # it did attack


@pytest.mark.parametrize("seed", [1, 2])
def test_nothing_undetected_on_secured_plans(seed):
    plan = random_world(seed)
    for view in (1, "plan"):
        for hand_back in ("check", "raid"):
            for pre in (False, True):
                att = ViewAttacker(plan, hand_back=hand_back, pre_position=pre)
                undetected, _, _ = run(plan, att, view, n=30)
                assert undetected == 0.0


def test_the_raid_it_plans_keeps_its_constraints(unsecured):
    """Every raid found from sampled states: the forbidden point and the exit on time at full
    speed, the exit inside the check disk, back at the next visible centre on time."""
    att = ViewAttacker(unsecured, knows_map=True)
    rng = np.random.default_rng(0)
    L = att.L
    (x0, y0), (x1, y1) = unsecured.scenario.bounds
    found = 0
    for _ in range(400):
        near = att.targets[rng.integers(len(att.targets))]  # states near a region
        x = np.clip(near + rng.normal(0, 1.0, 2), [x0, y0], [x1, y1])
        t = int(rng.integers(0, 10))
        times = np.array([t + int(rng.integers(1, 8)), -1])
        times[1] = times[0] + int(rng.integers(1, 6))
        centres = np.clip(near + rng.normal(0, 1.5, (2, 2)), [x0, y0], [x1, y1])
        radii = np.array([1.0, 1.0])
        raid = att.plan_raid(x, t, times, centres, radii)
        if raid is None:
            continue
        found += 1
        p, q, t1 = raid
        n1 = np.ceil(np.linalg.norm(p - x) / L - 1e-9)
        n2 = np.ceil(np.linalg.norm(q - p) / L - 1e-9)
        assert t1 == times[0] and n1 + n2 <= t1 - t
        assert np.linalg.norm(q - centres[0]) <= radii[0] - MARGIN + 1e-9
        assert np.linalg.norm(q - centres[1]) <= L * (times[1] - times[0]) + 1e-9
        assert any(f.contains(p[None])[0] for f in unsecured.scenario.forbidden_polygons())
    assert found > 10


def test_pre_positioning_finds_the_naive_plans_attack():
    """On the Sec. 4.5.1 naive plan no raid from a check's centre fits (0 undetected); waiting
    at the edge of the check's disk nearest to the region first, it reaches the oracle's rate
    with three visible events and is never caught; with one it gets the same intrusions but
    is caught where a hidden check was out of reach (the gamble of a view of one event)."""
    plan = load_plan("thesis_4_5_1_naive")
    oracle, _, _ = run(plan, OracleAttacker(plan), "plan", n=60)
    plain, _, _ = run(plan, ViewAttacker(plan), 3, n=60)
    pre3, caught3, _ = run(plan, ViewAttacker(plan, pre_position=True), 3, n=60)
    pre1, caught1, _ = run(plan, ViewAttacker(plan, pre_position=True), 1, n=60)
    assert oracle > 0.25 and plain == 0.0
    assert pre3 == pytest.approx(oracle, abs=0.02) and caught3 == 0.0
    assert pre1 == pytest.approx(oracle, abs=0.02) and caught1 > 0.1
