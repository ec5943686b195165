"""Scripted attackers through the public env API against the audit."""

import numpy as np
import pytest

from baselines.attackers import BoldAttacker, HonestAttacker, OracleAttacker, RandomAttacker
from secenv.env import BatchedEnv
from secenv.evaluate import evaluate_cell
from secenv.plan import Plan, load_plan
from secenv.scenario import Scenario
from secenv.security import audit
from tests.conftest import ROOT
from tests.test_security import window_plan

PLANS = ROOT / "configs" / "plans"


def episodes(plan, policy, batch, compromised="scenario", seed=0):
    """Run ``batch`` episodes in one BatchedEnv; per entry: reward, undetected, alarmed."""
    env = BatchedEnv(plan=plan, batch_size=batch, compromised=compromised)
    out = env.reset(list(range(seed, seed + batch)))
    reward = np.zeros(batch)
    while True:
        out = env.step(None, policy(out.attacker_obs))
        reward += out.attacker_reward
        if out.done.all():
            break
    undetected = env.core.undetected_intrusion(env.state)
    return reward, undetected, env.state.last_alarm >= 0, env.state.compromised


@pytest.mark.parametrize("name", ["thesis_4_5_1_admm_unsecured.json", "thesis_4_5_1_naive.yaml"])
def test_oracle_wins_exactly_with_the_robots_the_audit_finds_vulnerable(name):
    plan = load_plan(PLANS / name)
    oracle = OracleAttacker(plan)
    vulnerable = {
        plan.robot_ids.index(w.robot) for w in audit(plan).vulnerable if w.attack.realizable
    }
    assert set(oracle.target_windows()) == vulnerable and vulnerable
    for i, rid in enumerate(plan.robot_ids):
        reward, undetected, alarmed, _ = episodes(plan, oracle, 4, compromised=rid)
        if i in vulnerable:
            assert np.all(reward == 1.0) and undetected.all() and not alarmed.any()
        else:  # cautious: stays honest
            assert np.all(reward == 0.0) and not undetected.any() and not alarmed.any()


def test_no_attacker_gets_an_undetected_intrusion_on_the_secured_plan():
    plan = load_plan(PLANS / "thesis_4_5_1_admm.json")
    assert not OracleAttacker(plan).target_windows()
    for policy in (OracleAttacker(plan), BoldAttacker(plan), RandomAttacker(plan, seed=1)):
        reward, undetected, alarmed, comp = episodes(plan, policy, 1000)
        assert not undetected.any()
        assert len(set(comp.tolist())) == len(plan.robots)  # every robot got compromised
        if isinstance(policy, OracleAttacker):
            assert not alarmed.any() and np.all(reward == 0.0)  # cautious: no attack at all
    reward, undetected, alarmed, _ = episodes(plan, BoldAttacker(plan), 50)
    assert alarmed.all() and np.all(reward == -1.0)  # bold raids are caught
    _, undetected, alarmed, _ = episodes(plan, HonestAttacker(plan), 50)
    assert not alarmed.any() and not undetected.any()  # no false alarms


def feasible_window_plan(square, c1, c2, steps):
    """:func:`window_plan` with the verifier waiting at ``c2`` all along (a plan robots can run)."""
    base = window_plan(square, c1, 0.5, c2, 0.5, steps)
    d = base.scenario.to_dict()
    d["teams"][1] = {"start": list(c2), "goal": list(c2), "robots": 1}
    traj = base.trajectories.copy()
    traj[1] = c2
    plan = Plan(Scenario.from_dict(d), traj, base.robots)
    return plan if plan.check() == [] else None


def test_oracle_agrees_with_the_audit_on_random_free_space_windows():
    rng = np.random.default_rng(11)
    tried = wins = 0
    for _ in range(50):
        c1, c2 = rng.uniform(-2.5, 2.5, 2), rng.uniform(-2.5, 2.5, 2)
        centre = rng.uniform(-3, 3, 2)
        square = centre + 0.6 * np.array([[-1, -1], [1, -1], [1, 1], [-1, 1]])
        try:
            plan = feasible_window_plan(square, c1, c2, int(rng.integers(4, 14)))
        except ValueError:
            continue
        if plan is None:
            continue
        mine = [w for w in audit(plan).windows if w.robot == "robot_1_1"]
        if any(w.status == "marginal" for w in mine):
            continue  # an attack exists only with a turn between two steps
        tried += 1
        expect = any(w.vulnerable and w.attack.realizable for w in mine)
        reward, undetected, _, _ = episodes(plan, OracleAttacker(plan), 1, compromised="robot_1_1")
        assert bool(undetected[0]) == expect, [(w.status, w.margin) for w in mine]
        assert reward[0] == (1.0 if expect else 0.0)
        wins += int(undetected[0])
    assert tried >= 25 and 0 < wins < tried, (tried, wins)


def rect(x0, y0, x1, y1):
    return [[x0, y0], [x1, y0], [x1, y1], [x0, y1]]


def with_obstacles(plan, obstacles):
    """``plan`` in its scenario with obstacles added, or None where the plan meets one."""
    d = plan.scenario.to_dict()
    d["obstacles"] = [{"name": f"wall{k}", "vertices": list(o)} for k, o in enumerate(obstacles)]
    try:
        out = Plan(Scenario.from_dict(d), plan.trajectories, plan.robots)
    except ValueError:  # a base or a camera inside the obstacle
        return None
    return out if out.check() == [] else None


def straight_route_blocked(plan, w):
    _, ps = w.attack.steps()
    return any(o.segment_hits(ps[:-1], ps[1:])[0].any() for o in plan.scenario.obstacle_polygons())


#: robot_1_1 checked by a camera at (0, 0), then 10 steps later by robot_2_1 at (4, 0); the
#: forbidden square above is in reach (the audit: vulnerable); a wall lies in between
WALL_F = np.array(rect(1.4, 1.6, 2.6, 2.8))


@pytest.mark.parametrize(
    ("wall", "detour"), [(rect(1, 0.9, 3, 1.1), True), (rect(-3, 0.9, 7, 1.1), False)]
)
def test_oracle_detours_around_a_blocking_obstacle_when_it_has_time(wall, detour):
    plan = with_obstacles(feasible_window_plan(WALL_F, (0.0, 0.0), (4.0, 0.0), 10), [wall])
    (w,) = audit(plan).vulnerable
    assert w.robot == "robot_1_1" and w.attack.realizable and straight_route_blocked(plan, w)
    oracle = OracleAttacker(plan)
    cell = evaluate_cell(plan, "wall", "oracle", oracle, episodes=6)  # robot_1_1 compromised
    assert cell.false_alarm == 0.0 and cell.detected == 0.0
    if detour:  # around the wall's end: in, and back to robot_2_1 on time
        assert oracle.kinds[0] == "detour"
        _, route = oracle.routes[0]
        wall_poly = plan.scenario.obstacle_polygons()[0]
        assert not wall_poly.segment_hits(route[:-1], route[1:])[0].any()
        assert cell.undetected == 1.0 and cell.attempt == 1.0
    else:  # the way round the long wall is too long: cautious, honest throughout
        assert oracle.target_windows() == {}
        assert cell.undetected == 0.0 and cell.attempt == 0.0


def test_with_obstacles_every_oracle_attack_is_an_undetected_intrusion_in_a_vulnerable_window():
    rng = np.random.default_rng(3)
    seen = {"straight": 0, "detour": 0}
    for _ in range(40):
        c1, c2 = rng.uniform(-2.5, 2.5, 2), rng.uniform(-2.5, 2.5, 2)
        square = rng.uniform(-3, 3, 2) + 0.6 * np.array([[-1, -1], [1, -1], [1, 1], [-1, 1]])
        try:
            base = feasible_window_plan(square, c1, c2, int(rng.integers(4, 14)))
        except ValueError:
            continue
        # a random rectangle between the robot's way and the region (often in the attack's way)
        ang = rng.uniform(0, np.pi)
        rot = np.array([[np.cos(ang), -np.sin(ang)], [np.sin(ang), np.cos(ang)]])
        corners = np.array([[-1, -1], [1, -1], [1, 1], [-1, 1]]) * rng.uniform(0.1, 0.6, 2)
        at = rng.uniform(0.3, 0.7)
        wall = (1 - at) * (c1 + c2) / 2 + at * square.mean(axis=0) + corners @ rot.T
        plan = None if base is None else with_obstacles(base, [wall.tolist()])
        if plan is None:
            continue
        report = audit(plan)
        mine = [w for w in report.vulnerable if w.robot == "robot_1_1"]
        oracle = OracleAttacker(plan, report=report)
        reward, undetected, alarmed, _ = episodes(plan, oracle, 1, compromised="robot_1_1")
        attacks = oracle.routes[0] is not None
        assert bool(undetected[0]) == attacks and not alarmed.any()  # every attack works
        assert reward[0] == (1.0 if attacks else 0.0)
        if undetected[0]:
            assert any(w.attack.realizable for w in mine)  # ... in a vulnerable window
        blocked = any(w.attack.realizable and straight_route_blocked(plan, w) for w in mine)
        kind = oracle.kinds[0] if attacks else ("blocked" if blocked else "none")
        seen[kind] = seen.get(kind, 0) + 1
    assert seen["straight"] >= 1 and seen["detour"] >= 5, seen


def test_random_attacker_seeded_per_episode_ignores_the_batch_it_is_in():
    plan = load_plan(PLANS / "thesis_4_5_1_admm_unsecured.json")
    obs = BatchedEnv(plan=plan, batch_size=3).reset([4, 5, 6]).attacker_obs
    together = RandomAttacker(plan, seed=2)
    together.seed_episodes([4, 5, 6])
    alone = RandomAttacker(plan, seed=2)
    alone.seed_episodes([5])
    a, b = together(obs), alone(obs[1:2])
    np.testing.assert_array_equal(a[1], b[0])
    assert not np.allclose(a[0], a[1])  # episodes draw different commands
    with pytest.raises(ValueError, match="seeded for 3 episodes"):
        together(obs[:2])
